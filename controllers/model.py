"""The controllers' analytic rigid-body model of the planar 3-link arm.

(Longer than most modules: kinematics, Jacobian and its derivative, M, V and G in closed form, and
their fast list-based twins for the control tick, kept together so that each can be checked against
the other.)

A controller carries its own *believed* model of the arm, as a real robot does, so this module is
built from plain numbers and needs nothing but numpy: it never imports the plant.

Conventions (those of the plant): world Y horizontal, Z up, gravity -Z. ``q_i`` is the angle of
link i relative to link i-1 about +X (counter-clockwise), ``q_1`` measured from world +Y. The tool
continues link 3's axis; its centre point (TCP) lies ``tool_length_m`` beyond the flange. Task
coordinates are the TCP pose X = (y, z, theta) with theta = q1 + q2 + q3, and a wrench is
F = (F_y, F_z, M_x).

The tool is rigid on link 3, so the model lumps the two into one body. Everything follows from the
absolute link angles phi = S q (S lower-triangular ones; written c1 = cos q1, c12 = cos(q1 + q2),
c123 = cos(q1 + q2 + q3), and c2, c3, c23 for the relative angles). A planar chain's kinetic energy is
0.5 phi'^T D phi' with

    D_jj = I_j + m_j c_j^2 + l_j^2 m_(>j)        D_jk = l_j a_k cos(phi_k - phi_j)   (j < k)
    a_j  = m_j c_j + l_j m_(>j)                  m_(>j) = mass of everything beyond link j

(c_j the COM distance, I_j the inertia about the COM), hence, with paper eq. 1
tau = M(q) qdd + V(q, qd) qd + G(q) + J^T F_e:

    M = S^T D S
    V qd = S^T h_phi,   h_phi_j = sum_k l_min(j,k) a_max(j,k) sin(phi_j - phi_k) phi'_k^2
    G = S^T g_phi,      g_phi_j = g a_j cos(phi_j)

and S^T x is the suffix sum (x_1 + x_2 + x_3, x_2 + x_3, x_3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from math import cos, sin
from typing import NamedTuple

import numpy as np

from contract.checks import check_number

N_JOINTS = 3

# A fully stretched or fully folded arm sits exactly on the workspace boundary; rounding may put
# its cos(q2) a few ulps beyond +-1, which must not make such a pose "unreachable".
_IK_BOUNDARY_TOLERANCE = 1e-9


# ArmModel field -> (number of entries, None for a scalar; lower bound; whether the bound is strict).
_FIELD_RULES = {
    "link_lengths_m": (N_JOINTS, 0.0, True),
    "link_masses_kg": (N_JOINTS, 0.0, True),
    "link_coms_m": (N_JOINTS, 0.0, False),
    "link_inertias_kgm2": (N_JOINTS, 0.0, True),
    "tool_length_m": (None, 0.0, True),
    "tool_mass_kg": (None, 0.0, True),
    "tool_com_m": (None, 0.0, False),
    "tool_inertia_kgm2": (None, 0.0, True),
    "base_yz_m": (2, -math.inf, True),
    "gravity_mps2": (None, 0.0, False),
    "tau_max_nm": (N_JOINTS, 0.0, True),
    "rotor_inertia_kgm2": (N_JOINTS, 0.0, False),
}


class _Coefficients(NamedTuple):
    """The configuration-independent numbers the dynamics need, computed once per model."""

    base_y: float
    base_z: float
    l1: float
    l2: float
    reach3: float  # joint 3 -> TCP: link 3 plus the tool
    d1: float  # D_11, D_22, D_33 (see the module docstring)
    d2: float
    d3: float
    b12: float  # l_1 a_2, l_1 a_3, l_2 a_3: the coupling coefficients D_jk / cos(phi_k - phi_j)
    b13: float
    b23: float
    ga1: float  # g a_j
    ga2: float
    ga3: float
    r1: float  # each joint's reflected rotor inertia, on M's diagonal
    r2: float
    r3: float


@dataclass(frozen=True)
class ArmModel:
    """The believed rigid-body parameters of the arm (SI units; per-link tuples from link 1 out).

    ``link_coms_m`` and ``tool_com_m`` are distances along the axis from the link's proximal joint
    and from the flange respectively; inertias are in-plane, about the body's own COM.
    """

    link_lengths_m: tuple[float, float, float]
    link_masses_kg: tuple[float, float, float]
    link_coms_m: tuple[float, float, float]
    link_inertias_kgm2: tuple[float, float, float]
    tool_length_m: float
    tool_mass_kg: float
    tool_com_m: float
    tool_inertia_kgm2: float
    base_yz_m: tuple[float, float]
    gravity_mps2: float
    tau_max_nm: tuple[float, float, float]
    #: each joint's rotor inertia reflected to its output: it turns with the joint's rate relative
    #: to the previous link, so it adds to M's diagonal alone (its gyroscopic coupling to the
    #: carrying link is neglected, as MuJoCo's armature does)
    rotor_inertia_kgm2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name, (entries, lower, strict) in _FIELD_RULES.items():
            value = getattr(self, name)
            if entries is None:
                check_number(f"model.{name}", value, lower, strict)
                object.__setattr__(self, name, float(value))
                continue
            try:
                values = tuple(value)
            except TypeError:
                values = ()
            if len(values) != entries:
                raise ValueError(f"model.{name} must have {entries} entries, got {value!r}")
            for i, v in enumerate(values):
                check_number(f"model.{name}[{i}]", v, lower, strict)
            # Lists from a dict become tuples so the model stays hashable and immutable.
            object.__setattr__(self, name, tuple(float(v) for v in values))
        object.__setattr__(self, "_coefficients", self._lumped_coefficients())

    def _lumped_coefficients(self) -> _Coefficients:
        l1, l2, l3 = self.link_lengths_m
        m1, m2, m3 = self.link_masses_kg
        c1, c2, c3 = self.link_coms_m
        i1, i2, i3 = self.link_inertias_kgm2
        # Link 3 and the tool as one body: its mass, and its first and second moments about joint 3
        # (parallel-axis theorem), which are exactly the lumped body's m c and I + m c^2.
        tool_com_from_joint3 = l3 + self.tool_com_m
        m3_lumped = m3 + self.tool_mass_kg
        a3 = m3 * c3 + self.tool_mass_kg * tool_com_from_joint3
        d3 = i3 + m3 * c3**2 + self.tool_inertia_kgm2 + self.tool_mass_kg * tool_com_from_joint3**2
        a2 = m2 * c2 + l2 * m3_lumped
        a1 = m1 * c1 + l1 * (m2 + m3_lumped)
        g = self.gravity_mps2
        return _Coefficients(
            base_y=self.base_yz_m[0],
            base_z=self.base_yz_m[1],
            l1=l1,
            l2=l2,
            reach3=l3 + self.tool_length_m,
            d1=i1 + m1 * c1**2 + l1**2 * (m2 + m3_lumped),
            d2=i2 + m2 * c2**2 + l2**2 * m3_lumped,
            d3=d3,
            b12=l1 * a2,
            b13=l1 * a3,
            b23=l2 * a3,
            ga1=g * a1,
            ga2=g * a2,
            ga3=g * a3,
            r1=self.rotor_inertia_kgm2[0],
            r2=self.rotor_inertia_kgm2[1],
            r3=self.rotor_inertia_kgm2[2],
        )

    @classmethod
    def from_arm_record(cls, d: dict) -> "ArmModel":
        """Build the model from an arm record, the layout ``contract.records.ARM`` defines (what a
        trial's log stores as ``arm``: per link length, mass, centre of mass and inertia, the tool
        likewise, base, gravity, torque limits). Only the rigid-body keys are read; friction and
        joint limits belong to the plant."""
        links, tool = d["links"], d["tool"]
        return cls(
            link_lengths_m=tuple(link["length_m"] for link in links),
            link_masses_kg=tuple(link["mass_kg"] for link in links),
            link_coms_m=tuple(link["com_m"] for link in links),
            link_inertias_kgm2=tuple(link["inertia_kgm2"] for link in links),
            tool_length_m=tool["length_m"],
            tool_mass_kg=tool["mass_kg"],
            tool_com_m=tool["com_m"],
            tool_inertia_kgm2=tool["inertia_kgm2"],
            base_yz_m=tuple(d["base_yz_m"]),
            gravity_mps2=d["gravity_mps2"],
            tau_max_nm=tuple(d["tau_max_nm"]),
            rotor_inertia_kgm2=tuple(d["rotor_inertia_kgm2"]),
        )



def with_model_error(model: ArmModel, mass_scale: float = 1.0, rotor_inertia_scale: float = 1.0) -> ArmModel:
    """A copy of ``model`` whose link and tool masses and inertias are multiplied by ``mass_scale``
    and its rotor inertias by ``rotor_inertia_scale``.

    Geometry (lengths, COM positions) is unchanged, so without rotors M(q) and G(q) scale by
    exactly ``mass_scale``.
    """
    check_number("mass_scale", mass_scale, 0.0, True)
    check_number("rotor_inertia_scale", rotor_inertia_scale, 0.0)
    return replace(
        model,
        rotor_inertia_kgm2=tuple(r * rotor_inertia_scale for r in model.rotor_inertia_kgm2),
        link_masses_kg=tuple(m * mass_scale for m in model.link_masses_kg),
        link_inertias_kgm2=tuple(i * mass_scale for i in model.link_inertias_kgm2),
        tool_mass_kg=model.tool_mass_kg * mass_scale,
        tool_inertia_kgm2=model.tool_inertia_kgm2 * mass_scale,
    )


class Dynamics(NamedTuple):
    """All model terms at one state (q, qd); see :func:`dynamics`."""

    x: np.ndarray  # TCP pose (y, z, theta) [m, m, rad]
    J: np.ndarray  # 3x3 Jacobian, dX = J dq (eq. 3)
    jdot_qd: np.ndarray  # J-dot qd [m/s^2, m/s^2, rad/s^2] (eq. 9)
    M: np.ndarray  # 3x3 mass matrix [kg m^2]
    h: np.ndarray  # V(q, qd) qd [N m]
    G: np.ndarray  # gravity torque [N m]


# --- The shared arithmetic, on Python floats: numpy's per-call overhead would dominate a 3x3 model.


def _floats(v) -> list:
    return v.tolist() if isinstance(v, np.ndarray) else v


def _trig(q) -> tuple:
    q1, q2, q3 = _floats(q)
    q12 = q1 + q2
    q123 = q12 + q3
    q23 = q2 + q3
    return (
        q123,
        cos(q1), sin(q1), cos(q12), sin(q12), cos(q123), sin(q123),
        cos(q2), sin(q2), cos(q3), sin(q3), cos(q23), sin(q23),
    )  # fmt: skip


def _absolute_rates(qd) -> tuple[float, float, float]:
    qd1, qd2, qd3 = _floats(qd)
    return qd1, qd1 + qd2, qd1 + qd2 + qd3


def _pose_and_jacobian(k: _Coefficients, t: tuple) -> tuple[list, list]:
    q123, c1, s1, c12, s12, c123, s123 = t[:7]
    # (y_i, z_i): the vector from joint i to the TCP; column i of J is its perpendicular.
    y3, z3 = k.reach3 * c123, k.reach3 * s123
    y2, z2 = y3 + k.l2 * c12, z3 + k.l2 * s12
    y1, z1 = y2 + k.l1 * c1, z2 + k.l1 * s1
    pose = [k.base_y + y1, k.base_z + z1, q123]
    jac = [[-z1, -z2, -z3], [y1, y2, y3], [1.0, 1.0, 1.0]]
    return pose, jac


def _jdot_qd(k: _Coefficients, t: tuple, w: tuple) -> list:
    _, c1, s1, c12, s12, c123, s123 = t[:7]
    w1, w2, w3 = w
    # The TCP's centripetal acceleration: each link vector rotating at its absolute rate w_i.
    a1, a2, a3 = k.l1 * w1 * w1, k.l2 * w2 * w2, k.reach3 * w3 * w3
    return [-(a1 * c1 + a2 * c12 + a3 * c123), -(a1 * s1 + a2 * s12 + a3 * s123), 0.0]


def _mass_matrix(k: _Coefficients, t: tuple) -> list:
    c2, c3, c23 = t[7], t[9], t[11]
    d12, d13, d23 = k.b12 * c2, k.b13 * c23, k.b23 * c3
    m33 = k.d3
    m23 = m33 + d23
    m22 = k.d2 + d23 + m23
    m13 = m23 + d13
    m12 = m22 + d12 + d13
    m11 = k.d1 + m12 + d12 + d13
    return [[m11 + k.r1, m12, m13], [m12, m22 + k.r2, m23], [m13, m23, m33 + k.r3]]


def _bias(k: _Coefficients, t: tuple, w: tuple) -> list:
    s2, s3, s23 = t[8], t[10], t[12]
    w1, w2, w3 = w
    w1, w2, w3 = w1 * w1, w2 * w2, w3 * w3
    h1 = -k.b12 * s2 * w2 - k.b13 * s23 * w3
    h2 = k.b12 * s2 * w1 - k.b23 * s3 * w3
    h3 = k.b13 * s23 * w1 + k.b23 * s3 * w2
    return [h1 + h2 + h3, h2 + h3, h3]


def _gravity(k: _Coefficients, t: tuple) -> list:
    c1, c12, c123 = t[1], t[3], t[5]
    g3 = k.ga3 * c123
    g2 = k.ga2 * c12 + g3
    return [k.ga1 * c1 + g2, g2, g3]


# --- Public API.


def fk(model: ArmModel, q) -> np.ndarray:
    """Forward kinematics of the TCP.

    Parameters
    ----------
    model : ArmModel
    q : array_like, shape (3,)
        Joint angles [rad].

    Returns
    -------
    ndarray, shape (3,)
        X = (y, z, theta) [m, m, rad], theta = q1 + q2 + q3.
    """
    pose, _ = _pose_and_jacobian(model._coefficients, _trig(q))
    return np.array(pose)


def jacobian(model: ArmModel, q) -> np.ndarray:
    """TCP Jacobian J(q) of eq. 3, dX = J dq.

    Parameters
    ----------
    model : ArmModel
    q : array_like, shape (3,)
        Joint angles [rad].

    Returns
    -------
    ndarray, shape (3, 3)
        Rows d(y, z, theta) / dq [m/rad, m/rad, 1].
    """
    _, jac = _pose_and_jacobian(model._coefficients, _trig(q))
    return np.array(jac)


def jdot_qd(model: ArmModel, q, qd) -> np.ndarray:
    """J-dot(q, qd) qd, the velocity-product term of Xdd = J qdd + J-dot qd (used in eq. 9).

    Parameters
    ----------
    model : ArmModel
    q, qd : array_like, shape (3,)
        Joint angles [rad] and rates [rad/s].

    Returns
    -------
    ndarray, shape (3,)
        [m/s^2, m/s^2, rad/s^2]; the theta entry is always 0.
    """
    return np.array(_jdot_qd(model._coefficients, _trig(q), _absolute_rates(qd)))


def mass_matrix(model: ArmModel, q) -> np.ndarray:
    """Joint-space mass matrix M(q) of eq. 1, symmetric positive definite.

    Parameters
    ----------
    model : ArmModel
    q : array_like, shape (3,)
        Joint angles [rad].

    Returns
    -------
    ndarray, shape (3, 3)
        [kg m^2].
    """
    return np.array(_mass_matrix(model._coefficients, _trig(q)))


def bias(model: ArmModel, q, qd) -> np.ndarray:
    """Coriolis and centrifugal torque V(q, qd) qd of eq. 1 (planar, so no gyroscopic term).

    Parameters
    ----------
    model : ArmModel
    q, qd : array_like, shape (3,)
        Joint angles [rad] and rates [rad/s].

    Returns
    -------
    ndarray, shape (3,)
        [N m].
    """
    return np.array(_bias(model._coefficients, _trig(q), _absolute_rates(qd)))


def gravity(model: ArmModel, q) -> np.ndarray:
    """Gravity torque G(q) of eq. 1: dU/dq, the joint torque that holds the arm still.

    Parameters
    ----------
    model : ArmModel
    q : array_like, shape (3,)
        Joint angles [rad].

    Returns
    -------
    ndarray, shape (3,)
        [N m].
    """
    return np.array(_gravity(model._coefficients, _trig(q)))


def dynamics(model: ArmModel, q, qd) -> Dynamics:
    """Every model term at (q, qd) from one pass of trigonometry.

    Parameters
    ----------
    model : ArmModel
    q, qd : array_like, shape (3,)
        Joint angles [rad] and rates [rad/s].

    Returns
    -------
    Dynamics
        ``x`` = fk, ``J`` = jacobian (eq. 3), ``jdot_qd`` (eq. 9), and the eq. 1 terms ``M``,
        ``h`` = V qd and ``G``, each as the corresponding function returns it.
    """
    return Dynamics(*(np.array(term) for term in dynamics_lists(model, q, qd)))


def dynamics_lists(model: ArmModel, q, qd) -> Dynamics:
    """:func:`dynamics` as plain lists (matrices as lists of rows): the 1 kHz control path, where
    building six numpy arrays would cost as much as the model itself."""
    k = model._coefficients
    t = _trig(q)
    w = _absolute_rates(qd)
    pose, jac = _pose_and_jacobian(k, t)
    return Dynamics(pose, jac, _jdot_qd(k, t, w), _mass_matrix(k, t), _bias(k, t, w), _gravity(k, t))


def kinematics_lists(model: ArmModel, q) -> tuple[list, list]:
    """(TCP pose, Jacobian rows) at ``q`` as plain lists, for the control path."""
    return _pose_and_jacobian(model._coefficients, _trig(q))


def forward_dynamics(model: ArmModel, q, qd, tau, f_tcp=None) -> np.ndarray:
    """Joint accelerations from eq. 1: qdd = M^-1 (tau - V qd - G - J^T F_e).

    Parameters
    ----------
    model : ArmModel
    q, qd : array_like, shape (3,)
        Joint angles [rad] and rates [rad/s].
    tau : array_like, shape (3,)
        Joint torques [N m].
    f_tcp : array_like, shape (3,), optional
        F_e = (F_y, F_z, M_x) [N, N, N m], the wrench the TCP exerts *on the environment*
        (the environment pushes back with -F_e). None means free motion.

    Returns
    -------
    ndarray, shape (3,)
        qdd [rad/s^2].
    """
    terms = dynamics(model, q, qd)
    rhs = np.asarray(tau, dtype=float) - terms.h - terms.G
    if f_tcp is not None:
        rhs = rhs - terms.J.T @ np.asarray(f_tcp, dtype=float)
    return np.linalg.solve(terms.M, rhs)


def _wrap_angle(a: float) -> float:
    """The angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def ik_lists(model: ArmModel, pose, elbow_up: bool = True) -> list:
    """Analytic inverse kinematics of the planar 3R, as a list (the control path; :func:`ik` as an
    array): the q with fk(model, q) = pose.

    The TCP pose fixes the wrist (joint 3) position; joints 1-2 then form a two-link arm with
    cos q2 = (r^2 - l1^2 - l2^2) / (2 l1 l2), r the base-to-wrist distance.

    Parameters
    ----------
    model : ArmModel
    pose : array_like, shape (3,)
        TCP pose (y, z, theta) [m, m, rad].
    elbow_up : bool
        True for q2 <= 0 (elbow above the shoulder-wrist line when reaching along +Y),
        False for q2 >= 0.

    Returns
    -------
    list of 3 floats
        q [rad]: q1 and q3 wrapped into [-pi, pi), q2 in [-pi, pi]. Joint limits are not checked.

    Raises
    ------
    ValueError
        If the pose is not finite or its wrist point is out of the arm's reach.
    """
    k = model._coefficients
    y, z, theta = map(float, _floats(pose))
    if not all(map(math.isfinite, (y, z, theta))):
        raise ValueError(f"ik: pose must be three finite numbers, got {pose!r}")
    wrist_y = y - k.base_y - k.reach3 * cos(theta)
    wrist_z = z - k.base_z - k.reach3 * sin(theta)
    cos_q2 = (wrist_y**2 + wrist_z**2 - k.l1**2 - k.l2**2) / (2 * k.l1 * k.l2)
    if abs(cos_q2) > 1 + _IK_BOUNDARY_TOLERANCE:
        raise ValueError(
            f"ik: pose ({y:.6g}, {z:.6g}, {theta:.6g}) is unreachable: its wrist is "
            f"{math.hypot(wrist_y, wrist_z):.6g} m from the base, outside "
            f"[{abs(k.l1 - k.l2):.6g}, {k.l1 + k.l2:.6g}] m"
        )
    q2 = math.acos(max(-1.0, min(1.0, cos_q2)))
    if elbow_up:
        q2 = -q2
    q1 = math.atan2(wrist_z, wrist_y) - math.atan2(k.l2 * sin(q2), k.l1 + k.l2 * cos(q2))
    q3 = theta - q1 - q2
    return [_wrap_angle(q1), q2, _wrap_angle(q3)]


def ik(model: ArmModel, pose, elbow_up: bool = True) -> np.ndarray:
    """:func:`ik_lists` as an array, shape (3,)."""
    return np.array(ik_lists(model, pose, elbow_up))


__all__ = [
    "ArmModel",
    "Dynamics",
    "bias",
    "dynamics",
    "fk",
    "forward_dynamics",
    "gravity",
    "ik",
    "ik_lists",
    "jacobian",
    "jdot_qd",
    "mass_matrix",
    "with_model_error",
]
