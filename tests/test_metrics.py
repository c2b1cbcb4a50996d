"""Metrics, claims and report (analysis/) on synthetic trials with answers known by construction.

The logs are written through the trials' own recorder (trials.recorder.TrialRecorder) with a
``trial`` metadata record in the runner's format, so the loading path is tested with them:
a peg trial (a reference step with overshoot, a lagging approach, a one-sample force spike, a
short and a long contact gap), a plate trial (a 5-step selection switch at a known time with a
force spike inside its window and a bigger one outside it, a tilt that aligns with one noisy
sample), a noisy onset, a truncated log, a log missing topics, and a trial with no log at all.
"""

from __future__ import annotations

import html
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import orjson
import polars as pl
import pytest
from mcap.writer import Writer

from analysis import claims as C
from analysis import logs
from analysis.document import display_unit, fmt
from analysis.metrics import DESIGN_COLUMNS, MECHANISM_COLUMNS, SCHEMA
from analysis.naming import describe, variation
from analysis.pipeline import RunDirError, analyse_trial, compute_metrics, frame_of
from analysis.registry import METRICS
from analysis.report import main, write_report
from contract.records import check_trial_record
from trials.params import TrialParams
from trials.recorder import Tick, TrialRecorder, partial_path
from trials.runner import trial_metadata
from trials.tasks import build, make_controller

DT = 1e-3


def metadata(trial_id: str, scene: str, controller: str, n: int, **extra) -> dict:
    """A ``trial`` record in the contract's format: a real trial's record, with the scene,
    trajectory and task of these synthetic signals; checked against the schema."""
    setup = build(TrialParams(scene=scene, controller=controller))
    real = trial_metadata(setup, make_controller(setup).gains)
    if scene == "peg":
        scene_record = {"clearance_mm": 0.5, "peg_diameter_mm": 30.0,
                        "bore_diameter_mm": 30.5, "entry_y_m": 0.51, "axis_z_m": 0.3,
                        "bottom_y_m": 0.5405, "depth_mm": 30.5, "chamfer_mm": 2.0,
                        "polygons": {"bottom": [[0.5405, 0.2], [0.56, 0.2], [0.56, 0.4]]}}
        trajectory = {"start": [0.50, 0.3, 0.0], "end": [0.54, 0.3, 0.0], "force": [0.0, 0.0, 0.0]}
        task = {"force_axes": [False, True, False], "approach_axis": 0, "switch_start_m": None}
    else:
        scene_record = {"tilt_deg": 3.0, "wall_y_m": 0.65, "wall_center_z_m": 0.3,
                        "polygons": {"wall": [[0.65, 0.1], [0.7, 0.1], [0.7, 0.5], [0.65, 0.5]]}}
        trajectory = {"start": [0.63, 0.3, math.radians(3)], "end": [0.665, 0.3, math.radians(3)],
                      "force": [10.0, 0.0, 0.0]}
        task = {"force_axes": [True, False, True], "approach_axis": 0, "switch_start_m": 0.645}
    trajectory["duration_s"] = n * DT
    params = {**real["params"], "controller": controller, "scene": scene, "seed": 0, "clearance_mm": 0.5,
              "tilt_deg": 3.0, "misalignment_mm": -14.0, "friction": True,
              "sensor_noise_n": 0.3, "env_stiffness_n_per_m": 0.0, "model_mass_scale": 1.0,
              "gains": {}, "label": ""}
    record = {**real, "trial_id": trial_id, "params": params, "scene": {**real["scene"], **scene_record},
              "trajectory": {**real["trajectory"], **trajectory}, "task": {**real["task"], **task},
              "software": {"forcelab": "test", "engine": "chipmunk 7.3.1"}, **extra}
    return check_trial_record(record)


def blank(n: int) -> dict[str, np.ndarray]:
    t = np.arange(n) * DT
    sig = {name: np.zeros((n, 3)) for name in ("q", "qd", "tau", "tau_friction", "ee", "ee_desired",
                                                "ee_reference", "wrench", "contact")}
    sig["selection"] = np.ones((n, 3))
    sig.update(t=t, in_contact=np.zeros(n, dtype=bool), max_penetration=np.zeros(n))
    return sig


def ticks(sig: dict[str, np.ndarray]) -> list[Tick]:
    names = ("q", "qd", "tau", "tau_friction", "ee", "ee_desired", "ee_reference", "wrench",
             "contact", "selection")
    return [Tick(t=float(sig["t"][i]), in_contact=bool(sig["in_contact"][i]),
                 max_penetration=float(sig["max_penetration"][i]),
                 **{k: sig[k][i] for k in names}) for i in range(len(sig["t"]))]


def record(path: Path, sig: dict, meta: dict, *, finish: bool = True, keep: int | None = None,
           chunk: int = 500) -> Path:
    """Write a log; ``finish=False`` leaves the ``.partial`` of a writer that died after ``keep``
    ticks (its flushed chunks only), as a killed trial would."""
    rec = TrialRecorder(path, None, meta, {"environment": meta["scene"]["polygons"]},
                        chunk_ticks=chunk)
    for tick in ticks(sig)[: keep or len(sig["t"])]:
        rec.append(tick)
    if finish:
        rec.finish()
        return path
    kept = path.with_name(path.name + ".partial.keep")
    shutil.copy(partial_path(path), kept)
    rec.abort()
    kept.rename(partial_path(path))
    return partial_path(path)


# --- the synthetic trials ------------------------------------------------------------------------

PEG_N = 3000


