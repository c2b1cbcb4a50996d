"""The import graph matches docs/architecture.md: every module of every room, including imports
inside functions, read from the source with ast (nothing is imported to check it)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ROOMS = ("contract", "sim2d", "controllers", "trials", "analysis", "forcelab")
# what each room may import of the others, and which third-party packages it may not
ALLOWED = {
    "contract": set(),
    "sim2d": {"contract"},
    "controllers": {"contract"},
    "trials": {"contract", "sim2d", "controllers"},
    "analysis": {"contract"},
    "forcelab": {"contract", "controllers", "trials", "analysis"},  # the application: command line, tuning
}
FORBIDDEN_THIRD_PARTY = {
    "contract": {"pymunk", "mujoco", "rerun", "numpy"},  # data and schemas, readable by any room
    "controllers": {"pymunk", "mujoco", "mcap", "rerun", "polars"},
    "analysis": {"pymunk", "mujoco", "rerun"},
    "trials": {"pymunk", "mujoco"},  # the plant's engines stay behind sim2d
}


def imports_of(path: Path, room: str) -> set[str]:
    """Top-level names of every module ``path`` imports; relative imports resolve to ``room``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add(room if node.level else (node.module or "").split(".")[0])
    return names


def modules(room: str) -> list[Path]:
    return sorted((ROOT / room).rglob("*.py"))


@pytest.mark.parametrize("room", ROOMS)
def test_each_room_imports_only_what_the_architecture_allows(room):
    for path in modules(room):
        found = imports_of(path, room)
        others = (found & set(ROOMS)) - {room}
        assert others <= ALLOWED[room], f"{path.relative_to(ROOT)} imports {sorted(others - ALLOWED[room])}"
        banned = found & FORBIDDEN_THIRD_PARTY.get(room, set())
        assert not banned, f"{path.relative_to(ROOT)} imports {sorted(banned)}"


def test_parsing_and_expanding_a_spec_needs_neither_the_simulator_nor_numpy():
    import subprocess
    import sys

    code = ("import sys; from trials.spec import load; assert len(load('paper').trials()) == 64; "
            "print(sorted({'pymunk', 'numpy', 'sim2d', 'controllers'} & set(sys.modules)))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_the_checker_sees_imports_inside_functions(tmp_path):
    """The oracle itself: a deferred import in a function body counts like one at the top."""
    module = tmp_path / "probe.py"
    module.write_text("from . import base\ndef f():\n    from sim2d import Plant\n    import pymunk\n")
    assert imports_of(module, "controllers") == {"controllers", "sim2d", "pymunk"}
