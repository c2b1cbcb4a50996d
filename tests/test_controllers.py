"""Every control law against the behaviour it exists for, in closed loop on the sim2d plant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import controllers as C
from closed_loop import (
    FRICTIONLESS, OUT_OF_REACH, WITH_FRICTION, build, model_of, plate_against_wall, record, segment,
)
from controllers.gains import ImplicitGains, ImpedanceGains
from controllers.model import dynamics, forward_dynamics, ik
from sim2d import Mount, SensorParams, make_plant
from sim2d.plant import PhysicsParams

FREE_PATH = ((0.45, 0.30, 0.0), (0.60, 0.40, 0.1), 1.5)  # 0.18 m and 0.1 rad in 1.5 s
IDEAL_SENSOR = SensorParams(noise_std=(0.0, 0.0, 0.0), lowpass_hz=None, adc_bits=None, dac_bits=None)
SPRING_WALL = Mount(stiffness_n_per_m=2e4, damping_ratio=0.125, mass_kg=2.0)  # a 2 kg block, 50 N s/m
HYBRID_PEG_TASK = C.Task(force_axes=C.PEG_TASK.force_axes, switch_start_m=0.545)  # the hybrid laws need a start


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def test_joint_pd_tracks_a_free_space_path_with_friction_on():
    x0, x1, duration = FREE_PATH
    plant, ctl = build("joint_pd", WITH_FRICTION, OUT_OF_REACH, x0, C.PEG_TASK)
    rows = record(plant, ctl, segment(x0, x1, duration), 2.0)
    error = rms([np.linalg.norm(o.ee[:2] - r.x[:2]) for r, c, o in rows])
    print(f"joint_pd RMS tracking error {error * 1e3:.3f} mm")
    assert error < 1e-3


def test_impedance_inner_loop_tracks_its_reference_with_friction_on():
    """The inner position loop of eq. 12 follows X_r (which itself follows X_d in free space)."""
    x0, x1, duration = FREE_PATH
    plant, ctl = build("impedance_inner", WITH_FRICTION, OUT_OF_REACH, x0, C.PEG_TASK)
    rows = record(plant, ctl, segment(x0, x1, duration), 2.0)
    inner = rms([np.linalg.norm(o.ee[:2] - c.x_reference[:2]) for r, c, o in rows])
    outer = rms([np.linalg.norm(c.x_reference[:2] - r.x[:2]) for r, c, o in rows])
    print(f"inner loop RMS |X - X_r| {inner * 1e3:.3f} mm, |X_r - X_d| {outer * 1e3:.3f} mm")
    assert inner < 1e-3
    assert outer < 1e-3


def realised_wall_stiffness(controller_id: str, arm, depth_m: float = 0.02) -> float:
    """The plate driven 20 mm 'into' a wall on a 2e4 N/m spring: steady F_e over the steady
    deviation X_d - X along Y, from the plant's true contact force (the last 0.5 s of 3 s)."""
    arm, scene = plate_against_wall(arm, SPRING_WALL)
    x0 = (scene.wall_y_m - 0.005, scene.wall_center_z_m, 0.0)
    x1 = (scene.wall_y_m + depth_m, scene.wall_center_z_m, 0.0)
    plant, ctl = build(controller_id, arm, scene, x0, C.PLATE_TASK)
    rows = record(plant, ctl, segment(x0, x1, 1.0), 3.0)[-500:]
    force = np.mean([-o.contact_wrench[0] for r, c, o in rows])
    deviation = np.mean([r.x[0] - o.ee[0] for r, c, o in rows])
    return force / deviation


def test_impedance_inner_realises_the_commanded_stiffness_with_friction_on():
    commanded = ImpedanceGains().kd_compliant[0]
    measured = realised_wall_stiffness("impedance_inner", WITH_FRICTION)
    print(f"impedance_inner: measured {measured:.1f} N/m, commanded {commanded:.1f} N/m")
    assert measured == pytest.approx(commanded, rel=0.05)