def peg_signals() -> dict[str, np.ndarray]:
    """Peg: X_d along y from 0.50 at 0.02 m/s; free space with a (0.3, 0.4) mm error until contact
    at t = 1.0 s; the tip at 0.530 m until 1.6 s, then at 0.5396 m (within the path's 0.5 mm
    stand-off from the bottom, 0.5405, of its end, 0.54);
    X_r steps up in z at contact with overshoot (+20 mm at 1.05 s) to +14 mm from 1.5 s; contact
    force (fy, fz) = (-5, -3) N with a one-sample fz = +50 N at 1.2 s; contact gaps of 10 ms (a
    loss), 3 ms and 4 ms (chatter; the 4 ms one at 2.0 s, after contact onset + 0.5 s)."""
    s = blank(PEG_N)
    t = s["t"]
    y_d = np.minimum(0.50 + 0.02 * t, 0.54)
    s["ee_desired"][:, 0], s["ee_desired"][:, 1] = y_d, 0.3
    ref_z = np.full(PEG_N, 0.3)
    step = t >= 1.0
    ref_z[step] = 0.314 + 0.006 * np.exp(-((t[step] - 1.05) / 0.02) ** 2)
    ref_z[t >= 1.5] = 0.314
    s["ee_reference"][:, 0], s["ee_reference"][:, 1] = y_d, ref_z
    free = t < 1.0
    s["ee"][:, 0] = np.where(free, y_d - 0.0003, np.where(t < 1.6, 0.530, 0.5396))
    s["ee"][:, 1] = np.where(free, 0.3 + 0.0004, ref_z)
    touching = t >= 1.0
    touching[1300:1310] = False  # a 10 ms loss
    touching[1400:1403] = False  # 3 ms: ignored
    touching[2000:2004] = False  # 4 ms: ignored too, but not in contact
    s["in_contact"] = touching
    s["contact"][touching, 0] = -5.0
    s["contact"][touching, 1] = -3.0
    s["contact"][1200, 1] = 50.0
    s["max_penetration"][touching] = 1e-6
    s["max_penetration"][1700] = 2.5e-6
    return s


PLATE_N = 3000


def plate_signals() -> dict[str, np.ndarray]:
    """Plate: S on (y, theta) steps 1 -> 0.8 ... 0 every 0.1 s from t = 0.8 s (done at 1.2 s);
    contact from 1.0 s with F_e,y = 10 N, a spike of 80 N at 1.45 s (in the switch window, which
    ends 0.2 s after the later of its end, 1.2 s, and 0.5 s after its start: 1.5 s) and of 200 N
    at 1.55 s (after it); theta from 3 deg at 1.0 s falling
    3 deg/s, held at 0.09 deg from 1.97 s, with one 0.25 deg sample at 2.3 s; in the last 0.5 s
    F_e,y alternates 11 / 9 N (error 1 N). tau from (5, -3, 1) N m steps by +60 (joint 1) into
    0.799 s, just before the switch, +45 (joint 2) into its first sample, 0.8 s, -40 (joint 3) into
    1.215 s, within 20 ms of its completion, and -100 (joint 1) into 1.25 s, after; joint 3 has a
    one-sample -120 N m spike at 2.0 s."""
    s = blank(PLATE_N)
    t = s["t"]
    s["ee_desired"][:, 0] = 0.63 + 0.01 * t
    s["ee_desired"][:, 1] = 0.3
    s["ee_desired"][:, 2] = math.radians(3)
    s["ee_reference"][:] = s["ee_desired"]
    s["ee"][:, 0] = np.where(t < 1.0, s["ee_desired"][:, 0] - 0.002, 0.65)
    s["ee"][:, 1] = 0.3
    theta_deg = np.where(t < 1.0, 3.0, np.maximum(3.0 - 3.0 * (t - 1.0), 0.09))
    theta_deg[2300] = 0.25
    s["ee"][:, 2] = np.radians(theta_deg)
    for k, level in enumerate((0.8, 0.6, 0.4, 0.2, 0.0)):
        s["selection"][800 + 100 * k:, 0] = level
        s["selection"][800 + 100 * k:, 2] = level
    touching = t >= 1.0
    s["in_contact"] = touching
    s["contact"][touching, 0] = -10.0
    s["contact"][1450, 0] = -80.0
    s["contact"][1550, 0] = -200.0
    s["contact"][2500:, 0] = np.where(np.arange(500) % 2 == 0, -11.0, -9.0)
    s["tau"][:] = (5.0, -3.0, 1.0)
    s["tau"][799:, 0] += 60.0
    s["tau"][800:, 1] += 45.0
    s["tau"][1215:, 2] -= 40.0
    s["tau"][1250:, 0] -= 100.0
    s["tau"][2000, 2] = -120.0
    return s


def onset_signals() -> dict[str, np.ndarray]:
    """A noisy onset: single touching samples at 0.500 and 0.502 s, sustained contact from 1.0 s."""
    s = blank(1500)
    s["ee"][:, 0] = s["ee_desired"][:, 0] = 0.5 + 0.01 * s["t"]
    s["in_contact"][[500, 502]] = True
    s["in_contact"][1000:] = True
    s["contact"][s["in_contact"], 0] = -1.0
    return s


def abrupt_signals() -> dict[str, np.ndarray]:
    """Plate: S on (y, theta) from 1 to 0 at once at 0.8 s; tau steps by 30 N m (joint 2) into
    0.815 s, within 20 ms of the switch, and by 50 N m into 0.83 s, after."""
    s = blank(1500)
    s["selection"][800:, 0] = s["selection"][800:, 2] = 0.0
    s["tau"][815:, 1] += 30.0
    s["tau"][830:, 1] += 50.0
    return s


RIPPLE_HZ = 50.0  # a whole number of periods in the 0.2 s moving average


def ripple_signals() -> dict[str, np.ndarray]:
    """Peg, 2 s: contact from 0.5 s with the in-plane force along (0.6, 0.8), 20 N with a
    one-sample 100 N spike at 0.7 s (before onset + 0.5 s) and from 0.9 s a 2 N oscillation;
    tau = (10, -7, 2) N m with, from 1.3 s, 3 and 4 N m oscillations on joints 1 and 2, and a 20 N m
    one on joint 3 from 0.5 to 1.3 s (before the last 0.5 s)."""
    s = blank(2000)
    t = s["t"]
    wave = np.sin(2 * math.pi * RIPPLE_HZ * t)
    s["in_contact"] = t >= 0.5
    magnitude = np.where(t >= 0.9, 20.0 + 2.0 * wave, 20.0)
    magnitude[700] = 100.0
    s["contact"][:, 0] = -0.6 * magnitude * s["in_contact"]
    s["contact"][:, 1] = -0.8 * magnitude * s["in_contact"]
    s["tau"][:] = (10.0, -7.0, 2.0)
    late = t >= 1.3
    s["tau"][late, 0] += 3.0 * wave[late]
    s["tau"][late, 1] += 4.0 * np.sin(2 * math.pi * RIPPLE_HZ * t[late] + 1.0)
    s["tau"][~late & (t >= 0.5), 2] += 20.0 * wave[~late & (t >= 0.5)]
    return s


