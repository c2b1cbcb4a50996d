"""Every claim's rule on small metric tables: one where it must hold, one where it must fail, and
where the rule has one, a comparison the mechanism cannot decide (not applicable). A reversed
comparison, a wrong axis or metric, or a wrong constant in a rule fails one of these. Also: the
planar kinematics the contact torque is computed with, and the sensor noise that the seeds draw."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import polars as pl
import pytest

from analysis import claims as C
from analysis.kinematics import contact_torque_nm, tcp_jacobian
from analysis.logs import read_trial
from analysis.pipeline import frame_of

BASE = {"scene": "peg", "seed": 0, "status": "ok", "label": "", "friction": True, "sensor_noise_n": 0.3,
        "log": "complete", "contact_onset_s": 2.0}
CLEARANCES = (1.0, 0.5)


def table_of(rows: list[dict]) -> pl.DataFrame:
    return frame_of([{**BASE, "trial_id": f"t{i}", **r} for i, r in enumerate(rows)])


def judged(rows: list[dict], key: str) -> dict:
    return C.claims_table(table_of(rows)).filter(pl.col("key") == key).row(0, named=True)


def verdict(rows: list[dict], key: str) -> str:
    return judged(rows, key)["verdict"]


def pairs(a: str, b: str, va: dict, vb: dict, **common) -> list[dict]:
    """One trial of each law at each peg clearance."""
    return [row for c in CLEARANCES for row in ({"controller": a, "clearance_mm": c, **common, **va},
                                                  {"controller": b, "clearance_mm": c, **common, **vb})]


def test_every_claim_has_a_verdict_test_here():
    tested = {name.split("test_", 1)[1].split("__")[0] for name in globals() if name.startswith("test_")}
    assert {c.key for c in C.CLAIMS} <= tested


# --- 3.2.1: implicit against impedance ---------------------------------------------------------------

IMPLICIT = {"peak_contact_force_n": 30.0, "steady_force_error_n": 3.0, "peak_contact_torque_nm": 6.0}
IMPEDANCE = {"peak_contact_force_n": 20.0, "steady_force_error_n": 2.0, "peak_contact_torque_nm": 4.0}


def test_implicit_vs_impedance__holds_where_implicit_is_larger_on_every_metric():
    assert verdict(pairs("implicit", "impedance_inner", IMPLICIT, IMPEDANCE), "implicit_vs_impedance") == C.REPRODUCED


def test_implicit_vs_impedance__fails_reversed():
    assert verdict(pairs("implicit", "impedance_inner", IMPEDANCE, IMPLICIT), "implicit_vs_impedance") == C.NOT_REPRODUCED


def test_implicit_vs_impedance__compares_the_torque_contact_adds_not_gravitys():
    # the same gravity torque on both, the contact's part larger for implicit: it holds
    rows = pairs("implicit", "impedance_inner", {**IMPLICIT, "peak_torque_nm": 19.2},
                 {**IMPEDANCE, "peak_torque_nm": 19.2})
    assert verdict(rows, "implicit_vs_impedance") == C.REPRODUCED
    # implicit's contact torque not larger: one metric in three fails at each clearance
    rows = pairs("implicit", "impedance_inner", {**IMPLICIT, "peak_contact_torque_nm": 4.0, "peak_torque_nm": 40.0},
                 {**IMPEDANCE, "peak_torque_nm": 19.2})
    assert verdict(rows, "implicit_vs_impedance") == C.PARTLY


def test_implicit_vs_impedance__is_not_applicable_where_neither_law_touches():
    untouched = {"contact_onset_s": None, "peak_contact_force_n": 0.0, "steady_force_error_n": 0.0,
                 "peak_contact_torque_nm": 0.0}
    result = judged(pairs("implicit", "impedance_inner", untouched, untouched), "implicit_vs_impedance")
    assert result["verdict"] == C.NOT_APPLICABLE
    assert all(d.endswith("-> not applicable") for d in result["details"])
    # one law touching decides it: its force is the larger
    rows = pairs("implicit", "impedance_inner", IMPLICIT, untouched)
    assert verdict(rows, "implicit_vs_impedance") == C.REPRODUCED


# --- 3.2.2 -------------------------------------------------------------------------------------------

def peg_trials(law: str, **values) -> list[dict]:
    return [{"controller": law, "clearance_mm": c, **values} for c in CLEARANCES]


def test_impedance_performs__holds_inserted_below_the_sensors_shear_range():
    rows = peg_trials("impedance_inner", success=True, peak_contact_force_n=90.0, insertion_depth_m=0.0394)
    result = judged(rows, "impedance_performs")
    assert result["verdict"] == C.REPRODUCED and "depth 39.4 mm" in result["details"][0]


@pytest.mark.parametrize("values", [dict(success=True, peak_contact_force_n=110.0),  # beyond 100 N
                                    dict(success=False, peak_contact_force_n=20.0)])
def test_impedance_performs__fails_with_excessive_force_or_no_insertion(values):
    assert verdict(peg_trials("impedance_inner", **values), "impedance_performs") == C.NOT_REPRODUCED


@pytest.mark.parametrize("rmse_m, expected", [(0.9e-3, C.REPRODUCED), (1.1e-3, C.NOT_REPRODUCED)])
def test_free_space_tracking__holds_below_1_mm_only(rmse_m, expected):
    assert verdict(peg_trials("impedance_inner", tracking_rmse_m=rmse_m), "free_space_tracking") == expected


TARGET = {"target_stiffness_n_per_m": 600.0, "target_damping_ns_per_m": 109.5, "target_mass_kg": 5.0}


def fitted(k: float, b: float, m: float) -> dict:
    return {**TARGET, "realised_stiffness_n_per_m": 600.0 * k, "realised_damping_ns_per_m": 109.5 * b,
            "realised_mass_kg": 5.0 * m}


def test_mass_spring_damper__holds_with_k_b_and_m_at_their_targets():
    assert verdict(peg_trials("impedance_inner", **fitted(1.0, 1.1, 0.9)), "mass_spring_damper") == C.REPRODUCED


def test_mass_spring_damper__judges_the_fitted_mass_against_md():
    result = judged(peg_trials("impedance_inner", **fitted(1.0, 1.0, 2.0)), "mass_spring_damper")  # 10 kg
    assert result["verdict"] == C.PARTLY and result["measured"].startswith(
        "realised K, B and M within 0.8-1.25 x Kd, Bd, Md in 4/6")


def test_mass_spring_damper__fails_beyond_the_band_and_is_not_applicable_without_a_fit():
    assert verdict(peg_trials("impedance_inner", **fitted(1.3, 0.75, 1.3)), "mass_spring_damper") == C.NOT_REPRODUCED
    assert verdict(peg_trials("impedance_inner", **TARGET), "mass_spring_damper") == C.NOT_APPLICABLE


@pytest.mark.parametrize("onset_s, alone", [(2.1, C.REPRODUCED), (2.4, C.PARTLY), (3.0, C.NOT_REPRODUCED)])
def test_contact_at_2s__is_calibrated_with_the_about_rule_beside(onset_s, alone):
    result = judged(peg_trials("impedance_inner", contact_onset_s=onset_s), "contact_at_2s")
    assert result["verdict"] == C.CALIBRATED and result["details"][0] == f"the test alone would say: {alone}"


@pytest.mark.parametrize("shift_m, alone", [(0.0135, C.REPRODUCED), (0.011, C.PARTLY), (0.005, C.NOT_REPRODUCED)])
def test_reference_shift_1p4cm__is_calibrated_with_the_about_rule_beside(shift_m, alone):
    result = judged(peg_trials("impedance_inner", reference_shift_z_m=shift_m), "reference_shift_1p4cm")
    assert result["verdict"] == C.CALIBRATED and result["details"][0] == f"the test alone would say: {alone}"


# --- 3.2.3 -------------------------------------------------------------------------------------------

LIKE = {"success": True, "peak_contact_force_n": 16.0, "insertion_time_s": 4.0, "reference_shift_z_m": 0.0135}


def test_hybrid_like_impedance__holds_when_alike():
    rows = pairs("hybrid_impedance", "impedance_inner", {**LIKE, "peak_contact_force_n": 18.0}, LIKE)
    assert verdict(rows, "hybrid_like_impedance") == C.REPRODUCED


def test_hybrid_like_impedance__fails_on_a_larger_force_and_a_failed_insertion():
    rows = pairs("hybrid_impedance", "impedance_inner",
                 {**LIKE, "peak_contact_force_n": 41.0, "success": False}, LIKE)
    assert verdict(rows, "hybrid_like_impedance") == C.PARTLY  # 2 of 4 per clearance: time, shift alike
    rows = pairs("hybrid_impedance", "impedance_inner",
                 {**LIKE, "peak_contact_force_n": 41.0, "success": False, "insertion_time_s": None,
                  "reference_shift_z_m": 0.005}, LIKE)
    assert verdict(rows, "hybrid_like_impedance") == C.NOT_REPRODUCED


# --- 2.4: the switch ---------------------------------------------------------------------------------

def switch_rows(abrupt: float, ramp: float, engaged: tuple[bool, bool] = (True, True)) -> list[dict]:
    return pairs("hybrid_pf_abrupt", "hybrid_pf",
                 {"switch_torque_jump_nm": abrupt, "switch_transient_n": abrupt, "switch_engaged": engaged[0]},
                 {"switch_torque_jump_nm": ramp, "switch_transient_n": ramp, "switch_engaged": engaged[1]},
                 switch_margin_mm=5.0)


def test_abrupt_switch_transient__holds_where_the_abrupt_switch_is_over_1_5_x():
    assert verdict(switch_rows(16.0, 10.0), "abrupt_switch_transient") == C.REPRODUCED


def test_abrupt_switch_transient__fails_reversed_or_below_1_5_x():
    assert verdict(switch_rows(10.0, 16.0), "abrupt_switch_transient") == C.NOT_REPRODUCED
    assert verdict(switch_rows(14.0, 10.0), "abrupt_switch_transient") == C.NOT_REPRODUCED  # 1.4 x


def test_abrupt_switch_transient__is_not_applicable_where_neither_switch_meets_contact_or_a_force():
    result = judged(switch_rows(0.0, 0.0, (False, False)), "abrupt_switch_transient")
    assert result["verdict"] == C.NOT_APPLICABLE and result["measured"].startswith(
        "abrupt > 1.5 x interpolated in 0/0; 4 not applicable comparisons")
    assert verdict(switch_rows(0.0, 0.0, (True, False)), "abrupt_switch_transient") == C.NOT_REPRODUCED


def kdf_rows(rise: float) -> list[dict]:
    rows = []
    for gains, label, ripple in (("{}", "", rise), ('{"kdf": 0.0}', "gain_setkdf0", 1.0)):
        rows.append({"controller": "hybrid_pf", "clearance_mm": 0.5, "sensor_noise_n": 1.0, "gains": gains,
                     "torque_ripple_nm": ripple, "force_ripple_n": ripple,
                     "label": "-".join(x for x in (label, "sensor_noise_n1") if x)})
    return rows


@pytest.mark.parametrize("rise, expected", [(1.2, C.REPRODUCED), (1.05, C.NOT_REPRODUCED), (0.5, C.NOT_REPRODUCED)])
def test_force_derivative_noise__holds_only_where_kdf_raises_the_ripple_by_over_10_percent(rise, expected):
    assert verdict(kdf_rows(rise), "force_derivative_noise") == expected


# --- 2.3: friction and the inner loop ----------------------------------------------------------------

def friction_rows(law: str, on: dict, off: dict, **common) -> list[dict]:
    return [row for c in CLEARANCES for row in (
        {"controller": law, "clearance_mm": c, **common, **on},
        {"controller": law, "clearance_mm": c, "friction": False, "label": "frictionfalse", **common, **off})]


def test_friction_degrades_impedance__holds_where_friction_worsens_rmse_and_k():
    rows = friction_rows("impedance", {"tracking_rmse_m": 0.009, **fitted(0.7, 1, 1)},
                         {"tracking_rmse_m": 0.001, **fitted(0.98, 1, 1)})
    assert verdict(rows, "friction_degrades_impedance") == C.REPRODUCED


def test_friction_degrades_impedance__fails_reversed():
    rows = friction_rows("impedance", {"tracking_rmse_m": 0.001, **fitted(0.98, 1, 1)},
                         {"tracking_rmse_m": 0.009, **fitted(0.7, 1, 1)})
    assert verdict(rows, "friction_degrades_impedance") == C.NOT_REPRODUCED


def test_the_whole_run_reads_pairs_on_a_grid_naming_the_headline_stiffness_or_the_default_engine():
    """Friction pairs whose friction-off half also names the stiffness (at the unlabelled trials'
    1e5 N/m) or the engine (in a run where every trial names it: the default, chipmunk) are judged in
    the whole-run table as in that value's column; a friction-off half at another value is not."""
    on, off = {"tracking_rmse_m": 0.009, **fitted(0.7, 1, 1)}, {"tracking_rmse_m": 0.001, **fitted(0.98, 1, 1)}
    with_friction, without = friction_rows("impedance", on, off)[0::2], friction_rows("impedance", on, off)[1::2]
    stiffness = "env_stiffness_n_per_m"

    def named(rows, axis, value, fragment):
        return [{**r, axis: value, "label": "-".join(f for f in (r.get("label", ""), fragment) if f)} for r in rows]

    nominal_on = [{**r, stiffness: 1e5} for r in with_friction]
    assert verdict(nominal_on + named(without, stiffness, 1e5, "env_stiffness_n_per_m100000"),
                   "friction_degrades_impedance") == C.REPRODUCED
    assert verdict(nominal_on + named(without, stiffness, 1e6, "env_stiffness_n_per_m1e+06"),
                   "friction_degrades_impedance") == C.NOT_TESTED
    assert verdict(named(with_friction, "engine", "chipmunk", "enginechipmunk")
                   + named(without, "engine", "chipmunk", "enginechipmunk"), "friction_degrades_impedance") == C.REPRODUCED
    assert verdict(named(with_friction, "engine", "chipmunk", "enginechipmunk")
                   + named(without, "engine", "mujoco", "enginemujoco"), "friction_degrades_impedance") == C.NOT_TESTED


