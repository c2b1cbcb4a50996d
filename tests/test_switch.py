"""The hybrid laws' selection switch (section 3.2.3): one rule for every scene, a function of the
position of the tool's leading point along the approach axis alone, linear over 5 x 1 mm, never
going back, and complete when that point meets the surface; the abrupt law jumps in one tick at
the same start."""

from __future__ import annotations

import numpy as np
import pytest

import controllers as C
from analysis.logs import read_trial
from closed_loop import WITH_FRICTION, model_of
from controllers.hybrid import leading_coordinate, switch_fraction
from controllers.model import ik
from sim2d import make_plant
from trials.loop import run_loop
from trials.params import TrialParams
from trials.rundir import trial_paths
from trials.runner import run_trial
from trials.tasks import build, make_controller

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
    gains = C.default_gains("hybrid_pf")
    assert gains.switch_steps * gains.switch_step_m == pytest.approx(RAMP_M)
    with pytest.raises(ValueError, match="gains.switch_steps is not a gain of this controller"):
        C.make_controller("hybrid_pf_abrupt", model_of(WITH_FRICTION), C.Task(C.PEG_TASK.force_axes, switch_start_m=START_M),
                          1e-3, {"switch_steps": 5})


PLATE_CORNERS = ((-0.001, -0.049, 0.001), (-0.001, 0.049, 0.001))  # the plate tool's rounded corners


@pytest.mark.parametrize("tilt_deg", [-5.0, 0.0, 3.0])
def test_the_leading_point_is_the_outline_s_furthest_along_the_approach(tilt_deg):
    """A plate tilted by theta: its corner at +theta's side leads the TCP along +Y by
    0.049 sin |theta| - 0.001 cos theta + 0.001 m (the corner's centre plus its radius); along Z,
    the upper corner is 0.049 cos theta above the TCP (+ the radius). The TCP alone leads itself."""
    theta = np.radians(tilt_deg)
    x = [0.6, 0.3, theta]
    along_y = 0.049 * abs(np.sin(theta)) - 0.001 * np.cos(theta) + 0.001
    assert leading_coordinate(x, PLATE_CORNERS, 0) == pytest.approx(0.6 + along_y, abs=1e-12)
    along_z = max(-0.001 * np.sin(theta) + side * 0.049 * np.cos(theta) for side in (-1, 1)) + 0.001
    assert leading_coordinate(x, PLATE_CORNERS, 1) == pytest.approx(0.3 + along_z, abs=1e-12)
    assert leading_coordinate(x, ((0.0, 0.0, 0.0),), 0) == 0.6
    assert leading_coordinate(x, PLATE_CORNERS, 2) == theta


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
    """How far before the scene's contact surface (the peg's entry face, the plate's wall) the
    tool's leading point (from the logged pose and the log's ``task.tool_outline``) was along Y at
    the first logged tick where S leaves 1 on a force axis, mm."""
    assert run_trial(params, out)["status"] == "ok"
    log = read_trial(trial_paths(out, params.trial_id)[0])
    scene, task = log.metadata["scene"], log.metadata["task"]
    surface_m = scene["entry_y_m"] if scene["kind"] == "peg" else scene["wall_y_m"]
    s = log.topics["/selection"].select(f"s{i}" for i, f in enumerate(task["force_axes"]) if f).to_numpy()
    first = int(np.argmax((s < 1.0).any(axis=1)))
    assert first > 0, "switched from the start"
    pose = [float(log.topics["/ee"][axis][first]) for axis in ("y", "z", "theta")]
    return (surface_m - leading_coordinate(pose, task["tool_outline"], task["approach_axis"])) * 1000


def test_the_switch_starts_the_same_distance_before_the_surface_on_both_scenes(tmp_path):
    """Short trials of each scene (the plate at its default 3 deg tilt, whose corner leads the TCP
    by 2.6 mm) with switch_margin_mm = 3: the switch begins within one tick's travel (at most
    0.04 mm here) of 3 mm before the contact surface on both; the peg's first contact with the
    chamfer is 1.25 mm past its entry face, so switching on contact would not."""
    margin_mm = 3.0
    distances = {name: switch_distance_mm(TrialParams(**fields, switch_margin_mm=margin_mm), tmp_path / name)
                 for name, fields in SHORT_TRIALS.items()}
    print(f"switch start before the surface: {distances} mm")
    for name, distance in distances.items():
        assert margin_mm - 0.05 < distance <= margin_mm, name


class _FirstContactPassed(Exception):
    pass


def selection_after_first_contact(params: TrialParams, after_s: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """diag(S) ``after_s`` after the first tick in contact of the trial ``params`` builds (its own
    plant, controller and reference, as ``forcelab run`` has them), and S's final value, the task's
    split. The trial stops there: the switch is over by then or never."""
    setup = build(params)
    plant = make_plant(setup.arm, setup.scene, setup.q0, physics=setup.physics, sensor=setup.sensor, seed=params.seed)
    seen: dict = {}

    def on_tick(ref, command, observation) -> None:
        if observation.n_contacts > 0:
            seen.setdefault("contact_t", observation.t)
        if "contact_t" in seen and observation.t >= seen["contact_t"] + after_s - 1e-9:
            seen["selection"] = command.selection
            raise _FirstContactPassed

    with pytest.raises(_FirstContactPassed):
        run_loop(plant, make_controller(setup), setup.reference, int(round(setup.duration_s / setup.physics.dt)), on_tick)
    return seen["selection"], setup.task.contact_selection


# The paper's conditions (trials/presets/paper.toml). The approach is shortened to 6 mm, 1 mm more
# than the switch margin, so a trial reaches the surface in about 1 s: the contact speed is the
# cruise's (its 0.5 s ramp covers 2.5 mm) and the switch the same.
PAPER_CONDITIONS = [("peg", {"clearance_mm": c}) for c in (10.0, 1.0, 0.5, 0.01)] + [
    ("plate", {"tilt_deg": t}) for t in (1.0, 2.0, 3.0, 5.0)]
SWITCHED_LAWS = ("hybrid_pf", "hybrid_pf_abrupt", "hybrid_impedance")


def check_switched_at_contact(controller_id: str, scene: str, condition: dict) -> None:
    params = TrialParams(controller=controller_id, scene=scene, approach_mm=6.0, **condition)
    selection, final = selection_after_first_contact(params)
    np.testing.assert_array_equal(selection, final, err_msg=f"{controller_id} {scene} {condition}")


def test_a_tilted_plate_s_switch_is_complete_when_its_corner_meets_the_wall():
    """The plate at 5 deg, hybrid_impedance: 1 ms after the first contact S is the task's split
    (0 on Y and theta); followed at the TCP, which the leading corner holds 4.3 mm short of the
    wall at first contact, S was 0.85 there."""
    check_switched_at_contact("hybrid_impedance", "plate", {"tilt_deg": 5.0})


@pytest.mark.slow
@pytest.mark.parametrize("controller_id", SWITCHED_LAWS)
@pytest.mark.parametrize("scene, condition", PAPER_CONDITIONS, ids=lambda v: v if isinstance(v, str) else
                         "-".join(f"{k}{w:g}" for k, w in v.items()))
def test_every_paper_condition_is_switched_at_first_contact(controller_id, scene, condition):
    """Every hybrid law on every paper condition: 1 ms after the first contact S is at its final
    value (the peg's tip meets the chamfer 1.25-6 mm past the entry face; the plate's leading
    corner meets the wall face where the transition ends)."""
    check_switched_at_contact(controller_id, scene, condition)
