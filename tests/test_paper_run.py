"""The README's main job, whole: the paper preset run and reported as a user runs it. Slow (about
a minute on 2 cores), so left out of the default run: ``python -m pytest -m slow``."""

from __future__ import annotations

import subprocess
import sys

import polars as pl
import pytest

from trials.rundir import read_index


@pytest.mark.slow
def test_the_paper_preset_runs_and_reports_every_claim(tmp_path):
    out = tmp_path / "paper"
    ran = subprocess.run([sys.executable, "-m", "forcelab", "run", "--out", str(out)], capture_output=True,
                         text=True, timeout=1200)
    assert ran.returncode == 0, ran.stderr
    index = read_index(out)
    assert len(index) == 64 and {r["status"] for r in index.values()} <= {"ok", "diverged"}
    reported = subprocess.run([sys.executable, "-m", "forcelab", "report", str(out)], capture_output=True,
                              text=True, timeout=600)
    assert reported.returncode == 0, reported.stderr
    metrics = pl.read_parquet(out / "metrics.parquet")
    assert metrics.height == 64 and metrics["log"].unique().to_list() == ["complete"]
    text = (out / "report" / "report.md").read_text()
    assert "Claims of the paper" in text
    again = subprocess.run([sys.executable, "-m", "forcelab", "run", "--out", str(out)], capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 0 and "64 already done" in again.stdout
