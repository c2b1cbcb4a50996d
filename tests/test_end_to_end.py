"""The whole pipeline as a user runs it: forcelab run, then forcelab report, on a small real grid."""

from __future__ import annotations

import re
import subprocess
import sys

import polars as pl

METRIC_COLUMNS = (
    "trial_id", "controller", "scene", "clearance_mm", "tilt_deg", "seed", "status", "success",
    "contact_onset_s", "insertion_time_s", "peak_contact_force_n", "reference_shift_z_m", "switch_time_s",
    "switch_transient_n", "steady_force_error_n", "max_penetration_m", "tracking_rmse_m",
    "alignment_time_s", "final_tilt_deg", "contact_losses",
)
SMALL = """
name = "small"
[defaults]
speed_mps = 0.04
hold_s = 0.2
[[grid]]
scene = ["peg"]
controller = ["impedance_inner", "hybrid_pf"]
clearance_mm = [1.0, 0.5]
[[grid]]
scene = ["plate"]
controller = ["impedance_inner"]
tilt_deg = [2.0]
press_mm = [5.0]
"""


def forcelab(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "forcelab", *args], capture_output=True, text=True, timeout=600)


def test_run_then_report_on_a_small_grid(tmp_path):
    spec = tmp_path / "small.toml"
    spec.write_text(SMALL)
    rundir = tmp_path / "run"
    ran = forcelab("run", str(spec), "--out", str(rundir), "--workers", "2")
    assert ran.returncode == 0, ran.stderr
    reported = forcelab("report", str(rundir))
    assert reported.returncode == 0, reported.stderr

    metrics = pl.read_parquet(rundir / "metrics.parquet")
    assert metrics.height == 5
    assert set(METRIC_COLUMNS) <= set(metrics.columns)
    assert metrics.schema["peak_contact_force_n"] == pl.Float64
    assert metrics.schema["success"] == pl.Boolean
    assert metrics.schema["contact_losses"].is_integer()
    peg = metrics.filter(pl.col("scene") == "peg")
    assert peg["insertion_time_s"].null_count() < peg.height  # defined for pegs that went in
    assert metrics.filter(pl.col("scene") == "plate")["insertion_time_s"].null_count() == 1  # not for plates

    report = rundir / "report"
    html = (report / "index.html").read_text()
    assert (report / "report.md").exists()
    referenced = set(re.findall(r'(?:src|href)="([^"#:]+)"', html))
    assert referenced, "the report shows no figure"
    for name in referenced:
        assert (report / name).exists(), f"index.html references a missing file: {name}"
    for claim_section in ("3.2.1", "3.2.2", "3.2.3", "2.4", "2.3", "3.3"):
        assert claim_section in html


def test_a_gain_set_comparison_is_reported_side_by_side(tmp_path):
    spec = tmp_path / "compare.toml"
    spec.write_text("""
[defaults]
speed_mps = 0.04
hold_s = 0.2
[gain_sets.soft.impedance_inner]
kd_compliant = [120.0, 120.0, 0.6]
[[grid]]
controller = ["impedance_inner"]
gain_set = ["default", "soft"]
""")
    rundir = tmp_path / "run"
    assert forcelab("run", str(spec), "--out", str(rundir), "--workers", "1").returncode == 0
    reported = forcelab("report", str(rundir))
    assert reported.returncode == 0, reported.stderr
    text = (rundir / "report" / "report.md").read_text()
    section = text[text.index("### Gain sets side by side"):]
    assert "| impedance_inner | default | defaults |" in section
    assert '| impedance_inner | soft | {"kd_compliant":[120.0,120.0,0.6]} |' in section
