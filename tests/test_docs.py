"""The README and docs/ speak of this repository alone: every file they name exists in it, and
they point at nothing outside it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# placeholders and outputs of a run, not files of the repository
NOT_REPO = ("RUNDIR/", "runs/", "DIR/", "SPEC", "tuned.toml", "GAINS.toml")


def named_files(text: str) -> set[str]:
    code = set(re.findall(r"`([\w./-]+\.(?:py|toml|md|json))`", text))
    links = set(re.findall(r"\]\(([^)#:]+)\)", text))
    return {name for name in code | links if not name.startswith(NOT_REPO)}


def test_every_file_the_documents_name_is_in_the_repository():
    for document in DOCUMENTS:
        for name in named_files(document.read_text()):
            candidates = [document.parent / name, ROOT / name]
            assert any(c.exists() for c in candidates), f"{document.name} names {name}, which is not in the repo"


def test_the_documents_point_outside_the_repository_nowhere():
    for document in DOCUMENTS:
        text = document.read_text()
        for outside in ("DESIGN.md", "../", "paper/force-control", "shared/"):
            assert outside not in text, f"{document.name} mentions {outside}"
        assert not re.search(r"\bissue \d+", text, re.I), document.name