def test_friction_spoils_model_based_impedance_and_the_inner_loop_nullifies_it():
    """The paper's reason for eqs. 11-12 (section 2.3): with joint friction, the model-based law
    misses the target stiffness by far more than the inner-loop law does."""
    commanded = ImpedanceGains().kd_compliant[0]
    errors = {cid: abs(realised_wall_stiffness(cid, WITH_FRICTION) / commanded - 1)
              for cid in ("impedance", "impedance_inner")}
    print(f"stiffness error with friction: impedance {errors['impedance']:.1%}, "
          f"impedance_inner {errors['impedance_inner']:.1%}")
    assert errors["impedance"] > 0.10
    assert errors["impedance"] > 3 * errors["impedance_inner"]


@pytest.mark.parametrize("axis, push", [(0, 10.0), (1, 10.0), (2, 0.5)])
def test_implicit_realises_kpx_along_each_axis(axis, push):
    """Salisbury's law at steady state under a known push at the TCP: X - X_d = F / Kpx on every
    axis (Z reduced for the peg task). Friction off: stiction would hold part of the push (that is
    the law's known weakness, shown by the wall test below, not a property of Kpx)."""
    gains = ImplicitGains()
    kpx = [c if f else s for s, c, f in zip(gains.kpx_stiff, gains.kpx_compliant, C.PEG_TASK.force_axes)]
    x0 = np.array([0.50, 0.30, 0.0])
    plant, ctl = build("implicit", FRICTIONLESS, OUT_OF_REACH, x0, C.PEG_TASK)
    wrench = np.zeros(3)
    wrench[axis] = push
    state, observation = ctl.initial_state(), plant.initial_state()
    for _ in range(2500):
        sensed = C.Sensed(observation.t, observation.q, observation.qd, observation.wrench_sensor)
        command, state = ctl.step(state, sensed, C.Reference.still(x0))
        observation = plant.step(command.tau, external_wrench=wrench)
    realised = push / (observation.ee[axis] - x0[axis])
    print(f"implicit axis {axis}: realised {realised:.1f}, commanded {kpx[axis]:.1f}")
    assert realised == pytest.approx(kpx[axis], rel=0.10)


def press_m(controller_id: str, f_d: float) -> float:
    """How far past the wall's face X_d ends: 0 for hybrid_pf, which regulates F_d; for hybrid
    impedance, whose force is eq. 11's Kd (X_d - X_wall), F_d / Kd, so that it commands F_d too."""
    if controller_id != "hybrid_impedance":
        return 0.0
    return f_d / C.default_gains(controller_id).kd_compliant[0]


def commanded_force(controller_id: str, mount: Mount, f_d: float = 10.0) -> float:
    """The steady push each hybrid law commands on the wall of ``press_and_slide``: F_d for
    hybrid_pf; for hybrid impedance, Kd in series with the wall's spring over the press depth."""
    if controller_id != "hybrid_impedance":
        return f_d
    kd = C.default_gains(controller_id).kd_compliant[0]
    k = mount.stiffness_n_per_m
    return (kd if k is None else kd * k / (kd + k)) * press_m(controller_id, f_d)


def press_and_slide(controller_id, arm, mount, f_d=10.0, margin_m=0.005, gains=None):
    """The plate approaches a wall (X_d ends on its face, or ``press_m`` past it), the hybrid
    switch starting ``margin_m`` before it; Y and theta are force-controlled to F_d = (f_d, -, 0)
    and Z then slides 30 mm."""
    arm, scene = plate_against_wall(arm, mount)
    y0, z0 = scene.wall_y_m - 0.02, scene.wall_center_z_m
    task = C.Task(force_axes=C.PLATE_TASK.force_axes, switch_start_m=scene.wall_y_m - margin_m)
    y1 = scene.wall_y_m + press_m(controller_id, f_d)
    approach = segment((y0, z0, 0.0), (y1, z0, 0.0), 1.5, f_d=(f_d, 0.0, 0.0))
    slide = segment((0.0, 0.0, 0.0), (0.0, 0.03, 0.0), 1.0, start_s=2.5)

    def reference(t):
        a, b = approach(t), slide(t)
        return C.Reference(a.x + b.x, a.xd + b.xd, a.xdd + b.xdd, a.f, a.fd, a.fdd)

    plant, ctl = build(controller_id, arm, scene, (y0, z0, 0.0), task, gains)
    return record(plant, ctl, reference, 4.0)


