"""The plant against physics it must obey: rigid-body dynamics, statics, stiction, the sensor's
momentum balance, contact at micron clearances, and energy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.model import ArmModel, dynamics, forward_dynamics, gravity, ik, mass_matrix
from sim2d.arm import ArmParams, JointFriction, LinkParams, peg_tool, plate_tool
from sim2d.plant import PhysicsParams, make_plant
from sim2d.scenes import PAPER_CLEARANCES_MM, Mount, PegScene, PlateScene
from sim2d.sensor import SensorParams

FRICTIONLESS = ArmParams(friction=JointFriction(enabled=False))
NOISELESS = SensorParams(noise_std=(0.0, 0.0, 0.0), lowpass_hz=None)
OUT_OF_REACH = PegScene(entry_y_m=5.0)  # the environment exists, but the arm cannot touch it


def model_of(arm: ArmParams) -> ArmModel:
    return ArmModel.from_arm_record(dataclasses.asdict(arm))


def test_model_and_plant_accelerations_agree_at_the_default_substep():
    """With friction off, one 0.1 ms substep (the default: 1 ms tick / 10) from 25 random states
    and torques: Pymunk's joint accelerations equal M^-1 (tau - V qd - G) within 0.5 %."""
    model, rng = model_of(FRICTIONLESS), np.random.default_rng(7)
    h = PhysicsParams().dt / PhysicsParams().substeps
    errors = []
    for _ in range(25):
        q, qd = rng.uniform(-1.5, 1.5, 3), rng.uniform(-2.0, 2.0, 3)
        tau = rng.uniform(-1.0, 1.0, 3) * np.array([60.0, 30.0, 8.0])
        plant = make_plant(FRICTIONLESS, OUT_OF_REACH, q, physics=PhysicsParams(dt=h, substeps=1))
        plant.set_state(q, qd)
        qdd_plant = (plant.step(tau).qd - qd) / h
        qdd_model = forward_dynamics(model, q, qd, tau)
        errors.append(np.linalg.norm(qdd_plant - qdd_model) / np.linalg.norm(qdd_model))
    print(f"max relative acceleration error {max(errors):.2e} at substep {h:g} s")
    assert max(errors) < 5e-3


@pytest.mark.parametrize("q0", [(0.3, 1.2, -1.5), (-0.4, 2.0, -1.2), (1.0, -1.4, 0.9)])
def test_gravity_compensation_from_the_model_holds_the_arm_still(q0):
    model = model_of(FRICTIONLESS)
    plant = make_plant(FRICTIONLESS, OUT_OF_REACH, np.array(q0))
    start = plant.tcp_pose()
    state = None
    for _ in range(2000):
        q, _ = plant.joint_state()
        state = plant.step(gravity(model, q))
    drift_m = np.linalg.norm(state.ee[:2] - start[:2])
    assert drift_m < 1e-4, f"TCP drifted {drift_m * 1e3:.3f} mm in 2 s"


@pytest.mark.parametrize("engine", ["chipmunk", "mujoco"])
@pytest.mark.parametrize("joint", [0, 1, 2])
def test_stiction_holds_a_joint_below_the_coulomb_torque_and_not_above(joint, engine):
    """G plus 0.8 x the Coulomb level on one joint: it stays put. 1.2 x: it slides, and the logged
    friction torque opposes the motion with the Coulomb plus viscous magnitude. On both engines
    (MuJoCo's friction loss with its default reference, 0.02 s and no noslip, creeps at 1-7 mrad/s
    here: benchmarks/joint_friction.py)."""
    arm = ArmParams()
    model = model_of(arm)
    q0 = np.array([0.3, 1.2, -1.5])
    coulomb = arm.friction.coulomb_nm[joint]
    moved = {}
    for factor in (0.8, 1.2):
        plant = make_plant(arm, OUT_OF_REACH, q0, physics=PhysicsParams(engine=engine))
        extra = np.zeros(3)
        extra[joint] = factor * coulomb
        for _ in range(500):
            q, _ = plant.joint_state()
            state = plant.step(gravity(model, q) + extra)
        moved[factor] = abs(state.q[joint] - q0[joint])
        if factor > 1:
            qd = state.qd[joint]
            assert qd > 0
            expected = -(coulomb + arm.friction.viscous_nms[joint] * qd)
            assert state.tau_friction[joint] == pytest.approx(expected, rel=0.02)
    assert moved[0.8] < 1e-6, f"joint {joint} crept {moved[0.8]:.2e} rad below the Coulomb level"
    assert moved[1.2] > 1e-3


