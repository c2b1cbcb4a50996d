"""The whole pipeline as a user runs it: forcelab run, then forcelab report, on a small real grid."""

from __future__ import annotations

import re
import subprocess
import sys
from html import unescape
from pathlib import Path

import polars as pl
import pytest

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
[[grid]]
scene = ["peg"]
controller = ["impedance"]
clearance_mm = [1.0]
friction = [false]
seed = [1, 0]
"""
# The figures the report's rule draws of SMALL: the paper's laws (here impedance_inner) at the
# nominal parameters, and every law with friction off at its lowest seed; not hybrid_pf (no paper
# figure), not the plate (its grid varies press_mm: not nominal), not seed 1.
DRAWN = {
    "peg-c1mm-impedance_inner-s0": ("clearance 1 mm", "impedance_inner", "nominal parameters",
                                    "the paper's Fig. 2"),
    "peg-c0.5mm-impedance_inner-s0": ("clearance 0.5 mm", "impedance_inner", "nominal parameters",
                                      "the paper's Fig. 2"),
    "peg-c1mm-impedance-s0-frictionfalse": ("clearance 1 mm", "impedance", "friction off",
                                            "no figure of the paper"),
}


def forcelab(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "forcelab", *args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("small")
    spec = root / "small.toml"
    spec.write_text(SMALL)
    rundir = root / "run"
    ran = forcelab("run", str(spec), "--out", str(rundir), "--workers", "2")
    assert ran.returncode == 0, ran.stderr
    reported = forcelab("report", str(rundir))
    assert reported.returncode == 0, reported.stderr
    return rundir


def test_run_then_report_on_a_small_grid(small_run):
    rundir = small_run
    metrics = pl.read_parquet(rundir / "metrics.parquet")
    assert metrics.height == 7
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


def test_the_report_draws_one_figure_per_condition_and_law_the_rule_picks(small_run):
    report = small_run / "report"
    html = (report / "index.html").read_text()
    found = re.findall(r'<figure id="([^"]+)"><img src="(fig_([^"]+)\.png)"[^>]*><figcaption>([^<]*)<', html)
    per_trial = {name: (anchor, png, caption) for anchor, png, name, caption in found
                 if name.startswith(("peg-", "plate-"))}
    assert set(per_trial) == set(DRAWN)
    for trial, words in DRAWN.items():
        anchor, png, caption = per_trial[trial]
        for word in ("Peg-in-hole", "seed 0", *words):
            assert word in unescape(caption), (trial, word, caption)
        assert f'href="#{anchor}"' in html  # the scene's index links it
        assert (report / png).stat().st_size > 20_000  # drawn, not an empty canvas


def test_the_report_never_prints_a_raw_grid_label(small_run):
    """Labels such as 'frictionfalse' or 'press_mm5' are written in words wherever the report
    names a trial (figure captions, the index, the metric tables); trial ids and file names are
    the only places they remain."""
    metrics = pl.read_parquet(small_run / "metrics.parquet")
    labels = {label for label in metrics["label"].to_list() if label}
    assert labels == {"frictionfalse", "press_mm5"}
    for page in ((small_run / "report" / "index.html").read_text(),
                 (small_run / "report" / "report.md").read_text()):
        text = re.sub(r"<[^>]*>|\]\([^)]*\)", " ", page)  # tags, attributes and link targets
        for trial in metrics["trial_id"].to_list():
            text = text.replace(trial, "")
        for label in labels:
            assert label not in text, label
    table = (small_run / "report" / "report.md").read_text()
    assert "| impedance (friction off) |" in table and "| impedance_inner (press 5 mm) |" in table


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
