"""The controllers' analytic model against hand values and against independent formulations.

Finite differences appear only here, as oracles. Central differences with step h have truncation
error ~ h^2 |f'''| / 6 and rounding error ~ eps |f| / h; for the O(1) functions of this arm
h = 1e-6 gives ~1e-12 + ~1e-10, so the finite-difference tolerances below (1e-7, scaled by the
size of the quantity) leave a margin of ~1000x while still catching any wrong term.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.model import (
    ArmModel,
    bias,
    dynamics,
    fk,
    forward_dynamics,
    gravity,
    ik,
    jacobian,
    jdot_qd,
    mass_matrix,
    with_model_error,
)
from sim2d.arm import ArmParams, plate_tool

FD_STEP = 1e-6
FD_TOL = 1e-7
N_RANDOM = 25


def default_model() -> ArmModel:
    return ArmModel.from_arm_record(dataclasses.asdict(ArmParams()))


def lopsided_model() -> ArmModel:
    """No uniform rods, distinct masses, an off-origin base: symmetries cannot hide a bug."""
    return ArmModel(
        link_lengths_m=(0.5, 0.3, 0.15),
        link_masses_kg=(7.0, 3.0, 1.2),
        link_coms_m=(0.1, 0.25, 0.02),
        link_inertias_kgm2=(0.21, 0.033, 0.004),
        tool_length_m=0.12,
        tool_mass_kg=0.8,
        tool_com_m=0.09,
        tool_inertia_kgm2=0.002,
        base_yz_m=(0.2, -0.35),
        gravity_mps2=9.81,
        tau_max_nm=(100.0, 50.0, 10.0),
    )


MODELS = pytest.mark.parametrize("model", [default_model(), lopsided_model()], ids=["default", "lopsided"])


def random_states(seed: int, n: int = N_RANDOM):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(-math.pi, math.pi, 3), rng.uniform(-3.0, 3.0, 3)


# --- An independent description of the arm: four separate bodies (the tool is *not* lumped), with
# COM velocities composed joint by joint as v = sum_j qd_j x (p - p_joint_j).


def bodies(model: ArmModel, q):
    """([(mass, inertia about COM, COM position)] for links 1-3 and the tool, [joint positions])."""
    angle, joint = 0.0, np.array(model.base_yz_m)
    out, joints = [], []
    for i in range(3):
        angle += q[i]
        axis = np.array([math.cos(angle), math.sin(angle)])
        joints.append(joint)
        out.append((model.link_masses_kg[i], model.link_inertias_kgm2[i], joint + model.link_coms_m[i] * axis))
        joint = joint + model.link_lengths_m[i] * axis
    out.append((model.tool_mass_kg, model.tool_inertia_kgm2, joint + model.tool_com_m * axis))
    return out, joints


def kinetic_energy(model: ArmModel, q, qd) -> float:
    body_list, joints = bodies(model, q)
    energy = 0.0
    for index, (mass, inertia, com) in enumerate(body_list):
        n_moving = min(index + 1, 3)  # the tool rides on all three joints
        v = np.zeros(2)
        for j in range(n_moving):
            r = com - joints[j]
            v += qd[j] * np.array([-r[1], r[0]])
        omega = sum(qd[:n_moving])
        energy += 0.5 * mass * v @ v + 0.5 * inertia * omega**2
    return energy


def potential_energy(model: ArmModel, q) -> float:
    body_list, _ = bodies(model, q)
    return model.gravity_mps2 * sum(mass * com[1] for mass, _, com in body_list)


def central_difference(f, x, direction, step=FD_STEP):
    return (f(x + step * direction) - f(x - step * direction)) / (2 * step)


# --- Forward kinematics.


def test_fk_stretched_along_y():
    m = default_model()
    np.testing.assert_allclose(fk(m, [0.0, 0.0, 0.0]), [0.45 + 0.40 + 0.10 + 0.10, 0.0, 0.0], rtol=0, atol=1e-15)


def test_fk_straight_up():
    m = default_model()
    np.testing.assert_allclose(fk(m, [math.pi / 2, 0.0, 0.0]), [0.0, 1.05, math.pi / 2], rtol=0, atol=1e-15)


def test_fk_elbow_right_angle_then_wrist_back_to_horizontal():
    # Link 1 along +Y, link 2 straight up, link 3 + tool along +Y again.
    m = default_model()
    np.testing.assert_allclose(fk(m, [0.0, math.pi / 2, -math.pi / 2]), [0.45 + 0.20, 0.40, 0.0], atol=1e-15)


def test_fk_adds_the_base_offset():
    m = lopsided_model()
    reach = 0.5 + 0.3 + 0.15 + 0.12
    np.testing.assert_allclose(fk(m, [0.0, 0.0, 0.0]), [0.2 + reach, -0.35, 0.0], atol=1e-15)
    np.testing.assert_allclose(fk(m, [-math.pi / 2, 0.0, 0.0]), [0.2, -0.35 - reach, -math.pi / 2], atol=1e-15)


# --- Jacobian and J-dot.


@MODELS
def test_jacobian_matches_finite_differences_of_fk(model):
    for q, _ in random_states(1):
        numeric = np.column_stack([central_difference(lambda x: fk(model, x), q, e) for e in np.eye(3)])
        np.testing.assert_allclose(jacobian(model, q), numeric, rtol=0, atol=FD_TOL)


def test_jacobian_transpose_maps_a_tcp_force_to_joint_torques_by_lever_arms():
    # Stretched along +Y, a vertical TCP force F_z has lever arm (distance to the TCP) at each joint.
    m = default_model()
    tau = jacobian(m, [0.0, 0.0, 0.0]).T @ np.array([0.0, 10.0, 0.0])
    np.testing.assert_allclose(tau, [10.0 * 1.05, 10.0 * 0.60, 10.0 * 0.20], rtol=1e-14)


@MODELS
def test_jdot_qd_matches_time_derivative_of_jacobian_along_motion(model):
    for q, qd in random_states(2):
        # d/dt J(q0 + qd t) qd at t = 0 is the directional derivative of J along qd.
        numeric = central_difference(lambda x: jacobian(model, x), q, qd) @ qd
        np.testing.assert_allclose(jdot_qd(model, q, qd), numeric, rtol=0, atol=FD_TOL * (1 + qd @ qd))


# --- Mass matrix, bias and gravity.


@MODELS
def test_mass_matrix_is_symmetric_positive_definite(model):
    for q, _ in random_states(3):
        M = mass_matrix(model, q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


@MODELS
def test_mass_matrix_gives_the_kinetic_energy_of_the_separate_bodies(model):
    for q, qd in random_states(4):
        expected = kinetic_energy(model, q, qd)
        assert 0.5 * qd @ mass_matrix(model, q) @ qd == pytest.approx(expected, rel=1e-12)


@MODELS
def test_bias_matches_the_lagrangian_form(model):
    # h = Mdot qd - 0.5 d/dq (qd^T M qd), with Mdot the derivative of M along qd.
    for q, qd in random_states(5):
        m_dot = central_difference(lambda x: mass_matrix(model, x), q, qd)
        grad = np.array([central_difference(lambda x: qd @ mass_matrix(model, x) @ qd, q, e) for e in np.eye(3)])
        expected = m_dot @ qd - 0.5 * grad
        scale = np.abs(mass_matrix(model, q)).max() * (1 + qd @ qd)
        np.testing.assert_allclose(bias(model, q, qd), expected, rtol=0, atol=FD_TOL * scale)


@MODELS
def test_bias_does_no_work(model):
    # Power balance (skew-symmetry of Mdot - 2V): qd^T V qd = 0.5 qd^T Mdot qd.
    for q, qd in random_states(6):
        m_dot = central_difference(lambda x: mass_matrix(model, x), q, qd)
        scale = np.abs(mass_matrix(model, q)).max() * (1 + qd @ qd) ** 1.5
        assert qd @ bias(model, q, qd) == pytest.approx(0.5 * qd @ m_dot @ qd, abs=FD_TOL * scale)


def test_bias_vanishes_at_rest_and_gravity_vanishes_without_gravity():
    m = lopsided_model()
    np.testing.assert_array_equal(bias(m, [0.3, -1.0, 2.0], [0.0, 0.0, 0.0]), np.zeros(3))
    weightless = dataclasses.replace(m, gravity_mps2=0.0)
    np.testing.assert_array_equal(gravity(weightless, [0.3, -1.0, 2.0]), np.zeros(3))


@MODELS
def test_gravity_is_the_gradient_of_potential_energy(model):
    for q, _ in random_states(7):
        numeric = np.array([central_difference(lambda x: potential_energy(model, x), q, e) for e in np.eye(3)])
        np.testing.assert_allclose(gravity(model, q), numeric, rtol=0, atol=FD_TOL * 100)


def test_gravity_hand_value_stretched_horizontal():
    # Each body's weight times its horizontal distance from the joint, summed over what the joint carries.
    m = default_model()
    g = 9.81
    tau3 = g * (1.5 * 0.05 + 0.5 * 0.15)  # link 3 COM at 0.05 m, tool COM at 0.10 + 0.05 m
    tau2 = g * (5.0 * 0.2 + 1.5 * (0.4 + 0.05) + 0.5 * (0.4 + 0.15))
    tau1 = g * (8.0 * 0.225 + 5.0 * (0.45 + 0.2) + 1.5 * (0.85 + 0.05) + 0.5 * (0.85 + 0.15))
    np.testing.assert_allclose(gravity(m, [0.0, 0.0, 0.0]), [tau1, tau2, tau3], rtol=1e-14)


# --- dynamics() and forward dynamics.


@MODELS
def test_dynamics_equals_the_individual_functions(model):
    for q, qd in random_states(8):
        terms = dynamics(model, q, qd)
        np.testing.assert_array_equal(terms.x, fk(model, q))
        np.testing.assert_array_equal(terms.J, jacobian(model, q))
        np.testing.assert_array_equal(terms.jdot_qd, jdot_qd(model, q, qd))
        np.testing.assert_array_equal(terms.M, mass_matrix(model, q))
        np.testing.assert_array_equal(terms.h, bias(model, q, qd))
        np.testing.assert_array_equal(terms.G, gravity(model, q))


def test_dynamics_accepts_lists_and_arrays_alike():
    m = default_model()
    from_lists = dynamics(m, [0.1, 0.2, 0.3], [1, -1, 0.5])
    from_arrays = dynamics(m, np.array([0.1, 0.2, 0.3]), np.array([1.0, -1.0, 0.5]))
    for a, b in zip(from_lists, from_arrays):
        np.testing.assert_array_equal(a, b)


@MODELS
def test_forward_dynamics_satisfies_eq_1(model):
    rng = np.random.default_rng(9)
    for q, qd in random_states(9):
        tau, f_e = rng.uniform(-50, 50, 3), rng.uniform(-20, 20, 3)
        qdd = forward_dynamics(model, q, qd, tau, f_e)
        rebuilt = mass_matrix(model, q) @ qdd + bias(model, q, qd) + gravity(model, q) + jacobian(model, q).T @ f_e
        np.testing.assert_allclose(rebuilt, tau, rtol=0, atol=1e-9 * (1 + np.abs(tau).max()))


@MODELS
def test_gravity_torque_holds_the_arm_still(model):
    for q, _ in random_states(10, n=5):
        np.testing.assert_allclose(forward_dynamics(model, q, np.zeros(3), gravity(model, q)), 0, atol=1e-12)


def test_forward_dynamics_external_wrench_sign():
    # F_e is what the TCP exerts on the environment: pushing up (+Z) on it, the arm is pushed down.
    m = dataclasses.replace(default_model(), gravity_mps2=0.0)
    qdd = forward_dynamics(m, [0.0, 0.0, 0.0], np.zeros(3), np.zeros(3), f_tcp=[0.0, 10.0, 0.0])
    z_acceleration = (jacobian(m, [0.0, 0.0, 0.0]) @ qdd)[1]
    assert z_acceleration < 0


@MODELS
def test_free_motion_conserves_energy(model):
    # RK4 with tau = 0: total energy is conserved to the integrator's O(dt^4) error, which any wrong
    # term in M, h or G would swamp.
    def energy(q, qd):
        return kinetic_energy(model, q, qd) + potential_energy(model, q)

    def rate(state):
        q, qd = state[:3], state[3:]
        return np.concatenate([qd, forward_dynamics(model, q, qd, np.zeros(3))])

    state = np.array([0.4, -0.8, 1.1, 0.5, -0.3, 1.0])
    e0 = energy(state[:3], state[3:])
    dt = 1e-4
    for _ in range(2000):
        k1 = rate(state)
        k2 = rate(state + dt / 2 * k1)
        k3 = rate(state + dt / 2 * k2)
        k4 = rate(state + dt * k3)
        state = state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert energy(state[:3], state[3:]) == pytest.approx(e0, abs=1e-8 * (1 + abs(e0)))


# --- Inverse kinematics.


def wrapped(q):
    return (np.asarray(q) + math.pi) % (2 * math.pi) - math.pi


@MODELS
@pytest.mark.parametrize("elbow_up", [True, False])
def test_ik_round_trips_fk(model, elbow_up):
    rng = np.random.default_rng(11)
    for _ in range(N_RANDOM):
        q2 = rng.uniform(0.05, math.pi - 0.05) * (-1 if elbow_up else 1)
        q = np.array([rng.uniform(-math.pi, math.pi), q2, rng.uniform(-math.pi, math.pi)])
        solved = ik(model, fk(model, q), elbow_up=elbow_up)
        np.testing.assert_allclose(wrapped(solved - q), 0, atol=1e-9)
        np.testing.assert_allclose(fk(model, solved), fk(model, q), atol=1e-12)


def test_ik_elbow_up_puts_the_elbow_above_the_shoulder_wrist_line():
    m = default_model()
    up, down = ik(m, [0.8, 0.0, 0.0], elbow_up=True), ik(m, [0.8, 0.0, 0.0], elbow_up=False)
    assert up[1] < 0 < down[1]
    assert math.sin(up[0]) > 0 > math.sin(down[0])  # the elbow joint's height is l1 sin(q1)


def test_ik_solves_the_stretched_boundary_pose():
    m = default_model()
    np.testing.assert_allclose(ik(m, fk(m, [0.3, 0.0, 0.0])), [0.3, 0.0, 0.0], atol=1e-6)


@pytest.mark.parametrize(
    "pose",
    [
        [2.0, 0.0, 0.0],  # beyond reach
        [0.2, 0.0, 0.0],  # wrist at 0.0 m from the base, inside the |l1 - l2| = 0.05 m hole
        [0.5, math.nan, 0.0],
    ],
)
def test_ik_raises_on_unreachable_or_invalid_pose(pose):
    with pytest.raises(ValueError, match="ik: pose"):
        ik(default_model(), pose)


# --- Construction from the plant's data, validation and model error.


def test_from_arm_record_reads_the_plant_parameters():
    params = ArmParams().with_tool(plate_tool())
    m = ArmModel.from_arm_record(dataclasses.asdict(params))
    assert m.link_lengths_m == tuple(link.length_m for link in params.links)
    assert m.link_masses_kg == tuple(link.mass_kg for link in params.links)
    assert m.link_coms_m == tuple(link.com_m for link in params.links)
    assert m.link_inertias_kgm2 == tuple(link.inertia_kgm2 for link in params.links)
    assert (m.tool_length_m, m.tool_mass_kg, m.tool_com_m, m.tool_inertia_kgm2) == (
        params.tool.length_m,
        params.tool.mass_kg,
        params.tool.com_m,
        params.tool.inertia_kgm2,
    )
    assert m.base_yz_m == params.base_yz_m
    assert m.gravity_mps2 == params.gravity_mps2
    assert m.tau_max_nm == params.tau_max_nm


def test_default_model_numbers():
    m = default_model()
    assert m.link_lengths_m == (0.45, 0.40, 0.10)
    assert m.link_masses_kg == (8.0, 5.0, 1.5)
    assert m.link_coms_m == (0.225, 0.20, 0.05)
    assert m.link_inertias_kgm2 == pytest.approx((8.0 * 0.45**2 / 12, 5.0 * 0.40**2 / 12, 1.5 * 0.10**2 / 12))
    assert (m.tool_length_m, m.tool_mass_kg, m.tool_com_m) == (0.10, 0.5, 0.05)
    assert m.tau_max_nm == (150.0, 80.0, 20.0)
    # M_33 at any q: link 3 and tool about joint 3 (parallel axis), by hand.
    m33 = 1.5 * 0.1**2 / 12 + 1.5 * 0.05**2 + 0.5 * 0.1**2 / 12 + 0.5 * 0.15**2
    assert mass_matrix(m, [0.7, -0.2, 1.3])[2, 2] == pytest.approx(m33, rel=1e-14)


def test_sequences_become_tuples_so_the_model_is_hashable():
    m = dataclasses.replace(default_model(), link_lengths_m=[0.45, 0.4, 0.1], base_yz_m=np.array([0.0, 0.0]))
    assert m.link_lengths_m == (0.45, 0.4, 0.1) and m.base_yz_m == (0.0, 0.0)
    assert hash(m) == hash(default_model()) and m == default_model()


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("link_masses_kg", (8.0, 0.0, 1.5), r"model\.link_masses_kg\[1\] must be a finite number > 0, got 0\.0"),
        ("link_lengths_m", (0.45, math.nan, 0.1), r"model\.link_lengths_m\[1\]"),
        ("link_inertias_kgm2", (-0.1, 0.1, 0.1), r"model\.link_inertias_kgm2\[0\]"),
        ("link_coms_m", (0.1, 0.1, -0.01), r"model\.link_coms_m\[2\] must be a finite number >= 0"),
        ("link_masses_kg", (8.0, 5.0), r"model\.link_masses_kg must have 3 entries"),
        ("tool_mass_kg", 0.0, r"model\.tool_mass_kg must be a finite number > 0, got 0\.0"),
        ("tool_length_m", math.inf, r"model\.tool_length_m"),
        ("tool_com_m", -0.01, r"model\.tool_com_m"),
        ("tool_inertia_kgm2", "1", r"model\.tool_inertia_kgm2"),
        ("base_yz_m", (0.0, math.nan), r"model\.base_yz_m\[1\] must be a finite number, got nan"),
        ("gravity_mps2", -9.81, r"model\.gravity_mps2"),
        ("tau_max_nm", (150.0, 0.0, 20.0), r"model\.tau_max_nm\[1\]"),
        ("tau_max_nm", 150.0, r"model\.tau_max_nm must have 3 entries"),
    ],
)
def test_validation_names_the_field_and_value(field, value, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(default_model(), **{field: value})


def test_with_model_error_scales_masses_and_inertias_only():
    m = lopsided_model()
    heavy = with_model_error(m, mass_scale=1.3)
    assert heavy.link_masses_kg == pytest.approx(tuple(1.3 * v for v in m.link_masses_kg), rel=1e-15)
    assert heavy.link_inertias_kgm2 == pytest.approx(tuple(1.3 * v for v in m.link_inertias_kgm2), rel=1e-15)
    assert heavy.tool_mass_kg == pytest.approx(1.3 * m.tool_mass_kg, rel=1e-15)
    assert heavy.tool_inertia_kgm2 == pytest.approx(1.3 * m.tool_inertia_kgm2, rel=1e-15)
    assert (heavy.link_lengths_m, heavy.link_coms_m, heavy.tool_com_m) == (m.link_lengths_m, m.link_coms_m, m.tool_com_m)
    for q, qd in random_states(12, n=5):
        np.testing.assert_allclose(mass_matrix(heavy, q), 1.3 * mass_matrix(m, q), rtol=1e-13)
        np.testing.assert_allclose(bias(heavy, q, qd), 1.3 * bias(m, q, qd), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(gravity(heavy, q), 1.3 * gravity(m, q), rtol=1e-13, atol=1e-12)
        np.testing.assert_array_equal(fk(heavy, q), fk(m, q))
    assert with_model_error(m) == m
    with pytest.raises(ValueError, match="mass_scale"):
        with_model_error(m, mass_scale=0.0)
