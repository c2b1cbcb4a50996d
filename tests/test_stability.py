"""The linear stability analysis (controllers/stability.py): the continuous-time check it grew
from, its discrete loop against the simulation, and the default gains against its rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.gains import LEGACY_CUTOFF_HZ
from controllers.stability import perfect_inner_loop_roots
from trials.params import TrialParams
from trials.stability import BRACKET_N_PER_M, bracket_margins, cutoff_by_rule, predictions
from trials.tasks import build

MD, KD = 5.0, 600.0
BD = 2 * math.sqrt(KD * MD)


def unstable_hz(k: float) -> float | None:
    roots = perfect_inner_loop_roots(MD, BD, KD, k, LEGACY_CUTOFF_HZ)
    growing = roots[roots.real > 0]
    return None if len(growing) == 0 else float(abs(growing[0].imag)) / (2 * math.pi)


def test_the_continuous_check_is_stable_only_below_2_3e4_n_per_m_and_rings_at_19_hz_at_1e5():
    assert unstable_hz(2.2e4) is None
    assert unstable_hz(2.4e4) is not None
    assert unstable_hz(1e5) == pytest.approx(19.2, abs=0.1)


def test_the_legacy_filter_makes_impedance_inner_unstable_on_the_peg_at_its_measured_mode():
    tip = predictions(build(TrialParams(controller="impedance_inner", scene="peg", friction=False,
                                        gains={"force_cutoff_hz": LEGACY_CUTOFF_HZ})))["tip"]
    # the simulation, friction off, oscillates at 9.51 Hz (fz's spectral peak over the hold)
    assert not tip.stable and tip.mode_hz == pytest.approx(9.51, rel=0.05)


def test_the_default_filters_are_stable_over_the_bracket_where_the_rule_says():
    for controller in ("impedance", "hybrid_pf", "hybrid_impedance"):
        margins = bracket_margins(controller)
        assert all(m > 0.005 for m in margins.values()), (controller, margins)
    inner = bracket_margins("impedance_inner")
    assert all(inner[k] > 0.005 for k in BRACKET_N_PER_M if k) and inner[0.0] < 0


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["impedance", "impedance_inner", "hybrid_pf", "hybrid_impedance"])
def test_each_default_cutoff_is_the_rules(controller):
    import controllers as C

    assert cutoff_by_rule(controller)[0] == C.default_gains(controller).force_cutoff_hz


def oscillation(tmp_path, **fields) -> tuple[dict, float, float]:
    from analysis.logs import read_trial
    from trials.runner import run_trial

    params = TrialParams(scene="peg", friction=False, hold_s=1.0, **fields)
    assert run_trial(params, tmp_path, recording=False)["status"] == "ok"
    log = read_trial(tmp_path / "trials" / f"{params.trial_id}.mcap")
    contact = log.topics["/contact"]
    fz = contact["fz"].to_numpy()[-3000:]
    fz = fz - fz.mean()
    spectrum = np.abs(np.fft.rfft(fz * np.hanning(len(fz))))
    hz = np.fft.rfftfreq(len(fz), 1e-3)
    spectrum[hz < 2] = 0
    return log.stability, float(hz[np.argmax(spectrum)]), float(np.ptp(fz))


@pytest.mark.slow
def test_the_simulation_oscillates_where_predicted_and_not_where_not(tmp_path):
    record, hz, ptp = oscillation(tmp_path, controller="impedance_inner", gains={"force_cutoff_hz": LEGACY_CUTOFF_HZ})
    assert not record["stable"] and not record["points"]["tip"]["stable"]
    assert hz == pytest.approx(record["points"]["tip"]["mode_hz"], rel=0.10) and ptp > 20
    record, hz, ptp = oscillation(tmp_path, controller="impedance_inner")  # the rule's 500 Hz filter
    assert record["stable"] and ptp < 5