MSD_N = 2000
M_KG, B_NS_PER_M, K_N_PER_M = 4.0, 90.0, 800.0


def msd_signals(parts: tuple[tuple[float, float, float], ...] = ((1e-3, 3.0, 0.0), (5e-4, 11.0, 0.3)),
                offset_m: float = -2e-3, fast: tuple[float, float, float] | None = None) -> dict[str, np.ndarray]:
    """Peg: a true mass-spring-damper along Z. X_d rises 10 mm/s in z; in contact (from 0.3 s,
    with a flight out of it from 1.0 to 1.1 s) e = z - z_d = offset + sum a sin(2 pi f t + phi)
    over ``parts`` (a, f, phi) and /contact fz = M e'' + B e' + K e from the analytic derivatives;
    out of contact the tool is 5 mm further and fz = 0. In Y the tool wobbles 1 mm behind y_d at
    2 Hz under fy = -5 N. ``fast`` (a, f, m): one more motion, faster than the fit's band, whose
    force follows a mass m instead of M (as an arm does above its force filter's cut-off)."""
    s = blank(MSD_N)
    t = s["t"]
    e, e_rate, e_acc = np.full(MSD_N, offset_m), np.zeros(MSD_N), np.zeros(MSD_N)
    for a, hz, phase in parts:
        w = 2 * math.pi * hz
        e += a * np.sin(w * t + phase)
        e_rate += a * w * np.cos(w * t + phase)
        e_acc -= a * w * w * np.sin(w * t + phase)
    touching = t >= 0.3
    touching[1000:1100] = False
    s["in_contact"] = touching
    s["ee_desired"][:, 0], s["ee_desired"][:, 1] = 0.5, 0.3 + 0.01 * t
    s["ee"][:, 0] = 0.499 + 5e-4 * np.sin(2 * math.pi * 2.0 * t)
    s["ee"][:, 1] = s["ee_desired"][:, 1] + e + np.where(touching, 0.0, 5e-3)
    s["contact"][touching, 0] = -5.0
    force = M_KG * e_acc + B_NS_PER_M * e_rate + K_N_PER_M * e
    if fast is not None:
        a, hz, mass = fast
        w = 2 * math.pi * hz
        e = e + a * np.sin(w * t)
        force = force + (-mass * w * w * a + K_N_PER_M * a) * np.sin(w * t) + B_NS_PER_M * a * w * np.cos(w * t)
        s["ee"][:, 1] = s["ee_desired"][:, 1] + e + np.where(touching, 0.0, 5e-3)
    s["contact"][touching, 1] = force[touching]
    return s


@pytest.fixture(scope="module")
def mechanisms(tmp_path_factory) -> dict[str, dict]:
    """Metrics rows of single logs for the mechanism metrics: an abrupt switch, torque and force
    ripple, a mass-spring-damper (on gains whose Y and Z differ), and one on a single sinusoid."""
    root = tmp_path_factory.mktemp("mechanisms")
    msd_meta = metadata("msd", "peg", "impedance_inner", MSD_N)
    msd_meta["gains"] = {**msd_meta["gains"], "md": [3.0, 4.0, 0.05], "kd_compliant": [500.0, 800.0, 3.0]}
    logs = {"abrupt": (abrupt_signals(), metadata("abrupt", "plate", "hybrid_pf_abrupt", 1500)),
            "ripple": (ripple_signals(), metadata("ripple", "peg", "impedance", 2000)),
            "msd": (msd_signals(), msd_meta),
            "msd_fast": (msd_signals(fast=(2e-5, 100.0, 0.5)), msd_meta),
            "sine": (msd_signals(((1e-3, 5.0, 0.0),), 0.0), msd_meta)}
    rows = {}
    for name, (sig, meta) in logs.items():
        path = record(root / f"{name}.mcap", sig, meta)
        rows[name] = analyse_trial(name, str(path), None)
    return rows


@pytest.fixture(scope="module")
def rundir(tmp_path_factory) -> Path:
    """A run directory: peg, plate, noisy onset, a killed trial, a trial missing topics, an index
    row with no log (diverged), and a complete log no index row names."""
    root = tmp_path_factory.mktemp("run")
    trials = root / "trials"
    trials.mkdir()
    record(trials / "peg-a.mcap", peg_signals(), metadata("peg-a", "peg", "impedance_inner", PEG_N))
    record(trials / "plate-a.mcap", plate_signals(),
           metadata("plate-a", "plate", "hybrid_pf", PLATE_N))
    record(trials / "onset.mcap", onset_signals(), metadata("onset", "peg", "implicit", 1500))
    record(trials / "killed.mcap", peg_signals(), metadata("killed", "peg", "impedance", PEG_N),
           finish=False, keep=1700)  # 1500 ticks on disk (3 chunks), 200 lost
    record(trials / "extra.mcap", onset_signals(), metadata("extra", "peg", "implicit", 1500))
    # a log with /ee only (another robot's recording, say) and the trial record
    with open(trials / "bare.mcap", "wb") as f:
        writer = Writer(f)
        writer.start()
        meta = metadata("bare", "peg", "joint_pd", 100)
        writer.add_metadata("trial", {k: orjson.dumps(v).decode() for k, v in meta.items()})
        schema = writer.register_schema("p", "jsonschema", b'{"type":"object"}')
        channel = writer.register_channel("/ee", "json", schema)
        for k in range(100):
            writer.add_message(channel, k * 1_000_000,
                               orjson.dumps({"y": 0.5, "z": 0.3, "theta": 0.0}), k * 1_000_000)
        writer.finish()
    index = [{"trial_id": i, "status": "ok", "reason": "", "controller": c, "scene": sc,
              "seed": 0, "clearance_mm": 0.5, "tilt_deg": 3.0, "label": "", "wall_s": 1.0,
              "sim_s": 3.0}
             for i, c, sc in (("peg-a", "impedance_inner", "peg"), ("plate-a", "hybrid_pf", "plate"),
                              ("onset", "implicit", "peg"), ("bare", "joint_pd", "peg"))]
    index.append({"trial_id": "lost", "status": "diverged", "reason": "runaway at t = 0.1 s",
                  "controller": "hybrid_pf_abrupt", "scene": "plate", "seed": 0,
                  "clearance_mm": 0.5, "tilt_deg": 3.0, "label": "", "wall_s": 0.1, "sim_s": 0.1})
    pl.DataFrame(index).write_parquet(root / "index.parquet")
    (root / "spec.toml").write_text('name = "synthetic"\n')
    return root


