"""The hybrid laws' selection switch (section 3.2.3): one rule for every scene, a function of the
TCP's position along the approach axis alone, linear over 5 x 1 mm, never going back; the abrupt
law jumps in one tick at the same start."""

from __future__ import annotations

import numpy as np
import pytest

import controllers as C
from analysis.logs import read_trial
from closed_loop import WITH_FRICTION, model_of
from controllers.hybrid import switch_fraction
from controllers.model import ik
from trials.params import TrialParams
from trials.rundir import trial_paths
from trials.runner import run_trial

START_M, RAMP_M = 0.545, 0.005  # the default peg scene's entry face (0.55 m) less 5 mm; 5 x 1 mm


def test_the_switch_begins_at_its_start_and_is_linear_in_the_advance():
    assert switch_fraction(0.0, START_M - 1e-6, START_M, RAMP_M) == 0.0
    for k in range(11):
        assert switch_fraction(0.0, START_M + k * RAMP_M / 10, START_M, RAMP_M) == pytest.approx(k / 10, abs=1e-9)
    assert switch_fraction(0.0, START_M + 3 * RAMP_M, START_M, RAMP_M) == 1.0


def test_the_switch_never_goes_back_when_the_tcp_retreats():
    path = START_M + RAMP_M * np.array([0.0, 0.3, 0.6, 0.4, -0.5, 0.5, 0.7, 2.0, 0.1])
    fraction, seen = 0.0, []
    for y in path:
        fraction = switch_fraction(fraction, y, START_M, RAMP_M)
        seen.append(fraction)
    np.testing.assert_allclose(seen, [0.0, 0.3, 0.6, 0.6, 0.6, 0.6, 0.7, 1.0, 1.0], atol=1e-9)


def test_a_ramp_of_no_length_is_a_jump_at_the_same_start():
    assert switch_fraction(0.0, START_M - 1e-9, START_M, 0.0) == 0.0
    assert switch_fraction(0.0, START_M, START_M, 0.0) == 1.0
    assert C.default_gains("hybrid_pf_abrupt").switch_steps == 0
    gains = C.default_gains("hybrid_pf")
    assert gains.switch_steps * gains.switch_step_m == pytest.approx(RAMP_M)


def held_selection(controller_id: str, y: float, reading, ticks: int = 1000) -> np.ndarray:
    """diag(S) at every tick of a controller fed the same joint state (the TCP at ``y`` on the peg's
    approach axis, at rest) and the same wrench reading for ``ticks`` ms: a blocked tool."""
    model = model_of(WITH_FRICTION)
    task = C.Task(force_axes=C.PEG_TASK.force_axes, switch_start_m=START_M)
    ctl = C.make_controller(controller_id, model, task, 1e-3)
    x = np.array([y, 0.3, 0.0])
    q, state, rows = ik(model, x), ctl.initial_state(), []
    for k in range(ticks):
        command, state = ctl.step(state, C.Sensed(k * 1e-3, q, np.zeros(3), np.asarray(reading, float)),
                                  C.Reference.still(x))
        rows.append(command.selection)
    return np.array(rows)


@pytest.mark.parametrize("controller_id", ["hybrid_pf", "hybrid_impedance"])
def test_a_blocked_tcp_keeps_the_switch_where_it_is_whatever_the_time_or_force(controller_id):
    """Held 2 mm into the transition for 1 s, S on the force axis (Z) stays at 1 - 2/5 = 0.6; held
    1 mm before the start with 30 N on the sensor, S stays 1: no time fallback, no force trigger."""
    inside = held_selection(controller_id, START_M + 0.002, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(inside[:, 1], 0.6, atol=1e-6)
    np.testing.assert_array_equal(inside[:, [0, 2]], 1.0)
    before = held_selection(controller_id, START_M - 0.001, (0.0, 30.0, 0.0))
    np.testing.assert_array_equal(before, 1.0)


SHORT_TRIALS = {
    "peg": dict(scene="peg", controller="hybrid_impedance", speed_mps=0.04, hold_s=0.1),
    "plate": dict(scene="plate", controller="hybrid_pf", approach_mm=10.0, press_mm=2.0, hold_s=0.1),
}


def switch_distance_mm(params: TrialParams, out) -> float:
    """How far before the scene's contact surface (the peg's entry face, the plate's wall) the TCP
    was along Y at the first logged tick where S leaves 1 on a force axis, mm."""
    assert run_trial(params, out)["status"] == "ok"
    log = read_trial(trial_paths(out, params.trial_id)[0])
    scene = log.metadata["scene"]
    surface_m = scene["entry_y_m"] if scene["kind"] == "peg" else scene["wall_y_m"]
    force_axes = log.metadata["task"]["force_axes"]
    s = log.topics["/selection"].select(f"s{i}" for i, f in enumerate(force_axes) if f).to_numpy()
    first = int(np.argmax((s < 1.0).any(axis=1)))
    assert first > 0, "switched from the start"
    return (surface_m - float(log.topics["/ee"]["y"][first])) * 1000


def test_the_switch_starts_the_same_distance_before_the_surface_on_both_scenes(tmp_path):
    """Short trials of each scene with switch_margin_mm = 3: the switch begins within one tick's
    travel (at most 0.04 mm here) of 3 mm before the contact surface on both; the peg's first
    contact with the chamfer is 1.25 mm past its entry face, so switching on contact would not."""
    margin_mm = 3.0
    distances = {name: switch_distance_mm(TrialParams(**fields, switch_margin_mm=margin_mm), tmp_path / name)
                 for name, fields in SHORT_TRIALS.items()}
    print(f"switch start before the surface: {distances} mm")
    for name, distance in distances.items():
        assert margin_mm - 0.05 < distance <= margin_mm, name
