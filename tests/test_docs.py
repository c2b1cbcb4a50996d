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


def test_the_code_cites_no_document_the_repository_lacks():
    """Comments and docstrings point at docs/, not at a design file kept outside the repository."""
    for path in sorted(ROOT.rglob("*.py")):
        if ".git" not in path.parts and path != Path(__file__).resolve():  # this file names it to refuse it
            assert "DESIGN.md" not in path.read_text(), f"{path.relative_to(ROOT)} cites DESIGN.md"


def test_the_documented_law_runs_on_the_plant():
    """The 'add a law' example of docs/architecture.md, executed as written: built like any law and
    stepped on the plant, it holds the arm where it started."""
    import dataclasses

    import numpy as np

    import controllers as C
    from controllers.model import ik
    from sim2d import ArmParams, PegScene, SensorParams, make_plant

    text = (ROOT / "docs" / "architecture.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    namespace: dict = {}
    exec(compile(code, "docs/architecture.md", "exec"), namespace)
    arm = ArmParams()
    model = C.ArmModel.from_arm_record(dataclasses.asdict(arm))
    law = namespace["DampedHold"](model, namespace["DampedHoldGains"](), C.PEG_TASK, 1e-3)
    x0 = np.array([0.5, 0.3, 0.0])
    plant = make_plant(arm, PegScene(entry_y_m=5.0), ik(model, x0), sensor=SensorParams(noise_std=(0.0, 0.0, 0.0)))
    state, observation = law.initial_state(), plant.initial_state()
    for _ in range(500):
        command, state = law.step(state, C.Sensed(observation.t, observation.q, observation.qd,
                                                   observation.wrench_sensor), C.Reference.still(x0))
        observation = plant.step(command.tau)
    assert np.linalg.norm(observation.ee[:2] - x0[:2]) < 1e-4