def steady_force_and_tracking(rows) -> tuple[float, float]:
    force = np.mean([-o.contact_wrench[0] for r, c, o in rows[-500:]])
    z_error = rms([r.x[1] - o.ee[1] for r, c, o in rows[2500:]])
    return force, z_error


@pytest.mark.parametrize("controller_id", ["hybrid_pf", "hybrid_impedance"])
@pytest.mark.parametrize("mount", [Mount(), SPRING_WALL], ids=["rigid", "spring"])
def test_hybrid_laws_hold_the_commanded_force_and_track_the_other_axis(controller_id, mount):
    """Friction off (the law's own property; friction is the next test): steady force within 5 %
    of what the law commands (F_d = 10 N; for hybrid impedance Kd (X_d - X_wall), 10 N on the rigid
    wall, 9.7 N on the spring), and Z keeps following its 30 mm slide within 1 mm RMS."""
    force, z_error = steady_force_and_tracking(press_and_slide(controller_id, FRICTIONLESS, mount))
    print(f"{controller_id}: steady force {force:.2f} N of {commanded_force(controller_id, mount):.2f} N, "
          f"Z tracking RMS {z_error * 1e3:.3f} mm")
    assert force == pytest.approx(commanded_force(controller_id, mount), rel=0.05)
    assert z_error < 1e-3


def test_with_friction_only_hybrid_impedance_keeps_the_force():
    """eq. 15 has no integral action, so joint stiction leaves hybrid_pf short of F_d; hybrid
    impedance's inner position loop nullifies the friction (section 2.3's reason for eqs. 11-12)
    and realises its Kd (X_d - X_wall) within 5 %."""
    errors = {}
    for cid in ("hybrid_pf", "hybrid_impedance"):
        force = steady_force_and_tracking(press_and_slide(cid, WITH_FRICTION, SPRING_WALL))[0]
        errors[cid] = force / commanded_force(cid, SPRING_WALL) - 1
    print(f"with friction, steady force error: hybrid_pf {errors['hybrid_pf']:+.1%}, "
          f"hybrid_impedance {errors['hybrid_impedance']:+.1%}")
    assert abs(errors["hybrid_impedance"]) < 0.05
    assert abs(errors["hybrid_pf"]) > 2 * abs(errors["hybrid_impedance"])


# Eq. 11 at impedance_inner's default gains (Md 5 kg, Kd 600 N/m, the 30 Hz force filter) is not
# stable on a stiff contact: on the rigid wall hybrid impedance rings at 22-64 Hz with +-10 N. A
# test of a property other than that stability runs the law with a 200 Hz filter, where it holds
# the rigid wall (+-0.6 N).
STABLE_FILTER = {"force_cutoff_hz": 200.0}


def test_hybrid_impedance_holds_the_position_axis_still_against_wall_friction():
    """Joint friction on, rigid wall, at rest after the 30 mm slide along Z (its last 0.4 s): the
    Z error stays within 25 um RMS and the force within 1 N RMS of its mean. Compensating the
    measured wall friction on Z as well (J^T F_e in full) made a limit cycle here: 55 um."""
    rows = press_and_slide("hybrid_impedance", WITH_FRICTION, Mount(), gains=STABLE_FILTER)[-400:]
    z_error = np.array([o.ee[1] - r.x[1] for r, c, o in rows])
    force = np.array([-o.contact_wrench[0] for r, c, o in rows])
    print(f"hybrid_impedance at rest on the wall: Z error std {z_error.std() * 1e6:.1f} um, "
          f"force {force.mean():.2f} +- {force.std():.2f} N")
    assert z_error.std() < 25e-6
    assert force.std() < 1.0 and all(o.n_contacts > 0 for r, c, o in rows)


