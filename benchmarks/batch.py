"""Batch throughput on this machine, every figure from one run; prints ``name value unit`` lines.

- ``trial_rtf``: simulated seconds per wall second for one peg trial with full logging;
- ``logging_overhead_ratio``: that trial's wall time with MCAP + Rerun logging over the same trial
  without (measured back to back, alternating, best of 5 each: the machine is shared);
- ``tick_us_full``: one control tick (plant + controller + logging), the mean over the logged trial
  (its whole wall time, set-up and file closing included, over its ticks);
- ``speedup_2_workers``: an 8-trial batch as a user runs it, ``forcelab run SPEC --workers 1``
  over ``--workers 2``, whole commands (interpreter start, imports and exit included), alternating,
  best of 2 each;
- ``speedup_2_workers_in_process``: the same batch through ``run_batch`` in this already warm
  process, where only the 2-worker side pays for starting its pool (~0.6 s of imports);
- ``paper_grid_s``: the whole ``paper`` preset (64 trials) on all cores, wall seconds;
- ``speedup_2_workers_paper_grid``: that preset on 1 worker over 2 workers, in process: the
  executor's parallel efficiency once start-up is a small part of the batch.
Targets: tick_us_full <= 150, logging_overhead_ratio <= 1.3, speedup_2_workers >= 1.8,
paper_grid_s <= 60. Run: ``python benchmarks/batch.py``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from trials.batch import run_batch
from trials.params import TrialParams
from trials.runner import run_trial
from trials.spec import load, parse

EIGHT = """
[defaults]
scene = "plate"
[[grid]]
controller = ["impedance_inner", "hybrid_impedance", "hybrid_pf", "impedance"]
tilt_deg = [1.0, 3.0]
"""


def timed(function) -> float:
    started = time.perf_counter()
    function()
    return time.perf_counter() - started


def forcelab_run(spec: Path, out: Path, workers: int) -> float:
    """Wall seconds of one whole ``forcelab run`` command into a fresh ``out``."""
    shutil.rmtree(out, ignore_errors=True)
    command = [sys.executable, "-m", "forcelab", "run", str(spec), "--out", str(out), "--workers", str(workers)]
    return timed(lambda: subprocess.run(command, check=True, capture_output=True))


def main() -> None:
    scratch = Path(tempfile.mkdtemp(prefix="forcelab-bench-"))
    params = TrialParams(scene="peg", controller="impedance_inner", clearance_mm=0.5)
    logged, bare, ticks = [], [], 0
    for k in range(5):
        row = {}
        logged.append(timed(lambda: row.update(run_trial(params, scratch / f"logged{k}"))))
        bare.append(timed(lambda: run_trial(params, None, record=False)))
        ticks = row["ticks"]
    sim_s = ticks * 1e-3
    print(f"trial_rtf {sim_s / min(logged):.2f} sim_s/wall_s")
    print(f"logging_overhead_ratio {min(logged) / min(bare):.3f} ratio")
    print(f"tick_us_full {min(logged) / ticks * 1e6:.1f} us")
    print(f"tick_us_unlogged {min(bare) / ticks * 1e6:.1f} us")

    spec_path = scratch / "eight.toml"
    spec_path.write_text(EIGHT)
    one, two = [], []
    for _ in range(2):
        one.append(forcelab_run(spec_path, scratch / "cli-one", 1))
        two.append(forcelab_run(spec_path, scratch / "cli-two", 2))
    print(f"speedup_2_workers {min(one) / min(two):.2f} ratio")
    print(f"batch_8_trials_s {min(one):.2f} {min(two):.2f} s_1_worker_2_workers")
    spec = parse(EIGHT)
    one_in = timed(lambda: run_batch(spec, scratch / "one", workers=1))
    two_in = timed(lambda: run_batch(spec, scratch / "two", workers=2))
    print(f"speedup_2_workers_in_process {one_in / two_in:.2f} ratio")

    paper = timed(lambda: run_batch(load("paper"), scratch / "paper", workers=os.cpu_count()))
    print(f"paper_grid_s {paper:.1f} s")
    paper_one = timed(lambda: run_batch(load("paper"), scratch / "paper-one", workers=1))
    paper_two = timed(lambda: run_batch(load("paper"), scratch / "paper-two", workers=2))
    print(f"speedup_2_workers_paper_grid {paper_one / paper_two:.2f} ratio")
    print(f"cores {os.cpu_count()} count")


if __name__ == "__main__":
    main()
