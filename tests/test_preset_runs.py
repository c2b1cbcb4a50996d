"""The small bundled presets run to their end and report, whole, as a user runs them (the paper
preset in test_paper_run.py; the large ones, claims, gains and stiffness, in
benchmarks/presets.py). A few minutes each on 2 cores, so left out of the default run:
``python -m pytest -m slow``."""

from __future__ import annotations

import subprocess
import sys

import polars as pl
import pytest

from trials.rundir import read_index
from trials.spec import load


@pytest.mark.slow
@pytest.mark.parametrize("name", ["robustness", "sensitivity"])
def test_a_small_preset_runs_to_its_end_and_reports(name, tmp_path):
    out = tmp_path / name
    trials = {t.trial_id for t in load(name).trials()}
    ran = subprocess.run([sys.executable, "-m", "forcelab", "run", name, "--out", str(out)], capture_output=True,
                         text=True, timeout=3600)
    assert ran.returncode == 0, ran.stderr[-2000:]
    index = read_index(out)
    assert set(index) == trials and {r["status"] for r in index.values()} <= {"ok", "diverged"}
    reported = subprocess.run([sys.executable, "-m", "forcelab", "report", str(out)], capture_output=True,
                              text=True, timeout=1800)
    assert reported.returncode == 0, reported.stderr[-2000:]
    metrics = pl.read_parquet(out / "metrics.parquet")
    assert metrics.height == len(trials) and metrics["log"].unique().to_list() == ["complete"]
    assert (out / "report" / "report.md").is_file() and (out / "report" / "index.html").is_file()
    again = subprocess.run([sys.executable, "-m", "forcelab", "run", name, "--out", str(out)], capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 0 and f"{len(trials)} already done" in again.stdout