def switch_transient(rows) -> float:
    """Peak contact force from the start of the selection switch to 0.2 s after its end."""
    s_force = np.array([c.selection[0] for r, c, o in rows])
    t = np.array([o.t for r, c, o in rows])
    start, end = t[np.argmax(s_force < 1.0)], t[np.argmax(s_force == s_force.min())]
    return max(float(np.hypot(*o.contact_wrench[:2])) for r, c, o in rows if start <= o.t <= end + 0.2)


@pytest.mark.parametrize("mount", [Mount(), SPRING_WALL], ids=["rigid", "spring"])
def test_abrupt_selection_switch_hits_harder_than_the_interpolated_one(mount):
    """Section 2.4: switched in one tick before contact, the force law (F = 0 < F_d) accelerates
    the tool into the wall; switched in 5 steps, the position loop's share keeps it slow."""
    peaks = {cid: switch_transient(press_and_slide(cid, WITH_FRICTION, mount))
             for cid in ("hybrid_pf", "hybrid_pf_abrupt")}
    print(f"switch transient: interpolated {peaks['hybrid_pf']:.1f} N, abrupt {peaks['hybrid_pf_abrupt']:.1f} N")
    assert peaks["hybrid_pf_abrupt"] > 1.3 * peaks["hybrid_pf"]


def test_the_force_derivative_makes_hybrid_pf_noisy():
    """Section 2.4: eq. 15 needs F', differenced from a noisy sensor. In steady contact hybrid_pf's
    torque jitter grows with the noise, and at 0.5 N of noise it is mostly the Kdf F' term's: more
    than 3 x the jitter with Kdf = 0 (measured 7.6 x)."""
    def jitter(noise, gains=None):
        arm, scene = plate_against_wall(FRICTIONLESS, SPRING_WALL)
        x = np.array([scene.wall_y_m, scene.wall_center_z_m, 0.0])
        task = C.Task(force_axes=C.PLATE_TASK.force_axes, switch_start_m=scene.wall_y_m - 0.005)
        sensor = SensorParams(noise_std=(noise, noise, noise / 30))
        plant, ctl = build("hybrid_pf", arm, scene, x, task, gains, sensor=sensor)
        rows = record(plant, ctl, lambda t: C.Reference.still(x, f=(10.0, 0.0, 0.0)), 2.0)
        tau = np.array([c.tau for r, c, o in rows[-1000:]])
        return float(np.std(np.diff(tau[:, 0])))

    quiet, noisy, without_derivative = jitter(0.05), jitter(0.5), jitter(0.5, {"kdf": 0.0})
    print(f"hybrid_pf torque jitter (joint 1, N m/tick): {quiet:.4f} at 0.05 N noise, {noisy:.4f} at 0.5 N, "
          f"{without_derivative:.4f} at 0.5 N with Kdf = 0")
    assert noisy > 3 * quiet
    assert noisy > 3 * without_derivative


def test_contact_wrench_from_sensor_matches_the_plant_truth():
    """The one sign conversion: the sensor's reading turned into F_e equals minus the true
    environment wrench on the tool (the plate pressed flush on a rigid wall, noise off)."""
    arm, scene = plate_against_wall(FRICTIONLESS)
    model = model_of(arm)
    plant, _ = build("joint_pd", arm, scene, (scene.wall_y_m - 0.0005, scene.wall_center_z_m, 0.0), C.PLATE_TASK,
                     sensor=IDEAL_SENSOR)
    push = np.array([15.0, 0.0, 0.0])
    for _ in range(1500):
        q, qd = plant.joint_state()
        d = dynamics(model, q, qd)
        observation = plant.step(d.G + d.J.T @ push - 2.0 * qd)
    f_e = C.contact_wrench_from_sensor(model, observation.ee, observation.wrench_sensor)
    np.testing.assert_allclose(f_e, -observation.contact_wrench, atol=0.05)
    assert f_e[0] == pytest.approx(15.0, rel=0.01)