@pytest.mark.parametrize("theta_deg", [0.0, 30.0, -50.0])
def test_sensor_at_rest_reads_the_tool_weight_in_both_frames(theta_deg):
    """At rest the tool pushes on the flange with its weight, straight down in the world frame,
    rotated by -theta in the sensor frame; its moment about the flange is -m g com cos(theta)."""
    arm = FRICTIONLESS
    model = model_of(arm)
    theta = math.radians(theta_deg)
    q0 = ik(model, np.array([0.45, 0.35, theta]))
    plant = make_plant(arm, OUT_OF_REACH, q0, sensor=NOISELESS)
    for _ in range(200):
        q, _ = plant.joint_state()
        state = plant.step(gravity(model, q))
    weight = arm.tool.mass_kg * arm.gravity_mps2
    world = state.wrist_wrench_world
    np.testing.assert_allclose(world[:2], [0.0, -weight], atol=weight * 1e-3)
    expected_sensor = [-weight * math.sin(theta), -weight * math.cos(theta)]
    np.testing.assert_allclose(state.wrench_sensor[:2], expected_sensor, atol=weight * 1e-3)
    assert state.wrench_sensor[2] == pytest.approx(-weight * arm.tool.com_m * math.cos(theta), rel=1e-3)


def test_sensor_reads_a_known_push_against_a_rigid_wall():
    """The flush plate pushed into a rigid wall with 20 N along +Y by tau = G + J^T F: the wall
    pushes back -20 N, and the flange feels that plus the tool's weight, signs and all."""
    arm = FRICTIONLESS.with_tool(plate_tool())
    model = model_of(arm)
    scene = PlateScene(tilt_deg=0.0)
    q0 = ik(model, np.array([scene.wall_y_m - 0.0005, scene.wall_center_z_m, 0.0]))
    plant = make_plant(arm, scene, q0, sensor=NOISELESS)
    push = np.array([20.0, 0.0, 0.0])
    for _ in range(1500):
        q, qd = plant.joint_state()
        d = dynamics(model, q, qd)
        state = plant.step(d.G + d.J.T @ push - 2.0 * qd)  # light joint damping settles it
    weight = arm.tool.mass_kg * arm.gravity_mps2
    assert state.n_contacts == 2
    np.testing.assert_allclose(state.contact_wrench[:2], [-20.0, 0.0], atol=0.2)
    np.testing.assert_allclose(state.wrench_sensor[:2], [-20.0, -weight], atol=0.2)
    assert state.wrench_sensor[0] == pytest.approx(-20.0, rel=0.01)


def insert_peg(scene: PegScene, misalignment_m: float, substeps: int = 10, speed_mps: float = 0.01):
    """Drive the peg along the bore axis, offset by ``misalignment_m`` in Z, with a Cartesian
    stiffness law (stiff along Y, compliant in Z and theta, so the chamfer can steer it), the
    reference ending 1 mm past the bore's bottom. Joint friction is off: this drives the contact,
    it does not test a controller. Returns the final state, the deepest penetration and the peak
    contact force over the run."""
    arm = FRICTIONLESS
    model = model_of(arm)
    y_start, y_end = scene.entry_y_m - 0.005, scene.bottom_y_m + 0.001
    z = scene.axis_z_m + misalignment_m
    plant = make_plant(arm, scene, ik(model, np.array([y_start, z, 0.0])),
                  physics=PhysicsParams(substeps=substeps), sensor=NOISELESS)
    stiffness = np.array([3000.0, 300.0, 3.0])
    damping = 2.0 * np.sqrt(stiffness * np.array([3.0, 3.0, 0.02]))
    wall_depth = depth = peak = 0.0
    for k in range(int(((y_end - y_start) / speed_mps + 0.5) / plant.physics.dt)):
        q, qd = plant.joint_state()
        d = dynamics(model, q, qd)
        target = np.array([min(y_start + speed_mps * k * plant.physics.dt, y_end), z, 0.0])
        state = plant.step(d.G + d.J.T @ (stiffness * (target - d.x) - damping * (d.J @ qd)))
        depth = max(depth, state.max_penetration_m)
        if state.ee[0] < scene.bottom_y_m - 5e-4:
            wall_depth = depth
        peak = max(peak, float(np.hypot(*state.contact_wrench[:2])))
    return state, wall_depth, depth, peak


