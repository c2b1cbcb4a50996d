"""``forcelab report`` cost on a run directory, serial against parallel; prints ``name value unit`` lines.

RUNDIR is only read: its index, spec and logs are linked (or copied) into two scratch run
directories, one per way of running, so both read the same files and neither writes into RUNDIR.

- ``report_serial_s``: ``compute_metrics`` + ``write_report`` in this process, cold: no earlier
  metrics.parquet nor figures, so every log is read and decoded and every figure drawn.
- ``report_parallel_s``: the same on the batch's process pool (``forcelab.cli.pool_mapper``, the
  ``forcelab report --workers`` path), its fork server's start included; ``parallel_speedup`` the
  ratio of the two. ``metrics_identical`` (1/0): the two metrics.parquet hold the same rows;
  ``figures_identical``: the two runs' figures are the same bytes.
- ``metrics_serial_s`` / ``figures_serial_s`` (and ``_parallel_s``): the analysis, and the rest of
  the report (figures, claims, pages).
- ``report_rerun_s``: the parallel report again with its caches: rows whose log, index entry and
  analysis code are unchanged, and figures drawn from unchanged inputs, are kept.
- ``run_s``: the run's own time here: its trials' wall_s (the index) summed over the run's
  workers (``--run-workers``, default: this machine's cores), scaled by ``resim_factor``, the
  wall time of ``--resimulate`` of its trials run again now over their indexed wall_s (the machine
  may be busier or quieter than when the run ran). ``first_report_to_run`` = report_parallel_s /
  run_s (target <= 0.3 for the paper run).
- ``per_trial_serial_ms``: report_serial_s per trial, one core's cost of a trial in the report.
- ``report_serial_free_s``, ``report_parallel_free_s``, ``parallel_speedup_free``: each report's
  length on free cores, from CPU times (per part: the lead's CPU plus its busiest worker's): on a
  loaded machine, where Linux's autogroup scheduling gives a session one share however many
  processes it runs, wall times cannot show a parallel gain; ``first_report_free_to_run_indexed``
  = report_parallel_free_s / run_indexed_s, both as on free cores.

Run: ``python benchmarks/report.py RUNDIR [--workers N] [--resimulate K]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import polars as pl

from analysis.pipeline import compute_metrics, serial
from analysis.report import write_report
from contract.files import INDEX, SPEC, TRIALS
from forcelab.cli import pool_mapper
from trials.rundir import read_index
from trials.runner import run_trial
from trials.spec import parse

from processes import Descendants


def scratch_copy(rundir: Path, into: Path) -> Path:
    """The run's index, spec and logs in ``into``: hard links (the report only reads logs), copies
    across file systems. Recordings are left out: the report does not read them."""
    (into / TRIALS).mkdir(parents=True)
    for name in (INDEX, SPEC):
        if (rundir / name).exists():
            shutil.copy2(rundir / name, into / name)
    for log in (rundir / TRIALS).glob("*.mcap"):
        try:
            os.link(log, into / TRIALS / log.name)
        except OSError:
            shutil.copy2(log, into / TRIALS / log.name)
    return into


def timed_report(rundir: Path, mapper, use_cache: bool) -> tuple[pl.DataFrame, list[float], float]:
    """The report; its two parts' wall seconds, and its length on free cores: per part, this
    process's CPU time plus the busiest worker's (``processes.Descendants``)."""
    walls, free = [], 0.0
    metrics = None
    for part in ("metrics", "report"):
        with Descendants() as workers:
            t0, c0 = time.perf_counter(), time.process_time()
            if part == "metrics":
                metrics = compute_metrics(rundir, mapper=mapper, use_cache=use_cache)
            else:
                write_report(rundir, metrics, mapper=mapper)
            walls.append(time.perf_counter() - t0)
            free += time.process_time() - c0
        free += workers.busiest_s()
    return metrics, walls, free


def resim_factor(rundir: Path, k: int) -> float:
    """Wall time now of the first ``k`` trials of the run (run again in a scratch directory) over
    their wall_s in the index; 1.0 with k = 0."""
    if k == 0:
        return 1.0
    spec = parse((rundir / SPEC).read_text(encoding="utf-8"), SPEC)
    index = read_index(rundir)
    chosen = [t for t in spec.trials() if (index.get(t.trial_id) or {}).get("wall_s")][:k]
    scratch = Path(tempfile.mkdtemp(prefix="forcelab-resim-"))
    try:
        now = sum(run_trial(t, scratch, recording=spec.recordings)["wall_s"] for t in chosen)
    finally:
        shutil.rmtree(scratch)
    return now / sum(index[t.trial_id]["wall_s"] for t in chosen)


def same_figures(a: Path, b: Path) -> bool:
    names = sorted(p.name for p in (a / "report").glob("*.png"))
    return names == sorted(p.name for p in (b / "report").glob("*.png")) and all(
        (a / "report" / n).read_bytes() == (b / "report" / n).read_bytes() for n in names)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("rundir", type=Path)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--run-workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--resimulate", type=int, default=1)
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="forcelab-report-"))
    try:
        one, many = scratch_copy(args.rundir, scratch / "serial"), scratch_copy(args.rundir, scratch / "parallel")
        for log in (one / TRIALS).iterdir():  # into the page cache, so that neither run reads the disk
            log.read_bytes()
        metrics_s, (m_s, f_s), free_s = timed_report(one, serial, use_cache=False)
        metrics_p, (m_p, f_p), free_p = timed_report(many, pool_mapper(args.workers), use_cache=False)
        t0 = time.perf_counter()
        timed_report(many, pool_mapper(args.workers), use_cache=True)
        rerun = time.perf_counter() - t0
        index = read_index(args.rundir)
        indexed = sum(row["wall_s"] or 0.0 for row in index.values()) / args.run_workers
        factor = resim_factor(args.rundir, args.resimulate)
        serial_s, parallel_s = m_s + f_s, m_p + f_p
        n = metrics_s.height
        print(f"trials {n} count")
        print(f"workers {args.workers} count")
        print(f"report_serial_s {serial_s:.2f} s")
        print(f"report_parallel_s {parallel_s:.2f} s")
        print(f"parallel_speedup {serial_s / parallel_s:.2f} ratio")
        print(f"report_serial_free_s {free_s:.2f} s")
        print(f"report_parallel_free_s {free_p:.2f} s")
        print(f"parallel_speedup_free {free_s / free_p:.2f} ratio")
        print(f"metrics_serial_s {m_s:.2f} s")
        print(f"figures_serial_s {f_s:.2f} s")
        print(f"metrics_parallel_s {m_p:.2f} s")
        print(f"figures_parallel_s {f_p:.2f} s")
        print(f"report_rerun_s {rerun:.2f} s")
        print(f"metrics_identical {int(metrics_s.equals(metrics_p, null_equal=True))} bool")
        print(f"figures_identical {int(same_figures(one, many))} bool")
        print(f"per_trial_serial_ms {1e3 * serial_s / max(n, 1):.0f} ms")
        print(f"run_indexed_s {indexed:.1f} s")
        print(f"resim_factor {factor:.2f} ratio")
        print(f"run_s {indexed * factor:.1f} s")
        print(f"first_report_to_run {parallel_s / (indexed * factor):.3f} ratio")
        print(f"first_report_free_to_run_indexed {free_p / indexed:.3f} ratio")
    finally:
        shutil.rmtree(scratch)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
