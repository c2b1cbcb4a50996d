"""Study throughput on this machine, every figure from one run; prints ``name value unit`` lines.

- ``robustness_trials``: trials in the ``robustness`` preset (``--scale N``: times N);
- ``robustness_s``: its wall seconds through ``trials.batch.run_batch`` on all cores, fresh dir;
- ``trials_per_s``: robustness_trials / robustness_s; ``trials_per_s_per_core`` the same per core;
- ``paper_trials_per_s_per_core``: the ``paper`` preset run in the same process, same way;
- ``sim_s_per_s_per_core`` (robustness) and ``paper_sim_s_per_s_per_core``: simulated seconds per
  wall second per core (the study runs 30 mm/s trials, ~3.4 s simulated, the paper 10 mm/s ones,
  ~7 s, so trials per second differ by design; simulated time per second is the like-for-like
  throughput), and ``throughput_ratio`` = robustness / paper of the latter (target: within 10 %).
Run: ``python benchmarks/study.py [--scale N]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from trials.batch import run_batch
from trials.rundir import read_index
from trials.spec import load


def measure(spec, rundir: Path, workers: int) -> tuple[int, float, float]:
    started = time.perf_counter()
    summary = run_batch(spec, rundir, workers=workers)
    wall = time.perf_counter() - started
    sim = sum(row["sim_s"] for row in read_index(rundir).values())
    return summary.total, wall, sim


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scale", type=int, default=1)
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="forcelab-study-"))
    cores = os.cpu_count() or 1
    n, wall, sim = measure(load("robustness").scaled(args.scale), scratch / "robustness", cores)
    pn, pwall, psim = measure(load("paper"), scratch / "paper", cores)
    print(f"robustness_trials {n} count")
    print(f"robustness_s {wall:.1f} s")
    print(f"trials_per_s {n / wall:.2f} trials/s")
    print(f"trials_per_s_per_core {n / wall / cores:.3f} trials/s")
    print(f"paper_trials {pn} count")
    print(f"paper_s {pwall:.1f} s")
    print(f"paper_trials_per_s_per_core {pn / pwall / cores:.3f} trials/s")
    print(f"sim_s_per_s_per_core {sim / wall / cores:.2f} sim_s/wall_s")
    print(f"paper_sim_s_per_s_per_core {psim / pwall / cores:.2f} sim_s/wall_s")
    print(f"throughput_ratio {(sim / wall) / (psim / pwall):.3f} ratio")
    print(f"cores {cores} count")
    print(f"scratch {scratch} path")


if __name__ == "__main__":
    main()