@pytest.mark.parametrize("clearance_mm", PAPER_CLEARANCES_MM)
def test_peg_enters_to_full_depth_without_penetrating_the_bore(clearance_mm):
    """At 10 mm/s, penetration into the walls stays below 10 % of the smallest clearance (Chipmunk
    detects a contact once it overlaps, so an impact sinks in by about the normal speed times the
    0.1 ms substep). The axial impact on the bottom may go deeper, by at most one substep's travel."""
    scene = PegScene(clearance_mm=clearance_mm)
    state, wall_depth, depth, _ = insert_peg(scene, misalignment_m=0.3e-3)
    print(f"clearance {clearance_mm} mm: walls {wall_depth * 1e6:.3f} um, bottom impact {depth * 1e6:.3f} um")
    assert abs(state.ee[0] - scene.bottom_y_m) < 1e-4, "the peg did not reach the bottom"
    assert wall_depth < 1e-6
    assert depth < 0.01 * PhysicsParams().dt / PhysicsParams().substeps


def test_spring_mounted_block_makes_the_impact_peak_independent_of_the_substep():
    scene = PegScene(clearance_mm=1.0, mount=Mount(stiffness_n_per_m=5e4))
    peaks = [insert_peg(scene, misalignment_m=0.3e-3, substeps=n)[3] for n in (10, 20)]
    print(f"peak contact force {peaks[0]:.2f} N at 10 substeps, {peaks[1]:.2f} N at 20")
    assert peaks[0] > 1.0
    assert abs(peaks[1] - peaks[0]) / peaks[0] < 0.05


def test_free_swing_conserves_energy():
    """Friction off, no torque, 2 s of swinging within the joint limits: the total energy moves
    by less than 1 % of the peak kinetic energy of the swing (the energy that changes form)."""
    model = model_of(FRICTIONLESS)
    plant = make_plant(FRICTIONLESS, OUT_OF_REACH, np.array([-1.0, 0.6, 0.4]))
    e0 = plant.energy()
    drift = peak_kinetic = 0.0
    for _ in range(2000):
        state = plant.step(np.zeros(3))
        assert np.all(state.q > np.array(FRICTIONLESS.q_min_rad) + 0.05), "the swing hit a joint limit"
        assert np.all(state.q < np.array(FRICTIONLESS.q_max_rad) - 0.05), "the swing hit a joint limit"
        drift = max(drift, abs(plant.energy() - e0))
        peak_kinetic = max(peak_kinetic, 0.5 * state.qd @ mass_matrix(model, state.q) @ state.qd)
    print(f"energy drift {drift:.4f} J against a peak kinetic energy of {peak_kinetic:.2f} J")
    assert peak_kinetic > 5.0
    assert drift / peak_kinetic < 0.01


def test_a_joint_driven_into_its_limit_stops_there_and_leaves_it_freely():
    """Gravity compensated, the wrist pushed at 2 N m towards +: it swings into its limit and rests
    on it within 1 mrad and 1 mrad/s. Pushed back, it leaves the limit without sticking to it."""
    model = model_of(FRICTIONLESS)
    plant = make_plant(FRICTIONLESS, OUT_OF_REACH, np.array([0.3, 1.2, 1.5]))
    q_max = FRICTIONLESS.q_max_rad[2]

    def push(torque: float):
        q, _ = plant.joint_state()
        return plant.step(gravity(model, q) + np.array([0.0, 0.0, torque]))

    for _ in range(1500):
        state = push(2.0)
    print(f"wrist at {state.q[2]:.5f} rad against a limit of {q_max:.5f}")
    assert abs(state.q[2] - q_max) < 1e-3 and abs(state.qd[2]) < 1e-3
    for _ in range(100):
        state = push(-2.0)
    assert state.q[2] < q_max - 0.1 and state.qd[2] < -1.0


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: PegScene(clearance_mm=-1.0), "clearance_mm"),
        (lambda: PegScene(clearance_mm=float("nan")), "clearance_mm"),
        (lambda: LinkParams(0.4, 0.0, 0.2, 0.1), "mass_kg"),
        (lambda: PlateScene(tilt_deg=60.0), "tilt_deg"),
        (lambda: Mount(stiffness_n_per_m=-5.0), "stiffness_n_per_m"),
        (lambda: SensorParams(noise_std=(0.1, -0.1, 0.0)), "noise_std"),
        (lambda: PhysicsParams(substeps=0), "substeps"),
        (lambda: make_plant(ArmParams(tool=peg_tool(30.0)), PegScene(peg_diameter_mm=40.0), np.zeros(3)), "peg_diameter_mm"),
        (lambda: make_plant(ArmParams(), PlateScene(), np.zeros(3)), "tool.shape"),
        (lambda: make_plant(ArmParams(), PegScene(), np.array([0.0, np.nan, 0.0])), "q0"),
    ],
)
def test_impossible_descriptions_are_refused_naming_the_field(build, field):
    with pytest.raises(ValueError, match=field):
        build()