def free_space(inner_on: float, inner_off: float, plain_on: float = 0.009, plain_off: float = 0.001) -> list[dict]:
    return (friction_rows("impedance", {"tracking_rmse_m": plain_on}, {"tracking_rmse_m": plain_off})
            + friction_rows("impedance_inner", {"tracking_rmse_m": inner_on}, {"tracking_rmse_m": inner_off}))


def test_inner_loop_free_space__holds_where_the_inner_loop_removes_frictions_rise():
    assert verdict(free_space(1.0e-4, 0.9e-4), "inner_loop_free_space") == C.REPRODUCED


def test_inner_loop_free_space__fails_where_friction_still_raises_the_inner_loops_rmse():
    # 0.1 -> 1.1 mm: a rise of 1 mm, over 10 % of impedance's 8 mm; still 9 mm > 1.1 x 1.1 mm
    assert verdict(free_space(1.1e-3, 1.0e-4), "inner_loop_free_space") == C.PARTLY
    assert verdict(free_space(9.0e-3, 1.0e-4), "inner_loop_free_space") == C.NOT_REPRODUCED


def test_inner_loop_free_space__is_not_applicable_where_friction_does_not_spoil_eq_10():
    result = judged(free_space(1.0e-4, 0.9e-4, plain_on=0.001, plain_off=0.001), "inner_loop_free_space")
    assert sum(d.endswith("-> not applicable") for d in result["details"]) == 2


