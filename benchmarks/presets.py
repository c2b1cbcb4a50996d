"""Bundled presets run and reported end to end as a user runs them (``forcelab run NAME`` then
``forcelab report``, whole commands); prints ``name value unit`` lines per preset:

- ``<preset>_trials``: the trials the run reports; ``<preset>_ok``, ``_diverged``, ``_error``: its
  index's statuses (every preset must end with no ``error``, and both commands with status 0);
- ``<preset>_run_s`` and ``<preset>_report_s``: wall seconds of the two commands;
- ``<preset>_disk_bytes``: the run directory's size after the report (logs, index, metrics, report).

Default: the large presets, claims, gains and stiffness (560-675 trials, about 10 minutes each on
2 cores; the small ones are tests/test_preset_runs.py's). Each run directory is removed once
measured (``--keep`` keeps them). Run: ``python benchmarks/presets.py [NAME ...] [--workers N]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from trials.rundir import read_index

LARGE = ("claims", "gains", "stiffness")


def timed(command: list[str]) -> float:
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)}: exit {done.returncode}\n{done.stderr[-2000:]}")
    return time.perf_counter() - started


def measure(name: str, rundir: Path, workers: list[str]) -> None:
    run_s = timed([sys.executable, "-m", "forcelab", "run", name, "--out", str(rundir), *workers])
    report_s = timed([sys.executable, "-m", "forcelab", "report", str(rundir)])
    statuses = Counter(row["status"] for row in read_index(rundir).values())
    disk = sum(p.stat().st_size for p in rundir.rglob("*") if p.is_file())
    print(f"{name}_trials {sum(statuses.values())} count")
    for status in ("ok", "diverged", "error"):
        print(f"{name}_{status} {statuses[status]} count")
    print(f"{name}_run_s {run_s:.1f} s")
    print(f"{name}_report_s {report_s:.1f} s")
    print(f"{name}_disk_bytes {disk} bytes", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("presets", nargs="*", default=list(LARGE))
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--keep", action="store_true")
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="forcelab-presets-"))
    workers = ["--workers", str(args.workers)] if args.workers else []
    for name in args.presets:
        rundir = scratch / name
        measure(name, rundir, workers)
        if not args.keep:
            shutil.rmtree(rundir)
    if args.keep:
        print(f"scratch {scratch} path")
    else:
        scratch.rmdir()


if __name__ == "__main__":
    main()
