"""The small plate spec the run-directory, lifecycle and bad-input tests run: a short approach and
press, so a trial takes a fraction of a second; the tilts with a dot (1.5) exercise ids with dots.
And a run's logs message by message, to compare two runs of the same spec."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader


def plate_spec(tilts=(1.0, 2.0), hold=0.05, controllers=("impedance_inner",)) -> str:
    return f"""
[defaults]
scene = "plate"
approach_mm = 5.0
press_mm = 2.0
hold_s = {hold}
[[grid]]
controller = {json.dumps(list(controllers))}
tilt_deg = {list(tilts)}
"""


def payloads(mcap_path: Path) -> list[tuple[str, int, bytes]]:
    with open(mcap_path, "rb") as stream:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(stream).iter_messages()]


def run_payloads(rundir: Path) -> dict[str, list]:
    return {p.stem: payloads(p) for p in sorted((rundir / "trials").glob("*.mcap"))}