def realised(k_on: float, k_off: float, k_light: float) -> list[dict]:
    rows = friction_rows(C.PAPER_IMPEDANCE, fitted(k_on, 1, 1), fitted(k_off, 1, 1))
    return rows + [{"controller": C.PAPER_IMPEDANCE, "clearance_mm": 0.5, "model_mass_scale": 0.8,
                    "label": "model_mass_scale0.8", **fitted(k_light, 1, 1)}]


def test_inner_loop_realised_impedance__holds_with_friction_on_off_and_a_wrong_model():
    assert verdict(realised(1.0, 1.05, 0.95), "inner_loop_realised_impedance") == C.REPRODUCED


def test_inner_loop_realised_impedance__fails_where_k_misses_with_friction():
    assert verdict(realised(0.5, 1.0, 1.0), "inner_loop_realised_impedance") == C.PARTLY  # 2 K of 5 comparisons... of 10
    assert verdict(realised(0.5, 0.5, 0.5), "inner_loop_realised_impedance") == C.PARTLY  # B still holds: 5/10
    rows = [{**r, "realised_damping_ns_per_m": 300.0} for r in realised(0.5, 0.5, 0.5)]
    assert verdict(rows, "inner_loop_realised_impedance") == C.NOT_REPRODUCED


STABLE = {"force_envelope_n": 2.0, "force_envelope_growth": 1.1, "contact_losses": 0, "force_ripple_n": 1.5,
          "target_force_n": 10.0, "in_contact_fraction": 1.0}