@pytest.fixture(scope="module")
def metrics(rundir) -> pl.DataFrame:
    return compute_metrics(rundir, use_cache=False)


def row(metrics: pl.DataFrame, trial: str) -> dict:
    return metrics.filter(pl.col("trial_id") == trial).row(0, named=True)


# --- every metric against its known answer ---------------------------------------------------------

def test_peg_metrics_match_their_construction(metrics):
    r = row(metrics, "peg-a")
    assert (r["controller"], r["scene"], r["clearance_mm"], r["tilt_deg"], r["seed"]) == (
        "impedance_inner", "peg", 0.5, None, 0)
    assert r["status"] == "ok" and r["log"] == "complete" and r["problems"] == ""
    assert r["contact_onset_s"] == pytest.approx(1.0)
    assert r["insertion_time_s"] == pytest.approx(0.6)  # 1.6 s at depth - 1.0 s onset
    assert r["peak_contact_force_n"] == pytest.approx(math.hypot(5.0, 50.0))  # the spike
    assert r["reference_shift_z_m"] == pytest.approx(0.014)  # after the overshoot, not its peak
    assert r["switch_time_s"] is None and r["switch_transient_n"] is None  # no switch
    assert r["steady_force_error_n"] == pytest.approx(3.0)  # |F_e,z - 0|, F_e = -contact
    assert r["max_penetration_m"] == pytest.approx(2.5e-6)
    assert r["tracking_rmse_m"] == pytest.approx(0.0005)  # hypot(0.3, 0.4) mm before contact
    assert r["alignment_time_s"] is None and r["final_tilt_deg"] is None  # plate only
    assert r["contact_losses"] == 1  # the 10 ms gap; the 3 ms one is chatter
    assert r["success"] is True  # full depth at the end, peak within the sensor's range
    assert r["insertion_depth_m"] == pytest.approx(0.5396 - 0.51)  # below the entry face
    reach = sum(link["length_m"] for link in r_arm()["links"]) + r_arm()["tool"]["length_m"]
    # q = 0: the arm lies along +Y, so fz = 50 N at the TCP loads joint 1 with 50 N x the whole reach
    assert r["peak_contact_torque_nm"] == pytest.approx(50.0 * reach)
    assert r["target_force_n"] == 0.0 and r["switch_engaged"] is None  # no switch
    assert r["force_envelope_n"] is None  # a 1 s hold: too short to see an envelope grow
    assert r["unavailable"] == ""


def r_arm() -> dict:
    return metadata("x", "peg", "impedance_inner", 10)["arm"]


def test_plate_metrics_match_their_construction(metrics):
    r = row(metrics, "plate-a")
    assert (r["scene"], r["clearance_mm"], r["tilt_deg"]) == ("plate", None, 3.0)
    assert r["contact_onset_s"] == pytest.approx(1.0)
    assert r["switch_time_s"] == pytest.approx(0.8)
    assert r["switch_transient_n"] == pytest.approx(80.0)  # window 0.8 .. max(1.2, 1.3) + 0.2 s
    assert r["peak_contact_force_n"] == pytest.approx(200.0)  # the spike after the window
    assert r["steady_force_error_n"] == pytest.approx(1.0)  # |11 - 10|, |9 - 10|
    assert r["final_tilt_deg"] == pytest.approx(0.09)
    assert r["alignment_time_s"] == pytest.approx(1.301)  # for good: after the 2.3 s blip
    assert r["tracking_rmse_m"] == pytest.approx(0.002)
    assert r["insertion_time_s"] is None and r["reference_shift_z_m"] == pytest.approx(0.0)
    assert r["contact_losses"] == 0 and r["success"] is True


def test_a_noisy_onset_is_the_first_touch_and_one_loss(metrics):
    r = row(metrics, "onset")
    assert r["contact_onset_s"] == pytest.approx(0.5)
    assert r["contact_losses"] == 1  # 0.503 .. 1.0 s; the 1 ms gap at 0.501 s is ignored
    assert r["tracking_rmse_m"] == pytest.approx(0.0)
    assert r["insertion_time_s"] is None  # never at depth
    assert r["success"] is False  # not at depth


def test_a_killed_trial_gives_what_its_log_holds(metrics):
    r = row(metrics, "killed")
    assert r["status"] == "partial" and r["log"] == "partial" and r["log_file"].endswith(".partial")
    assert "truncated after" in r["problems"]
    assert r["contact_onset_s"] == pytest.approx(1.0)
    assert r["peak_contact_force_n"] == pytest.approx(math.hypot(5.0, 50.0))
    assert r["contact_losses"] == 1
    for name in ("success", "insertion_time_s", "reference_shift_z_m", "steady_force_error_n"):
        assert r[name] is None, name
        assert f"{name}:" in r["unavailable"]  # null with a reason, not "does not apply"
    assert "before the trial's end" in r["unavailable"]


def test_missing_topics_and_logs_give_nulls_with_reasons(metrics):
    bare = row(metrics, "bare")
    assert bare["log"] == "complete" and bare["controller"] == "joint_pd"
    assert bare["peak_contact_force_n"] is None
    assert "peak_contact_force_n: topic /contact missing from the log" in bare["unavailable"]
    lost = row(metrics, "lost")
    assert (lost["status"], lost["log"], lost["reason"]) == ("diverged", "missing",
                                                             "runaway at t = 0.1 s")
    assert lost["controller"] == "hybrid_pf_abrupt" and lost["success"] is False
    assert lost["tilt_deg"] == 3.0 and lost["clearance_mm"] is None
    assert row(metrics, "extra")["status"] == "unindexed"


