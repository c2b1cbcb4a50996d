"""``forcelab report`` cost on a run directory; prints ``name value unit`` lines.

- ``report_paper_s``: wall seconds of ``compute_metrics`` + ``write_report`` on RUNDIR, cold: no
  reuse of an earlier metrics.parquet (``use_cache=False``) nor of earlier figures (RUNDIR/report's
  PNGs are removed first), so every log is read and decoded and every figure drawn.
  In-process: Python start-up and imports (~1 s) are not included (``import_s`` reports them).
- ``report_rerun_s``: the same again with the caches: metrics.parquet rows whose log (name, size,
  mtime), index entry and analysis code are unchanged are reused, and so are the per-trial
  figures drawn from them (``analysis.figures.figure_key``); the cross-trial figures are redrawn.
- ``metrics_cold_s`` / ``write_report_s``: the two parts of report_paper_s.
- ``mcap_read_msgs_per_s``: ``analysis.logs.read_trial`` over every log of RUNDIR (every tick
  topic), messages decoded per second; ``mcap_read_metric_topics_msgs_per_s`` the same
  for the topics the metrics read (``analysis.metrics.TOPICS``).

Target: report_paper_s <= 15 on this 2-core machine for the paper run (64 trials of 5-7 s at
1 kHz). Run: ``python benchmarks/report.py RUNDIR`` (it rewrites RUNDIR/metrics.parquet and
RUNDIR/report/).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

started = time.perf_counter()
from analysis.logs import read_trial  # noqa: E402
from analysis.metrics import TOPICS  # noqa: E402
from analysis.pipeline import compute_metrics, scan_rundir  # noqa: E402
from analysis.report import write_report  # noqa: E402

import_s = time.perf_counter() - started


def read_rate(logs: list[Path], topics) -> float:
    t0 = time.perf_counter()
    messages = sum(read_trial(path, topics).message_count for path in logs)
    return messages / (time.perf_counter() - t0)


def main(rundir: str) -> int:
    files = scan_rundir(rundir)
    for figure in (files.rundir / "report").glob("*.png"):
        figure.unlink()
    t0 = time.perf_counter()
    metrics = compute_metrics(rundir, use_cache=False)
    t1 = time.perf_counter()
    write_report(rundir, metrics)
    t2 = time.perf_counter()
    write_report(rundir, compute_metrics(rundir))
    t3 = time.perf_counter()
    logs = list(files.logs.values())
    print(f"report_paper_s {t2 - t0:.2f} s")
    print(f"report_rerun_s {t3 - t2:.2f} s")
    print(f"metrics_cold_s {t1 - t0:.2f} s")
    print(f"write_report_s {t2 - t1:.2f} s")
    print(f"import_s {import_s:.2f} s")
    print(f"trials {metrics.height} count")
    if logs:
        print(f"mcap_read_msgs_per_s {read_rate(logs, None):.0f} msgs/s")
        print(f"mcap_read_metric_topics_msgs_per_s {read_rate(logs, TOPICS):.0f} msgs/s")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python benchmarks/report.py RUNDIR", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