def plate(law: str, **values) -> list[dict]:
    return [{"scene": "plate", "controller": law, "tilt_deg": t, **values} for t in (1.0, 3.0)]


def frictionless(**values) -> list[dict]:
    return [{**r, "friction": False, "label": "frictionfalse"} for r in plate(C.PAPER_IMPEDANCE, **values)]


def test_inner_loop_contact_frictionless__holds_where_contact_is_kept_and_not_growing():
    assert verdict(frictionless(**STABLE), "inner_loop_contact_frictionless") == C.REPRODUCED


@pytest.mark.parametrize("change", [dict(force_envelope_growth=3.6, force_envelope_n=10.0),  # 2.8 -> 10 N
                                    dict(contact_losses=40), dict(force_ripple_n=4.0)])
def test_inner_loop_contact_frictionless__fails_on_growth_losses_or_ripple(change):
    assert verdict(frictionless(**{**STABLE, **change}), "inner_loop_contact_frictionless") == C.NOT_REPRODUCED


def test_inner_loop_contact_frictionless__is_not_tested_without_a_long_hold():
    assert verdict(frictionless(**{**STABLE, "force_envelope_n": None}), "inner_loop_contact_frictionless") == C.NOT_TESTED


# --- 3.3: the plate ----------------------------------------------------------------------------------