def test_the_switch_torque_jump_spans_the_switch_and_20_ms_after_it(metrics, mechanisms):
    # into the switch's first sample: 45; the 60 just before it and the 100 after it do not count
    assert row(metrics, "plate-a")["switch_torque_jump_nm"] == pytest.approx(45.0)
    assert mechanisms["abrupt"]["switch_torque_jump_nm"] == pytest.approx(30.0)  # 15 ms after
    assert row(metrics, "peg-a")["switch_torque_jump_nm"] is None  # no switch


def test_peak_torque_is_the_largest_magnitude_on_any_joint(metrics):
    assert row(metrics, "plate-a")["peak_torque_nm"] == pytest.approx(120.0)  # the -120 N m spike
    assert row(metrics, "peg-a")["peak_torque_nm"] == pytest.approx(0.0)


def test_torque_ripple_is_the_fast_part_over_the_last_half_second(mechanisms):
    # 3 and 4 N m amplitudes: RMS 3/sqrt 2 and 4/sqrt 2, root-sum-square 5/sqrt 2; the offsets
    # and the 20 N m oscillation before the window do not count
    assert mechanisms["ripple"]["torque_ripple_nm"] == pytest.approx(5.0 / math.sqrt(2.0), rel=0.01)


def test_the_contact_is_judged_from_onset_plus_half_a_second(metrics, mechanisms):
    assert row(metrics, "peg-a")["in_contact_fraction"] == pytest.approx(1496 / 1500)  # the 4 ms gap
    assert row(metrics, "plate-a")["in_contact_fraction"] == pytest.approx(1.0)
    # the in-plane magnitude's 2 N oscillation; the 100 N spike before onset + 0.5 s does not count
    assert mechanisms["ripple"]["force_ripple_n"] == pytest.approx(math.sqrt(2.0), rel=0.01)
    assert mechanisms["abrupt"]["in_contact_fraction"] is None  # never touched
    assert mechanisms["abrupt"]["force_ripple_n"] is None


def test_the_fit_recovers_a_mass_spring_damper_along_the_force_axis(mechanisms):
    r = mechanisms["msd"]
    assert r["realised_stiffness_n_per_m"] == pytest.approx(K_N_PER_M, rel=0.02)
    assert r["realised_damping_ns_per_m"] == pytest.approx(B_NS_PER_M, rel=0.02)
    assert r["realised_mass_kg"] == pytest.approx(M_KG, rel=0.02)
    # the target on Z from the logged gains: Kd, Md and the critical 2 sqrt(Kd Md)
    assert r["target_stiffness_n_per_m"] == pytest.approx(800.0)
    assert r["target_mass_kg"] == pytest.approx(4.0)
    assert r["target_damping_ns_per_m"] == pytest.approx(2.0 * math.sqrt(800.0 * 4.0))


def test_the_fit_reads_the_impedance_in_its_band_not_the_arm_above_it(mechanisms):
    # a 100 Hz motion of 0.02 mm whose force follows 0.5 kg: unfiltered, its e'' (8 m/s^2) would
    # outweigh the 3 and 11 Hz motions' and pull M towards 0.5 kg
    r = mechanisms["msd_fast"]
    assert r["realised_mass_kg"] == pytest.approx(M_KG, rel=0.05)
    assert r["realised_damping_ns_per_m"] == pytest.approx(B_NS_PER_M, rel=0.05)
    assert r["realised_stiffness_n_per_m"] == pytest.approx(K_N_PER_M, rel=0.02)


def test_an_undetermined_fit_and_a_law_without_a_target_are_null(metrics, mechanisms):
    sine = mechanisms["sine"]  # e'' is -w^2 e: the regressors are collinear
    for name in ("realised_stiffness_n_per_m", "realised_damping_ns_per_m", "realised_mass_kg"):
        assert sine[name] is None and f"{name}: regressors nearly collinear" in sine["not_applicable"]
    onset = row(metrics, "onset")  # implicit: a stiffness only (kpx_compliant on Z)
    assert onset["target_stiffness_n_per_m"] == pytest.approx(600.0)
    assert onset["target_damping_ns_per_m"] is None and onset["target_mass_kg"] is None
    assert onset["realised_stiffness_n_per_m"] is None  # e = 0 throughout
    plate = row(metrics, "plate-a")  # hybrid_pf: no target impedance
    assert all(plate[f"target_{n}"] is None for n in ("stiffness_n_per_m", "damping_ns_per_m", "mass_kg"))


def test_metrics_parquet_has_every_design_column_with_its_dtype(rundir, metrics):
    saved = pl.read_parquet(rundir / "metrics.parquet")
    design = len(DESIGN_COLUMNS)
    assert tuple(saved.columns[:design]) == DESIGN_COLUMNS
    assert tuple(saved.columns[design: design + len(MECHANISM_COLUMNS)]) == MECHANISM_COLUMNS
    assert saved.height == 7 and saved.equals(metrics)
    # the contract's dtypes, written out here rather than read from the code under test
    strings = {"trial_id", "controller", "scene", "status"}
    integers = {"seed", "contact_losses"}
    for name in DESIGN_COLUMNS + MECHANISM_COLUMNS:
        want = (pl.String if name in strings else pl.Int64 if name in integers
                else pl.Boolean if name in ("success", "switch_engaged") else pl.Float64)
        assert saved.schema[name] == want, name
    assert all(METRICS[name].definition and METRICS[name].function.__doc__ for name in METRICS)


def test_unchanged_logs_reuse_rows_and_a_changed_log_is_recomputed(rundir, metrics):
    again = compute_metrics(rundir)
    assert again.equals(metrics)
    shutil.copy(rundir / "trials" / "onset.mcap", rundir / "trials" / "extra.mcap")
    refreshed = compute_metrics(rundir)  # same content, new mtime: recomputed, same values
    assert row(refreshed, "extra")["cache_key"] != row(metrics, "extra")["cache_key"]
    assert row(refreshed, "extra")["contact_onset_s"] == row(metrics, "extra")["contact_onset_s"]


def test_the_fast_reader_matches_the_mcap_library(rundir):
    path = rundir / "trials" / "plate-a.mcap"
    wanted = {"/ee", "/contact", "/selection"}
    with open(path, "rb") as f:
        size = path.stat().st_size
        fast = logs._read_by_message_index(f, size, wanted)
        f.seek(0)
        slow = logs._read_indexed(f, size, wanted)
    assert fast.times == slow.times and fast.payloads == slow.payloads
    assert fast.metadata == slow.metadata