def test_the_wrist_feels_the_tool_accelerate(seed=3):
    """Free space, one 0.1 ms substep from rest under large torques: the wrench the tool exerts on
    the flange is its weight plus its inertia, -(m a_c - m g) and -(I alpha + r_c x (m a_c - m g)),
    with a_c from the analytic model's joint accelerations (an oracle independent of the plant's
    own momentum balance). The inertial part is of the order of the weight here."""
    model, rng = model_of(FRICTIONLESS), np.random.default_rng(seed)
    tool, g = FRICTIONLESS.tool, FRICTIONLESS.gravity_mps2
    for _ in range(5):
        q = ik(model, np.array([0.5, 0.3, rng.uniform(-0.5, 0.5)]))
        tau = gravity(model, q) + rng.uniform(-1, 1, 3) * np.array([60.0, 30.0, 8.0])
        plant = make_plant(FRICTIONLESS, OUT_OF_REACH, q, physics=PhysicsParams(dt=1e-4, substeps=1), sensor=NOISELESS)
        state = plant.step(tau)
        a_tcp = dynamics(model, q, np.zeros(3)).J @ forward_dynamics(model, q, np.zeros(3), tau)
        theta, alpha = q.sum(), a_tcp[2]
        axis = np.array([math.cos(theta), math.sin(theta)])
        tcp_to_com = -(tool.length_m - tool.com_m) * axis
        a_com = a_tcp[:2] + alpha * np.array([-tcp_to_com[1], tcp_to_com[0]])
        on_tool = tool.mass_kg * a_com - tool.mass_kg * np.array([0.0, -g])  # flange -> tool
        lever = tool.com_m * axis  # flange -> centre of mass
        moment = tool.inertia_kgm2 * alpha + lever[0] * on_tool[1] - lever[1] * on_tool[0]
        expected = -np.array([*on_tool, moment])
        assert tool.mass_kg * np.linalg.norm(a_com) > 2.0  # the inertia is not negligible
        np.testing.assert_allclose(state.wrist_wrench_world, expected, rtol=1e-3, atol=1e-3)


def test_a_line_contact_carries_the_moment_that_presses_it():
    """The peg lying along the bore's lower wall, pressed down by 20 N and turned by 0.3 N m at
    the TCP (tau = G + J^T w, frictionless): it rests on two contact points, and the wall's
    wrench on the tool is exactly -w. Applying each point's own impulse gives the moment; applying
    their sum at the midpoint of the two points would give 5 % less."""
    model = model_of(FRICTIONLESS)
    scene = PegScene(clearance_mm=1.0)
    x = np.array([scene.entry_y_m + 0.03, scene.axis_z_m - 0.0003, 0.0])
    plant = make_plant(FRICTIONLESS, scene, ik(model, x), sensor=NOISELESS)
    push = np.array([0.0, -20.0, 0.3])
    for _ in range(1500):
        q, qd = plant.joint_state()
        d = dynamics(model, q, qd)
        state = plant.step(d.G + d.J.T @ push - 2.0 * qd)
    assert state.n_contacts == 2 and np.abs(state.qd).max() < 1e-6
    np.testing.assert_allclose(state.contact_wrench, -push, atol=2e-3)


@pytest.mark.parametrize("push, axis, clipped", [
    ((-150.0, 0.0, 0.0), 0, False),  # along the tool axis: the JR3's Fz, 200 N
    ((0.0, -150.0, 15.0), 1, True),  # across it: its Fx/Fy, 100 N (no moment at the flange)
])
def test_the_wrist_sensor_has_table_1_ranges_on_its_true_axes(push, axis, clipped):
    """The tool pushed at the TCP with 150 N and held there: along the tool axis the sensor reads
    it, within its 200 N axial range; across the axis it clips at 100 N. The cross push comes with
    the moment that leaves none at the flange, so only the force axis can clip (and the wrist's
    20 N m can hold it). The pose is low, so that the elbow's 80 N m can too."""
    arm = FRICTIONLESS
    model = model_of(arm)
    x0 = np.array([0.45, 0.1, 0.0])
    plant = make_plant(arm, OUT_OF_REACH, ik(model, x0), sensor=NOISELESS)
    push = np.array(push)
    hold = np.array([2e4, 2e4, 200.0])  # a stiff hold, so the pose stays at theta = 0
    for _ in range(300):
        q, qd = plant.joint_state()
        d = dynamics(model, q, qd)
        state = plant.step(d.G + d.J.T @ (hold * (x0 - d.x) - push) - 2.0 * qd, external_wrench=push)
    weight = np.array([0.0, -arm.tool.mass_kg * arm.gravity_mps2])
    true_force = push[:2] + weight  # the flange feels the push and the tool's weight
    np.testing.assert_allclose(state.wrist_wrench_world[:2], true_force, atol=0.2)
    assert state.sensor_saturated is clipped
    limit = plant.sensor.params.range_[axis]
    expected = math.copysign(limit, true_force[axis]) if clipped else true_force[axis]  # at theta = 0 the frames coincide
    assert state.wrench_sensor[axis] == pytest.approx(expected, abs=0.2)