def both_plate_laws(**values) -> list[dict]:
    return plate(C.PAPER_IMPEDANCE, **values) + plate("hybrid_impedance", **values)


@pytest.mark.parametrize("envelope_deg, expected", [(0.15, C.REPRODUCED), (0.25, C.NOT_REPRODUCED)])
def test_plate_aligns__holds_within_the_sensors_resolution_of_parallel(envelope_deg, expected):
    assert verdict(both_plate_laws(tilt_envelope_deg=envelope_deg, final_tilt_deg=0.0), "plate_aligns") == expected


def test_plate_aligns__a_rocking_plate_with_a_mean_near_zero_fails():
    rows = both_plate_laws(tilt_envelope_deg=0.86, final_tilt_deg=0.01, contact_losses=40)
    assert verdict(rows, "plate_aligns") == C.NOT_REPRODUCED


def test_plate_contact_stable__holds_where_contact_is_kept_and_not_growing():
    assert verdict(both_plate_laws(**STABLE), "plate_contact_stable") == C.REPRODUCED


@pytest.mark.parametrize("change, expected", [
    (dict(force_envelope_growth=2.4), C.REPRODUCED),  # below 2.5: a stationary envelope can wander so
    (dict(force_envelope_growth=2.6), C.NOT_REPRODUCED),
    (dict(force_envelope_growth=5.0, force_envelope_n=1.7), C.REPRODUCED),  # within +-3 sigma of 0.3 N
    (dict(force_envelope_growth=5.0, force_envelope_n=1.9), C.NOT_REPRODUCED),
    (dict(contact_losses=1), C.NOT_REPRODUCED),
    (dict(force_ripple_n=3.5), C.REPRODUCED),  # below 10 N / (2 sqrt 2) = 3.54 N
    (dict(force_ripple_n=3.6), C.NOT_REPRODUCED),
    (dict(target_force_n=0.0, force_ripple_n=20.0), C.REPRODUCED),  # no force asked for: no ripple limit
    (dict(target_force_n=0.0, contact_losses=40), C.NOT_REPRODUCED),  # a loss is a loss all the same
])
def test_plate_contact_stable__each_constant_at_its_edge(change, expected):
    assert verdict(both_plate_laws(**{**STABLE, **change}), "plate_contact_stable") == expected


def test_plate_contact_stable__one_law_failing_is_partly():
    rows = plate(C.PAPER_IMPEDANCE, **{**STABLE, "contact_losses": 38}) + plate("hybrid_impedance", **STABLE)
    assert verdict(rows, "plate_contact_stable") == C.PARTLY


# --- 4: force against position control ---------------------------------------------------------------

def position_rows(pd_force: float, law_force: float, law_success: bool = True, touched: bool = True) -> list[dict]:
    onset = 2.0 if touched else None
    rows = peg_trials("joint_pd", peak_contact_force_n=pd_force, success=True, contact_onset_s=onset)
    for law in C.PAPER_LAWS:
        rows += peg_trials(law, peak_contact_force_n=law_force, success=law_success, contact_onset_s=onset)
    return rows


def test_force_control_lowers_forces__holds_where_position_control_presses_harder():
    assert verdict(position_rows(100.0, 20.0), "force_control_lowers_forces") == C.REPRODUCED


def test_force_control_lowers_forces__fails_reversed_and_on_failed_insertions():
    assert verdict(position_rows(20.0, 100.0), "force_control_lowers_forces") == C.PARTLY  # success equal
    assert verdict(position_rows(20.0, 100.0, False), "force_control_lowers_forces") == C.NOT_REPRODUCED


def test_force_control_lowers_forces__force_comparisons_not_applicable_without_contact():
    result = judged(position_rows(0.0, 0.0, touched=False), "force_control_lowers_forces")
    assert result["verdict"] == C.REPRODUCED  # the success comparisons alone are decided
    assert sum(d.endswith("-> not applicable") for d in result["details"]) == 6