def test_contact_wrench_from_sensor_removes_the_tool_s_inertia():
    """Free space, one 0.1 ms substep from rest under large torques: the sensor feels the tool's
    weight and inertia only, so F_e with the TCP's acceleration (from the analytic model) is zero on
    every axis, while the reading taken as at rest would report several N of contact."""
    model, rng = model_of(FRICTIONLESS), np.random.default_rng(3)
    for _ in range(5):
        q = ik(model, np.array([0.5, 0.3, rng.uniform(-0.5, 0.5)]))
        tau = dynamics(model, q, np.zeros(3)).G + rng.uniform(-1, 1, 3) * np.array([60.0, 30.0, 8.0])
        plant = make_plant(FRICTIONLESS, OUT_OF_REACH, q, physics=PhysicsParams(dt=1e-4, substeps=1),
                      sensor=IDEAL_SENSOR)
        observation = plant.step(tau)
        a_tcp = dynamics(model, q, np.zeros(3)).J @ forward_dynamics(model, q, np.zeros(3), tau)
        f_e = C.contact_wrench_from_sensor(model, observation.ee, observation.wrench_sensor, a_tcp.tolist())
        np.testing.assert_allclose(f_e, 0.0, atol=1e-6)
        at_rest = C.contact_wrench_from_sensor(model, observation.ee, observation.wrench_sensor)
        assert np.linalg.norm(at_rest[:2]) > 0.3


def test_the_inner_loop_follows_an_accelerating_reference():
    """eq. 12 with X_r'' fed forward: a push on the tool ramping to 20 N along the compliant Z in
    0.2 s drives X_r 33 mm (eq. 11: F / Kd), and the TCP follows it within 20 um, where dropping the
    feed-forward (the printed eq. 12) lags 32 um. Frictionless, noiseless, a 1 kHz force filter, so
    that nothing but the inner loop's own dynamics separates X from X_r."""
    x0 = np.array([0.5, 0.3, 0.0])
    plant, ctl = build("impedance_inner", FRICTIONLESS, OUT_OF_REACH, x0, C.PEG_TASK, {"force_cutoff_hz": 1000.0},
                       sensor=IDEAL_SENSOR)
    state, observation, lag, moved = ctl.initial_state(), plant.initial_state(), 0.0, 0.0
    for _ in range(1200):
        push = np.array([0.0, 20.0 * min(1.0, observation.t / 0.2), 0.0])
        sensed = C.Sensed(observation.t, observation.q, observation.qd, observation.wrench_sensor)
        command, state = ctl.step(state, sensed, C.Reference.still(x0))
        lag = max(lag, abs(observation.ee[1] - command.x_reference[1]))
        moved = max(moved, command.x_reference[1] - x0[1])
        observation = plant.step(command.tau, external_wrench=push)
    assert moved == pytest.approx(20.0 / ImpedanceGains().kd_compliant[1], rel=0.03)
    assert lag < 20e-6, f"|z - z_r| reached {lag * 1e6:.1f} um"


@pytest.mark.parametrize("theta", [0.0, 0.6, -0.9])
def test_contact_wrench_from_sensor_is_zero_for_a_tool_at_rest(theta):
    arm = FRICTIONLESS
    model = model_of(arm)
    plant, _ = build("joint_pd", arm, OUT_OF_REACH, (0.45, 0.35, theta), C.PEG_TASK,
                     sensor=IDEAL_SENSOR)
    observation = plant.initial_state()
    f_e = C.contact_wrench_from_sensor(model, observation.ee, observation.wrench_sensor)
    np.testing.assert_allclose(f_e, 0.0, atol=1e-9)


