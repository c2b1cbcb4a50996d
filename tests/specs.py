"""The small plate spec the run-directory, lifecycle and bad-input tests run: a short approach and
press, so a trial takes a fraction of a second; the tilts with a dot (1.5) exercise ids with dots."""

from __future__ import annotations

import json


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