def test_analyse_trial_tolerates_an_unreadable_file(tmp_path):
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    r = analyse_trial("junk", str(tmp_path / "junk.mcap"), None)
    assert r["log"] == "unreadable" and "bad magic" in r["problems"]
    assert r["peak_contact_force_n"] is None and r["status"] == "unindexed"


# --- claims: verdicts by their stated rules ------------------------------------------------------

def table_of(rows: list[dict]) -> pl.DataFrame:
    base = {"scene": "peg", "seed": 0, "status": "ok", "label": "", "friction": True,
            "sensor_noise_n": 0.3, "log": "complete", "contact_onset_s": 2.0}  # in contact unless said
    return frame_of([{**base, "trial_id": f"t{i}", **r} for i, r in enumerate(rows)])


def verdict(frame: pl.DataFrame, key: str) -> dict:
    return C.claims_table(frame).filter(pl.col("key") == key).row(0, named=True)


def peg_pairs(values_a, values_b, metric, a="implicit", b="impedance_inner", **other):
    rows = []
    for c, (va, vb) in zip((10.0, 1.0, 0.5, 0.01), zip(values_a, values_b)):
        rows.append({"controller": a, "clearance_mm": c, metric: va, **other})
        rows.append({"controller": b, "clearance_mm": c, metric: vb, **other})
    return rows


@pytest.mark.parametrize("implicit, expected", [
    ((30, 30, 30, 30), C.REPRODUCED),
    ((30, 30, 21, 21), C.PARTLY),  # 21 vs 20 is not "larger" (> 10 %)
    ((30, 20, 20, 20), C.NOT_REPRODUCED),
])
def test_a_comparison_claim_counts_the_comparisons_that_hold(implicit, expected):
    rows = peg_pairs(implicit, (20, 20, 20, 20), "peak_contact_force_n")
    for r in rows:
        r["steady_force_error_n"] = r["peak_contact_force_n"]
    assert verdict(table_of(rows), "implicit_vs_impedance")["verdict"] == expected


@pytest.mark.parametrize("shift_m, expected", [(0.0135, C.REPRODUCED), (0.011, C.PARTLY),
                                              (0.005, C.NOT_REPRODUCED)])
def test_a_calibrated_claim_is_measured_but_not_counted_as_evidence(shift_m, expected):
    rows = [{"controller": "impedance_inner", "clearance_mm": c, "reference_shift_z_m": shift_m}
            for c in (10.0, 1.0, 0.5)]
    table = C.claims_table(table_of(rows))
    result = table.filter(pl.col("key") == "reference_shift_1p4cm").row(0, named=True)
    assert result["verdict"] == C.CALIBRATED and result["note"].startswith("Calibrated: ")
    assert result["details"][0] == f"the test alone would say: {expected}"  # the about rule, on the median
    counts = C.tally(table)
    assert counts[C.CALIBRATED] == 2 and sum(counts[v] for v in C.TESTS) + 2 + counts[C.NOT_TESTED] == len(C.CLAIMS)


def test_claims_without_data_are_not_tested_and_every_claim_has_a_row():
    table = C.claims_table(table_of([{"controller": "joint_pd", "clearance_mm": 0.5}]))
    assert table["key"].to_list() == [c.key for c in C.CLAIMS] and table.height >= 14
    calibrated = {c.key for c in C.CLAIMS if c.calibrated_by}
    assert calibrated == {"contact_at_2s", "reference_shift_1p4cm"}
    assert set(table.filter(~pl.col("key").is_in(list(calibrated)))["verdict"]) == {C.NOT_TESTED}


def _seeded(controller: str, values, metric: str, **other) -> list[dict]:
    return [{"controller": controller, "clearance_mm": 0.5, "seed": i, metric: v, **other}
            for i, v in enumerate(values)]


@pytest.mark.parametrize("implicit, expected", [
    ((30, 31, 32, 33, 34), C.REPRODUCED),  # medians 32 vs 20, ranges apart
    ((30, 31, 32, 33, 15), C.NOT_REPRODUCED),  # median 31 > 1.1 x 20, but a seed at 15 overlaps
])
def test_a_larger_relation_must_hold_beyond_the_seeds_spread(implicit, expected):
    rows = (_seeded("implicit", implicit, "peak_contact_force_n")
            + _seeded("impedance_inner", (19, 20, 20, 20, 21), "peak_contact_force_n"))
    result = verdict(table_of(rows), "implicit_vs_impedance")
    assert result["verdict"] == expected
    assert "[19 N, 21 N; 5 seeds]" in result["details"][0]


def test_claims_are_evaluated_per_engine_and_a_verdict_that_differs_is_engine_dependent():
    def grid(engine: str, implicit_n: float) -> list[dict]:
        return [{**r, "engine": engine, "label": f"engine{engine}"}
                for r in peg_pairs((implicit_n,) * 4, (20,) * 4, "peak_contact_force_n")]

    frame = table_of(grid("mujoco", 20) + grid("chipmunk", 30))
    tables = C.claims_by_group(frame, C.ENGINE_AXIS)
    assert [(g.name, g.trials) for g, _ in tables] == [("chipmunk", 8), ("mujoco", 8)]
    verdicts = [t.filter(pl.col("key") == "implicit_vs_impedance")["verdict"].item() for _, t in tables]
    assert verdicts == [C.REPRODUCED, C.NOT_REPRODUCED]
    assert "implicit_vs_impedance" in C.engine_dependent(tables)
    same = C.claims_by_group(table_of(grid("mujoco", 30) + grid("chipmunk", 30)), C.ENGINE_AXIS)
    assert "implicit_vs_impedance" not in C.engine_dependent(same)
    assert C.holds_over(same)["implicit_vs_impedance"] == "reproduced at every tested value (chipmunk, mujoco)"