@pytest.mark.parametrize("controller_id", C.CONTROLLERS)
@pytest.mark.parametrize("reading, fault, clipped", [
    (np.array([np.nan, 0.0, 0.0]), "non_finite_wrench", False),
    (np.array([1e6, -1e6, 1e3]), "", True),
    (np.array([100.0, 0.0, 0.0]), "", True),  # a saturated sensor reports its range exactly
])
def test_bad_wrench_readings_give_bounded_flagged_torques(controller_id, reading, fault, clipped):
    model = model_of(WITH_FRICTION)
    task = C.Task(force_axes=C.PEG_TASK.force_axes, switch_start_m=0.0, sensor_range=(100.0, 200.0, 7.0))
    ctl = C.make_controller(controller_id, model, task, 1e-3)
    x = np.array([0.5, 0.3, 0.0])
    q = ik(model, x)
    state = ctl.initial_state()
    for reading_now in (np.zeros(3), reading, reading):
        command, state = ctl.step(state, C.Sensed(0.0, q, np.zeros(3), reading_now), C.Reference.still(x))
    assert command.fault == fault and command.sensor_clipped is clipped
    assert command.fault in ("", *C.FAULT_CODES)
    assert np.all(np.isfinite(command.tau))
    assert np.all(np.abs(command.tau) <= np.asarray(model.tau_max_nm))


def test_non_finite_joint_state_holds_the_last_torque():
    model = model_of(WITH_FRICTION)
    ctl = C.make_controller("impedance_inner", model, C.PEG_TASK, 1e-3)
    x = np.array([0.5, 0.3, 0.0])
    q = ik(model, x)
    first, state = ctl.step(ctl.initial_state(), C.Sensed(0.0, q, np.zeros(3), np.zeros(3)), C.Reference.still(x))
    held, _ = ctl.step(state, C.Sensed(0.001, q * np.nan, np.zeros(3), np.zeros(3)), C.Reference.still(x))
    assert held.fault == "non_finite_joint_state"
    np.testing.assert_array_equal(held.tau, first.tau)


def test_a_singular_pose_is_named_a_singular_jacobian():
    """The arm stretched out straight (q2 = q3 = 0 makes J rank-deficient): the law cannot invert J,
    says so, and holds its last torque."""
    model = model_of(WITH_FRICTION)
    ctl = C.make_controller("impedance_inner", model, C.PEG_TASK, 1e-3)
    straight = np.array([0.3, 0.0, 0.0])
    command, _ = ctl.step(ctl.initial_state(), C.Sensed(0.0, straight, np.zeros(3), np.zeros(3)),
                          C.Reference.still(np.array([0.5, 0.3, 0.0])))
    assert command.fault == "singular_jacobian"
    np.testing.assert_array_equal(command.tau, np.zeros(3))


@pytest.mark.parametrize("controller_id, overrides, message", [
    ("impedance", {"md": [0.0, 0.0, 0.0]}, "gains.md must be > 0"),
    ("impedance_inner", {"md": [5.0, 0.0, 0.05]}, "gains.md must be > 0"),
    ("hybrid_impedance", {"md": [5.0, 5.0, 0.0]}, "gains.md must be > 0"),
    ("hybrid_impedance", {"kpf": 1.0}, "gains.kpf is not a gain of this controller"),
    ("hybrid_impedance", {"kd_stiff": [1.0, 1.0, 1.0]}, "gains.kd_stiff is not a gain of this controller"),
    ("hybrid_pf_abrupt", {"switch_step_m": 0.001}, "gains.switch_step_m is not a gain of this controller"),
    ("impedance", {"inner_kp": [1.0, 1.0, 1.0]}, "gains.inner_kp is not a gain of this controller"),
    ("implicit", {"force_cutoff_hz": 30.0}, "gains.force_cutoff_hz is not a gain of this controller"),
    ("hybrid_pf", {"switch_steps": 2.7}, "gains.switch_steps must be an integer"),
    ("hybrid_pf", {"switch_steps": -1}, "gains.switch_steps must be finite and >= 0"),
    ("hybrid_pf", {"switch_step_m": 0.0}, "gains.switch_step_m must be > 0"),
    ("hybrid_pf", {"switch_step_s": 0.1}, "gains.switch_step_s is not a gain of this controller"),
    ("hybrid_impedance", {"contact_threshold_n": 2.0}, "gains.contact_threshold_n is not a gain of this controller"),
    ("impedance_inner", {"force_cutoff_hz": 0.0}, "gains.force_cutoff_hz must be > 0"),
    ("joint_pd", {"kp": [1.0, 2.0]}, "gains.kp must be 3 numbers"),
    ("joint_pd", {"kp": [1.0, 2.0, "x"]}, "gains.kp must be 3 numbers"),
    ("implicit", {"kv": [1.0, -2.0, 3.0]}, "gains.kv must be finite and >= 0"),
])
def test_gains_that_would_divide_by_zero_or_truncate_are_refused(controller_id, overrides, message):
    with pytest.raises(ValueError, match=message):
        C.make_controller(controller_id, model_of(WITH_FRICTION), HYBRID_PEG_TASK, 1e-3, overrides)


