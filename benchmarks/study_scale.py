"""A study of many short trials through the batch and the report; prints ``name value unit`` lines.

Its own spec (``SPEC``): the plate with a short approach, press and hold (a trial is a few
hundred ticks), no recordings, one law and tilt, the seeds 0..n-1. The study is run twice, at n/2
and n trials, each in a process of its own (so that each peak memory is its own), on ``--workers``
processes of ``--executor`` (local: the batch's process pool; ray: a local Ray instance of that
many CPUs). Per size (suffix ``_half``, ``_full``):

- ``batch_s``: ``run_batch`` wall time (the spec's expansion and the trials' checks included);
  ``build_ms_per_trial``: expanding and checking the spec (``Spec.validate``, once per run);
- ``overhead_ms_per_trial``: (batch_s x workers - the trials' own wall_s) / n: what the batch
  costs beyond the trials (start-up, dispatch, the index, idle workers at the end);
- ``concurrency``: the trials' wall_s / batch_s: how many trials ran at once (the workers used);
- ``index_writes``, ``index_s``: the index's rewrites during the run and their total time;
- ``peak_lead_mb`` and ``peak_worker_mb``: the largest resident set of the lead and of any of its
  worker processes (``processes.Descendants``);
- ``analysis_s`` (``compute_metrics`` on the same workers, every log read), ``analysis_ms_per_trial``
  and ``report_pages_s`` (``write_report``: claims, tables, figures, pages).

Then, from the two sizes side by side: ``overhead_marginal_ms_per_trial`` (the overhead's growth per
added trial, start-up costs cancelled; target < 5), ``lead_kb_per_trial`` (the lead's memory growth
per added trial) and ``peak_lead_ratio``, ``analysis_linearity`` (analysis_ms_per_trial full over
half: 1 is linear) and ``index_s_ratio``.

Run: ``python benchmarks/study_scale.py --trials N [--workers W] [--executor local|ray]``. The
target size is 10,000 (a quiet machine: about n x 0.3 s of a core and n x 0.1 MB of logs);
N = 200-500 checks the benchmark itself.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from processes import Descendants

SPEC = """
name = "study-scale"
recordings = false
[defaults]
scene = "plate"
controller = "impedance_inner"
tilt_deg = 2.0
approach_mm = 3.0
press_mm = 2.0
hold_s = 0.02
[[grid]]
seed = {seeds}
"""


def one_size(n: int, out: Path, workers: int, executor: str) -> None:
    """One study of n trials in ``out``; prints its lines."""
    import trials.batch as batch
    from analysis.pipeline import compute_metrics
    from analysis.report import write_report
    from forcelab.cli import pool_mapper
    from trials.rundir import read_index
    from trials.spec import parse

    spent = {"writes": 0, "s": 0.0}
    write_index = batch.write_index

    def timed_write(rundir, rows) -> None:
        started = time.perf_counter()
        write_index(rundir, rows)
        spent["writes"] += 1
        spent["s"] += time.perf_counter() - started

    batch.write_index = timed_write
    spec = parse(SPEC.format(seeds=list(range(n))), "study-scale")
    with Descendants() as workers_rss:
        t0 = time.perf_counter()
        spec.validate()
        t1 = time.perf_counter()
        summary = batch.run_batch(spec, out, workers=workers, executor=executor)
        t2 = time.perf_counter()
        metrics = compute_metrics(out, mapper=pool_mapper(workers))
        t3 = time.perf_counter()
        write_report(out, metrics)
        t4 = time.perf_counter()
    trial_s = sum(row["wall_s"] or 0.0 for row in read_index(out).values())
    batch_s = t2 - t0
    lead_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"trials {summary.total} count")
    print(f"errors {summary.error} count")
    print(f"batch_s {batch_s:.2f} s")
    print(f"build_ms_per_trial {1e3 * (t1 - t0) / n:.2f} ms")
    print(f"trial_s {trial_s:.2f} s")
    print(f"overhead_ms_per_trial {1e3 * (batch_s * workers - trial_s) / n:.2f} ms")
    print(f"overhead_total_s {batch_s * workers - trial_s:.3f} s")
    print(f"concurrency {trial_s / batch_s:.2f} ratio")
    print(f"index_writes {spent['writes']} count")
    print(f"index_s {spent['s']:.3f} s")
    print(f"peak_lead_mb {lead_mb:.1f} MB")
    print(f"peak_worker_mb {workers_rss.peak_mb:.1f} MB")
    print(f"analysis_s {t3 - t2:.2f} s")
    print(f"analysis_ms_per_trial {1e3 * (t3 - t2) / n:.1f} ms")
    print(f"report_pages_s {t4 - t3:.2f} s")


def run_size(n: int, scratch: Path, args) -> dict[str, tuple[float, str]]:
    """``one_size`` in a process of its own; its lines as name -> (value, unit)."""
    command = [sys.executable, __file__, "--one", str(n), "--out", str(scratch / f"n{n}"),
               "--workers", str(args.workers), "--executor", args.executor]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"study of {n} trials failed:\n{done.stderr}")
    lines = {}
    for line in done.stdout.splitlines():
        name, value, unit = line.split()
        lines[name] = (float(value), unit)
    return lines


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--trials", type=int, default=400)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--executor", choices=("local", "ray"), default="local")
    parser.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:
        one_size(args.one, args.out, args.workers, args.executor)
        return 0
    scratch = Path(tempfile.mkdtemp(prefix="forcelab-scale-"))
    try:
        half_n, full_n = args.trials // 2, args.trials
        half, full = run_size(half_n, scratch, args), run_size(full_n, scratch, args)
    finally:
        shutil.rmtree(scratch)
    print(f"executor {args.executor} name")
    print(f"workers {args.workers} count")
    for suffix, lines in (("half", half), ("full", full)):
        for name, (value, unit) in lines.items():
            print(f"{name}_{suffix} {value:g} {unit}")
    added = full_n - half_n
    marginal = (full["overhead_total_s"][0] - half["overhead_total_s"][0]) / added
    print(f"overhead_marginal_ms_per_trial {1e3 * marginal:.2f} ms")
    print(f"lead_kb_per_trial {1024 * (full['peak_lead_mb'][0] - half['peak_lead_mb'][0]) / added:.1f} kB")
    print(f"peak_lead_ratio {full['peak_lead_mb'][0] / half['peak_lead_mb'][0]:.2f} ratio")
    print(f"analysis_linearity {full['analysis_ms_per_trial'][0] / half['analysis_ms_per_trial'][0]:.2f} ratio")
    print(f"index_s_ratio {full['index_s'][0] / max(half['index_s'][0], 1e-9):.2f} ratio")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