def test_not_applicable_is_shown_never_counted_in_the_tally():
    table = C.claims_table(table_of(switch_rows(0.0, 0.0, (False, False))))
    counts = C.tally(table)
    assert counts[C.NOT_APPLICABLE] == 1 and C.NOT_APPLICABLE not in C.TESTS
    assert sum(counts.values()) == len(C.CLAIMS)


# --- the kinematics and the seeds --------------------------------------------------------------------

ARM = {"links": [{"length_m": 0.4}, {"length_m": 0.3}, {"length_m": 0.1}], "tool": {"length_m": 0.05}}


def test_the_jacobian_at_a_known_pose():
    # q = (90, -90, 0) deg: link 1 up +Z, links 2-3 and the tool along +Y
    jac = tcp_jacobian(ARM, np.radians([90.0, -90.0, 0.0]))
    assert jac == pytest.approx(np.array([[-0.4, 0.0, 0.0], [0.45, 0.45, 0.15], [1.0, 1.0, 1.0]]), abs=1e-12)
    # 10 N down at the TCP: joint 1 and 2 carry it over 0.45 m, joint 3 over 0.15 m; 1 N m on each
    assert contact_torque_nm(ARM, np.radians([90.0, -90.0, 0.0]), [0.0, -10.0, 1.0]) == pytest.approx(
        [-3.5, -3.5, -0.5])


def test_the_jacobian_is_the_controllers_model_on_the_simulated_arm():
    from contract.records import plain
    from controllers.model import ArmModel, jacobian
    from sim2d import ArmParams

    arm = plain(dataclasses.asdict(ArmParams()))
    model = ArmModel.from_arm_record(arm)
    for q in ([0.3, 1.1, -0.7], [1.4, -2.0, 0.5]):
        assert tcp_jacobian(arm, np.array(q)) == pytest.approx(jacobian(model, q), abs=1e-12)


def test_two_seeds_give_different_sensor_noise_in_a_real_trial(tmp_path):
    """The seed draws the wrist sensor's noise: the reading less the true wrench differs between
    seeds by about the noise itself (free space, where the true wrench is zero)."""
    from trials.params import TrialParams
    from trials.runner import run_trial

    residuals = []
    for seed in (0, 1):
        params = TrialParams(controller="impedance_inner", seed=seed, approach_mm=5.0, hold_s=0.05)
        assert run_trial(params, tmp_path, recording=False)["status"] == "ok"
        log = read_trial(tmp_path / "trials" / f"{params.trial_id}.mcap", ["/wrench", "/contact"])
        wrench, contact = log.topics["/wrench"], log.topics["/contact"]
        free = ~contact["in_contact"].to_numpy()
        # the sensor frame's fz is across the tool; in free space the true wrench is zero
        residuals.append((wrench["fz"].to_numpy() - contact["fz"].to_numpy())[free][200:])
    n = min(len(r) for r in residuals)
    difference = residuals[0][:n] - residuals[1][:n]
    sigma = 0.3  # sensor_noise_n's default
    assert np.std(difference) > 0.5 * sigma  # independent draws: about sqrt 2 x the filtered noise
    assert all(np.std(np.diff(r)) > 0.1 * sigma for r in residuals)  # each reading is noisy


def test_a_gain_set_column_counts_its_own_trials():
    """The default gains' column also reads the other sets' trials (labelled); its count is its own."""
    common = {"controller": "impedance", "env_stiffness_n_per_m": 1e5}
    rows = ([{**common, "clearance_mm": c, "gain_set": "default"} for c in CLEARANCES]
            + [{**common, "clearance_mm": c, "gain_set": "tuned", "label": "gain_settuned", "seed": seed}
               for c in CLEARANCES for seed in (0, 1)])
    counts = {group.value: group.trials for group, _ in C.groups(table_of(rows), C.GAINS_AXIS)}
    assert counts == {"default": 2, "tuned": 4}


def test_a_run_where_every_trial_names_the_engine_counts_the_default_engines_seeds():
    from analysis.report import _seeds_text

    rows = [{"controller": "impedance", "clearance_mm": c, "engine": engine, "label": f"engine{engine}", "seed": seed}
            for c in CLEARANCES for engine in ("chipmunk", "mujoco") for seed in (0, 1)]
    assert _seeds_text(table_of(rows)) == "2 seeds per condition"