def torques_in_contact(controller_id: str, overrides: dict) -> np.ndarray:
    """Three ticks of a law, torques per tick: the peg pose 2 mm into the hybrid switch's transition
    section (S 0.6 on Z), off X_d on every axis and moving, with a varying wrench on the sensor and
    a varying F_d; a state where every gain of every law acts on the torque."""
    model = model_of(WITH_FRICTION)
    task = C.Task(force_axes=C.PEG_TASK.force_axes, switch_start_m=0.498)
    ctl = C.make_controller(controller_id, model, task, 1e-3, overrides)
    q, qd = ik(model, np.array([0.5, 0.3, 0.005])), np.array([0.002, -0.003, 0.004])
    state, rows = ctl.initial_state(), []
    readings = ([3.0, -2.0, 0.1], [5.0, 1.0, -0.2], [4.0, 0.0, 0.05])
    for k, reading in enumerate(readings):
        ref = C.Reference(np.array([0.5001, 0.2999, 0.004]), np.array([1e-3, 2e-3, -1e-3]), np.array([0.01, -0.01, 0.05]),
                          np.array([2.0 + k, -1.0 - k, 0.1]), np.array([1.0, 2.0, 0.0]), np.zeros(3))
        command, state = ctl.step(state, C.Sensed(k * 1e-3, q, qd, np.array(reading)), ref)
        assert not any(command.saturated), "a saturated torque hides its gains"
        rows.append(command.tau)
    return np.array(rows)


@pytest.mark.parametrize("controller_id", C.CONTROLLERS)
def test_every_gain_of_a_law_changes_its_torque(controller_id):
    """A law's gains class holds only what the law reads: each gain, scaled by 1.5 (an integer one
    raised by 1), changes the torque of ``torques_in_contact`` by more than 1e-6 N m."""
    defaults = C.default_gains(controller_id)
    nominal = torques_in_contact(controller_id, {})
    for f in dataclasses.fields(defaults):
        value = getattr(defaults, f.name)
        if isinstance(value, int):
            changed = value + 1
        else:
            changed = [1.5 * v for v in value] if isinstance(value, tuple) else 1.5 * value
        difference = np.abs(torques_in_contact(controller_id, {f.name: changed}) - nominal).max()
        assert difference > 1e-6, f"{controller_id}: gains.{f.name} does not change the torque"


def test_an_integral_float_is_taken_as_an_integer_gain():
    ctl = C.make_controller("hybrid_pf", model_of(WITH_FRICTION), HYBRID_PEG_TASK, 1e-3, {"switch_steps": 3.0})
    assert ctl.gains.switch_steps == 3 and isinstance(ctl.gains.switch_steps, int)


def test_torques_saturate_at_the_actuator_limits_and_say_so():
    model = model_of(WITH_FRICTION)
    ctl = C.make_controller("joint_pd", model, C.PEG_TASK, 1e-3)
    q = ik(model, np.array([0.5, 0.3, 0.0]))
    far_away = C.Reference.still(np.array([0.2, 0.6, 1.0]))
    command, _ = ctl.step(ctl.initial_state(), C.Sensed(0.0, q, np.zeros(3), np.zeros(3)), far_away)
    assert command.saturated == tuple(bool(v) for v in np.abs(command.tau) >= np.asarray(model.tau_max_nm))
    assert all(command.saturated)
    np.testing.assert_array_equal(np.abs(command.tau), np.asarray(model.tau_max_nm))