def test_claims_are_evaluated_per_environment_stiffness_with_the_nominal_one_the_headline():
    def grid(stiffness: float, label: str, implicit_n: float) -> list[dict]:
        return [{**r, "env_stiffness_n_per_m": stiffness, "label": label}
                for r in peg_pairs((implicit_n,) * 4, (20,) * 4, "peak_contact_force_n")]

    rows = (grid(1e5, "", 30) + grid(1e6, "env_stiffness_n_per_m1e+06", 30)
            + grid(0.0, "env_stiffness_n_per_m0", 20))
    frame = table_of(rows)
    assert verdict(frame, "implicit_vs_impedance")["measured"].startswith("implicit larger by > 10 % in 4/4")
    tables = C.claims_by_group(frame, C.ENVIRONMENT_AXIS)
    assert [(g.name, g.headline, g.trials) for g, _ in tables] == [
        ("1e5 N/m", True, 8), ("1e6 N/m", False, 8), ("rigid", False, 8)]
    verdicts = [t.filter(pl.col("key") == "implicit_vs_impedance")["verdict"].item() for _, t in tables]
    assert verdicts == [C.REPRODUCED, C.REPRODUCED, C.NOT_REPRODUCED]
    assert C.holds_over(tables)["implicit_vs_impedance"] == "reproduced at 1e5 N/m, 1e6 N/m of 1e5 N/m, 1e6 N/m, rigid"
    assert C.claims_by_group(table_of(grid(1e5, "", 30)), C.ENVIRONMENT_AXIS) == []  # one value: no table


def test_the_force_derivative_claim_compares_each_kdf_with_none_at_each_noise_level():
    rows = []
    for noise, ripple_nominal, ripple_10x in ((0.0, 0.1, 0.1), (1.0, 0.5, 2.0), (3.0, 0.5, 6.0)):
        for gains, label, ripple in (("{}", "", 0.5), ('{"kdf": 0.0}', "gain_setkdf0", 0.5),
                                     ('{"kdf": 40.0}', "gain_setkdf10x", ripple_10x)):
            rows.append({"controller": "hybrid_pf", "clearance_mm": 0.5, "sensor_noise_n": noise,
                         "gains": gains, "torque_ripple_nm": ripple, "force_ripple_n": ripple,
                         "label": "-".join(x for x in (label, f"sensor_noise_n{noise:g}") if x)})
    result = verdict(table_of(rows), "force_derivative_noise")
    # noise 1 and 3 N: Kdf nominal (no rise) and 10x (rises), on two metrics; noise 0 is the control
    assert result["measured"].startswith("the force derivative raises ripple by > 10 % in 4/8")
    assert result["verdict"] == C.PARTLY
    assert any("noise 3 N: torque_ripple_nm at Kdf 40" in d and d.endswith("-> holds") for d in result["details"])


# --- the report --------------------------------------------------------------------------------------