def test_a_compliant_surface_deforms_by_the_force_over_its_stiffness():
    """The peg pressed axially on the bore's bottom with 40 N, the bottom on 1e5 N/m: the logged
    penetration (the tool's depth into the undeformed surface) is the normal force over k, 0.4 mm,
    and the normal force is the push."""
    k = 1e5
    scene = PegScene(clearance_mm=1.0, mount=Mount(stiffness_n_per_m=k))
    model = model_of(FRICTIONLESS)
    x = np.array([scene.bottom_y_m - 0.0002, scene.axis_z_m, 0.0])
    plant = make_plant(FRICTIONLESS, scene, ik(model, x), sensor=NOISELESS)
    push = np.array([40.0, 0.0, 0.0])
    hold, damping = np.array([0.0, 2000.0, 20.0]), np.array([60.0, 60.0, 0.5])  # Z and theta held
    for _ in range(2000):
        q, qd = plant.joint_state()
        d = dynamics(model, q, qd)
        state = plant.step(d.G + d.J.T @ (push + hold * (x - d.x) - damping * (d.J @ qd)))
    assert state.n_contacts > 0
    normal = -state.contact_wrench[0]  # along the bore's axis; friction may carry some of Z
    assert normal == pytest.approx(push[0], abs=0.05)
    assert state.max_penetration_m == pytest.approx(normal / k, rel=0.01)


def wedge(physics: PhysicsParams, mount: Mount) -> float:
    """The peg tilted 5 mrad inside a 0.01 mm bore and driven across it by a stiff Cartesian
    law, so that it wedges between the two walls: the peak contact force over 0.3 s."""
    scene = PegScene(clearance_mm=0.01, mount=mount)
    model = model_of(FRICTIONLESS)
    x0 = np.array([scene.entry_y_m + 0.02, scene.axis_z_m, 0.0])
    plant = make_plant(FRICTIONLESS, scene, ik(model, x0), physics=physics, sensor=NOISELESS)
    target = x0 + np.array([0.0, 0.0, 0.02])  # a turn the bore does not allow: it wedges
    stiffness, damping = np.array([2000.0, 2000.0, 200.0]), np.array([60.0, 60.0, 2.0])
    peak = 0.0
    for _ in range(300):
        q, qd = plant.joint_state()
        d = dynamics(model, q, qd)
        state = plant.step(d.G + d.J.T @ (stiffness * (target - d.x) - damping * (d.J @ qd)))
        peak = max(peak, float(np.hypot(*state.contact_wrench[:2])))
    return peak


def test_a_wedged_peg_s_forces_follow_the_compliance_not_the_solver():
    """Wedged across a 0.01 mm bore (two walls, a statically indeterminate jam when rigid), on the
    default compliant surfaces: the peak force at 10 substeps of 10 iterations agrees within 5 %
    with 40 substeps of 80 iterations."""
    mount = Mount(stiffness_n_per_m=1e5)
    coarse = wedge(PhysicsParams(), mount)
    fine = wedge(PhysicsParams(substeps=40, iterations=80), mount)
    print(f"wedge peak {coarse:.2f} N (10 x 10) against {fine:.2f} N (40 x 80)")
    assert coarse > 20.0
    assert abs(coarse - fine) / fine < 0.05


def test_another_pymunk_is_refused_naming_both_versions():
    """sim2d reads Chipmunk's structs: with any other Pymunk it must not start at all."""
    import subprocess
    import sys

    code = "import pymunk; pymunk.version = '7.4.0'; import sim2d.chipmunk"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert "through Pymunk 7.3.1's cffi and found Pymunk 7.4.0: install pymunk==7.3.1" in result.stderr