def test_gain_overrides_are_checked():
    model = model_of(WITH_FRICTION)
    with pytest.raises(ValueError, match="gains.kpp_typo is not a gain"):
        C.make_controller("hybrid_pf", model, HYBRID_PEG_TASK, 1e-3, {"kpp_typo": 1.0})
    with pytest.raises(ValueError, match="gains.kpf must be"):
        C.make_controller("hybrid_pf", model, HYBRID_PEG_TASK, 1e-3, {"kpf": -1.0})
    with pytest.raises(ValueError, match="controller must be one of"):
        C.make_controller("pid", model, HYBRID_PEG_TASK, 1e-3)
    with pytest.raises(ValueError, match="task.switch_start_m is required by the hybrid laws"):
        C.make_controller("hybrid_pf", model, C.PEG_TASK, 1e-3)
    tuned = C.make_controller("hybrid_pf", model, HYBRID_PEG_TASK, 1e-3, {"kpf": 900, "kpp": [1.0, 2.0, 3.0]})
    assert tuned.gains.kpf == 900.0 and tuned.gains.kpp == (1.0, 2.0, 3.0)


def test_controllers_are_pure_functions_of_their_state():
    """The same state and inputs give the same command, however often and in whatever order."""
    model = model_of(WITH_FRICTION)
    ctl = C.make_controller("hybrid_impedance", model, HYBRID_PEG_TASK, 1e-3)
    x = np.array([0.5, 0.3, 0.0])
    sensed = C.Sensed(0.0, ik(model, x), np.zeros(3), np.array([1.0, 3.0, 0.1]))
    _, state = ctl.step(ctl.initial_state(), sensed, C.Reference.still(x))
    first, _ = ctl.step(state, sensed, C.Reference.still(x))
    ctl.step(state, C.Sensed(0.0, ik(model, x), np.zeros(3), np.array([9.0, -3.0, 0.0])), C.Reference.still(x))
    again, _ = ctl.step(state, sensed, C.Reference.still(x))
    np.testing.assert_array_equal(first.tau, again.tau)
    assert math.isfinite(first.tau.sum())


def test_the_selection_matrix_follows_the_tcp_s_furthest_advance():
    """In closed loop on the plate, hybrid_pf's diag(S) on each force axis is 1 minus the TCP's
    furthest advance past the switch start over 5 mm, clipped to [0, 1], at every tick; the
    position axis stays 1. The abrupt variant goes from 1 to 0 in one tick, where the TCP first
    passes the same start."""
    margin_m, ramp_m = 0.005, 0.005
    arm, scene = plate_against_wall(FRICTIONLESS, SPRING_WALL)
    start_m = scene.wall_y_m - margin_m
    for cid in ("hybrid_pf", "hybrid_pf_abrupt"):
        rows = press_and_slide(cid, FRICTIONLESS, SPRING_WALL, margin_m=margin_m)
        s = np.array([c.selection for r, c, o in rows])
        furthest = np.maximum.accumulate([o.ee[0] for r, c, o in rows])
        if cid == "hybrid_pf":
            expected = 1.0 - np.clip((furthest - start_m) / ramp_m, 0.0, 1.0)
            assert len(np.unique(np.round(s[:, 0], 6))) > 100  # continuous, not 6 levels
        else:
            expected = np.where(furthest >= start_m, 0.0, 1.0)
            assert np.count_nonzero(np.diff(s[:, 0])) == 1
        assert s[-1, 0] == 0.0  # fully switched by the end
        # the controller's TCP is its model's forward kinematics, within nanometres of the plant's
        np.testing.assert_allclose(s[:, 0], expected, atol=1e-5)
        np.testing.assert_allclose(s[:, 2], expected, atol=1e-5)
        np.testing.assert_array_equal(s[:, 1], 1.0)