def test_report_references_only_files_that_exist(rundir, metrics, capsys):
    assert main(str(rundir)) == 1  # logs are missing (lost) or cut short (killed): said, and exit 1
    captured = capsys.readouterr()
    assert "7 trials analysed" in captured.out and "1 diverged" in captured.out
    assert "2 trials have no complete log" in captured.err
    report = rundir / "report"
    page = (report / "index.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"#]+)"', page)
    assert refs and all((report / ref).is_file() for ref in refs)
    assert "fig_peg-a.png" in refs  # the paper's laws only: no plate figure (hybrid_pf)
    md = (report / "report.md").read_text()
    page = html.unescape(page)
    for text in ("Claims of the paper", "Metric definitions", "What is missing", "Provenance",
                 "runaway at t = 0.1 s", "killed", 'name = "synthetic"'):
        assert text in page and text in md, text
    for name in METRICS:
        assert name in md
    assert all(f"{c.section} " in md for c in C.CLAIMS)


def test_tables_print_lengths_in_mm_and_stiffness_per_m_as_stored():
    assert (display_unit("max_penetration_m"), fmt("max_penetration_m", 0.0025)) == ("mm", "2.5")
    assert (display_unit("realised_stiffness_n_per_m"), fmt("realised_stiffness_n_per_m", 600.0)) == (
        "N/m", "600")
    assert display_unit("target_damping_ns_per_m") == "N s/m"


def test_write_report_reads_the_saved_metrics(rundir, metrics):
    written = write_report(rundir)
    assert written["html"].is_file() and written["markdown"].is_file()
    assert all(path.is_file() for path in written["figures"])


def test_a_figure_is_redrawn_only_when_what_it_shows_changes(rundir, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(rundir, run)
    for stale in (run / "report").glob("*"):
        stale.unlink()
    write_report(run, compute_metrics(run))
    figure, across = run / "report" / "fig_peg-a.png", run / "report" / "fig_clearance.png"
    drawn, drawn_across = figure.stat().st_mtime_ns, across.stat().st_mtime_ns
    write_report(run, compute_metrics(run))
    assert figure.stat().st_mtime_ns == drawn  # same log, same code: kept
    assert across.stat().st_mtime_ns == drawn_across  # a figure across trials, of the same rows: kept
    log = run / "trials" / "peg-a.mcap"
    os.utime(log, ns=(log.stat().st_atime_ns, log.stat().st_mtime_ns + 10**9))
    write_report(run, compute_metrics(run))
    assert figure.stat().st_mtime_ns != drawn  # the log changed: drawn again
    assert across.stat().st_mtime_ns != drawn_across


def test_a_missing_or_empty_rundir_is_one_line_and_status_2(tmp_path, capsys):
    assert main(str(tmp_path / "absent")) == 2
    err = capsys.readouterr().err
    assert err.startswith("forcelab report: no such run directory") and err.count("\n") == 1
    assert main(str(tmp_path)) == 2
    assert "neither index.parquet nor trial logs" in capsys.readouterr().err
    with pytest.raises(RunDirError):
        compute_metrics(tmp_path)


def test_end_to_end_on_a_small_real_grid(tmp_path):
    """Real trials (two controllers x two clearances, a fast approach) -> metrics -> report."""
    from trials.batch import run_batch
    from trials.spec import parse

    spec = parse('name = "e2e"\n[defaults]\nspeed_mps = 0.05\nhold_s = 0.2\n[[grid]]\n'
                 'scene = ["peg"]\ncontroller = ["impedance_inner", "hybrid_impedance"]\n'
                 'clearance_mm = [1.0, 0.5]\n', "e2e")
    run = tmp_path / "run"
    run_batch(spec, run, workers=1)
    assert main(str(run)) == 0
    saved = pl.read_parquet(run / "metrics.parquet")
    assert saved.height == 4 and tuple(saved.columns[: len(DESIGN_COLUMNS)]) == DESIGN_COLUMNS
    assert {name: saved.schema[name] for name in DESIGN_COLUMNS} == {
        name: SCHEMA[name] for name in DESIGN_COLUMNS}  # what was written is what is declared
    assert set(saved["log"]) == {"complete"} and saved["contact_onset_s"].null_count() == 0
    claims = C.claims_table(saved)
    verdicts = dict(claims.select("key", "verdict").iter_rows())
    # what two peg laws can test is tested, from the data; what they cannot is said so
    shift = claims.filter(pl.col("key") == "reference_shift_1p4cm").row(0, named=True)
    assert shift["verdict"] == C.CALIBRATED
    assert shift["details"][0] in [f"the test alone would say: {v}" for v in C.TESTS]
    assert verdicts["free_space_tracking"] == C.REPRODUCED
    for needs_other_laws in ("implicit_vs_impedance", "abrupt_switch_transient", "plate_aligns",
                             "force_control_lowers_forces", "friction_degrades_impedance"):
        assert verdicts[needs_other_laws] == C.NOT_TESTED, needs_other_laws
    page = (run / "report" / "index.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"#]+)"', page)
    assert refs and all((run / "report" / ref).is_file() for ref in refs)


@pytest.mark.parametrize("row, words", [
    ({"label": ""}, ""),
    ({"label": "frictionfalse", "friction": False}, "friction off"),
    ({"label": "frictionfalse"}, "friction off"),  # read back from the label alone
    ({"label": "sensor_noise_n1", "sensor_noise_n": 1.0}, "sensor noise 1 N"),
    ({"label": "env_stiffness_n_per_m100000", "env_stiffness_n_per_m": 1e5}, "stiffness 1e5 N/m"),
    ({"label": "env_stiffness_n_per_m0", "env_stiffness_n_per_m": 0.0}, "rigid environment"),
    ({"label": "gain_settuned", "gain_set": "tuned"}, "gains: tuned"),
    ({"label": "misalignment_mm-14-frictionfalse", "misalignment_mm": -14.0, "friction": False},
     "misalignment -14 mm, friction off"),
    ({"label": "speed_mps0.03-press_mm5"}, "speed 0.03 m/s, press 5 mm"),  # fields without a row column
])
def test_a_trials_variation_reads_as_words(row, words):
    assert variation(row) == words


def test_a_trial_is_described_by_scene_condition_law_seed_and_variation():
    assert describe({"scene": "plate", "tilt_deg": 3.0, "controller": "hybrid_impedance", "seed": 0,
                     "label": ""}) == "tilted plate, initial tilt 3 deg, hybrid_impedance, seed 0, nominal parameters"
    assert describe({"scene": "peg", "clearance_mm": 0.01, "controller": "impedance", "seed": 2,
                     "label": "frictionfalse", "friction": False}) == (
        "peg-in-hole, clearance 0.01 mm, impedance, seed 2, friction off")


def test_a_gain_set_that_only_sweeps_one_gain_is_no_column_of_the_gains_table():
    rows = peg_pairs((30,) * 4, (20,) * 4, "peak_contact_force_n")
    tuned = [{**r, "gain_set": "tuned", "label": "gain_settuned"} for r in rows]
    sweep = [{"controller": "hybrid_pf", "clearance_mm": 0.5, "gain_set": "kdf0", "sensor_noise_n": 1.0,
              "label": "gain_setkdf0-sensor_noise_n1"}]
    frame = table_of([{**r, "gain_set": "default", "env_stiffness_n_per_m": 1e5}
                      for r in [*rows, *tuned, *sweep] if "gain_set" not in r]
                     + [{**r, "env_stiffness_n_per_m": 1e5} for r in tuned + sweep])
    assert [(g.name, g.headline) for g, _ in C.claims_by_group(frame, C.GAINS_AXIS)] == [
        ("gains: default", True), ("gains: tuned", False)]


# --- the report on the batch's process pool ----------------------------------------------------------

def _fresh_copy(rundir: Path, to: Path) -> Path:
    shutil.copytree(rundir, to)  # copy2: the logs keep their mtimes, so their cache keys
    shutil.rmtree(to / "report", ignore_errors=True)
    (to / "metrics.parquet").unlink(missing_ok=True)
    return to


def test_the_report_on_the_pool_writes_what_the_serial_one_writes(rundir, tmp_path):
    """``forcelab report --workers 2``'s path (``forcelab.cli.pool_mapper``) against this process:
    metrics.parquet byte for byte, and the same figure files."""
    from forcelab.cli import pool_mapper

    one, two = _fresh_copy(rundir, tmp_path / "serial"), _fresh_copy(rundir, tmp_path / "pool")
    for extra in range(6):  # enough logs for both workers to get some
        for run in (one, two):
            shutil.copy2(run / "trials" / "peg-a.mcap", run / "trials" / f"copy{extra}.mcap")
    write_report(one, compute_metrics(one, use_cache=False))
    mapper = pool_mapper(2)
    write_report(two, compute_metrics(two, mapper=mapper, use_cache=False), mapper=mapper)
    assert (one / "metrics.parquet").read_bytes() == (two / "metrics.parquet").read_bytes()
    figures_of = {run: sorted(p.name for p in (run / "report").glob("*.png")) for run in (one, two)}
    assert figures_of[one] == figures_of[two] and figures_of[one]
    for name in figures_of[one]:
        assert (one / "report" / name).read_bytes() == (two / "report" / name).read_bytes(), name


def test_an_interrupted_figure_pass_leaves_no_temporary_file(rundir, tmp_path):
    """Ctrl-C while the workers draw (one killed in the middle of writing a figure): its temporary
    file is removed, the earlier figure is kept as it was, and the interrupt goes on."""
    run = _fresh_copy(rundir, tmp_path / "run")
    write_report(run, compute_metrics(run))
    figure = run / "report" / "fig_peg-a.png"
    before = figure.read_bytes()

    def killed_while_writing(fn, jobs):
        (run / "report" / ".fig_peg-a.png.x1y2.tmp").write_bytes(b"half a PNG")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_report(run, compute_metrics(run), mapper=killed_while_writing)
    assert sorted(p.name for p in (run / "report").iterdir() if p.name.startswith(".")) == []
    assert figure.read_bytes() == before
