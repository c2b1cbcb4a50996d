"""What a controller sees and returns each tick, as plain data, and the force-signal handling that
every law shares: the sensor-to-F_e conversion (the one place where that sign is decided) and the
low-pass filter whose output the laws use, with the force derivative taken from it.

Sign convention: eq. 1 writes F_e, the wrench the end-effector exerts **on the environment**, at the
tool centre point (moment about the TCP), world frame (y, z, theta). The wrist sensor reports the
wrench the tool exerts **on the flange**, in the sensor frame (the world frame rotated by theta),
moment about the flange. ``contact_wrench_from_sensor`` turns one into the other.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .model import ArmModel

# The records below are built every control tick: NamedTuples, immutable like frozen dataclasses
# but built in C (a frozen dataclass sets each field through object.__setattr__: measured 2-3x the
# cost of a NamedTuple of the same fields).


class Sensed(NamedTuple):
    """One tick's measurements: joint angles (rad), rates (rad/s), the wrist sensor's reading in
    the sensor frame (N, N, N m). ``t`` is the time (s)."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    wrench_sensor: np.ndarray


class Reference(NamedTuple):
    """The desired trajectory sample X_d, Xd_dot, Xd_ddot (m, rad and their rates) and the desired
    wrench on the environment F_d with its two derivatives (N, N m, per s, per s^2), world frame."""

    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    f: np.ndarray
    fd: np.ndarray
    fdd: np.ndarray

    @staticmethod
    def still(x: np.ndarray, f: np.ndarray | None = None) -> "Reference":
        zero = np.zeros(3)
        return Reference(np.asarray(x, float), zero, zero, zero if f is None else np.asarray(f, float), zero, zero)


class Command(NamedTuple):
    """A controller's output: joint torques (N m, after saturation) and what it wants logged:
    ``x_reference`` the reference actually tracked (X_r, or X_d for laws without one),
    ``selection`` the diagonal of S over (y, z, theta), ``f_e`` the filtered F_e it used,
    ``saturated`` per joint whether its torque was clipped at the actuator limit,
    ``sensor_clipped`` whether the wrench reading was at or beyond the sensor's range (and clipped
    to it), ``fault`` one of ``contract.vocabulary.FAULT_CODES``, or '' if none."""

    tau: np.ndarray
    x_reference: np.ndarray
    selection: np.ndarray
    f_e: np.ndarray
    saturated: tuple[bool, bool, bool]
    sensor_clipped: bool
    fault: str


def contact_wrench_from_sensor(model: ArmModel, x, wrench_sensor, tcp_accel=None) -> list:
    """F_e (eq. 1): the wrench the TCP exerts on the environment, world frame, moment about the TCP.

    The tool's balance gives: reading (rotated to the world) = F_contact + m_t g - m_t a_c, where
    F_contact = -F_e is the environment's push on the tool and a_c its centre of mass's
    acceleration; moments about the flange add the weight's and the inertia's moments at the centre
    of mass and F_contact's at the TCP. ``tcp_accel`` (y'', z'', theta'') is the controller's estimate
    of the TCP's acceleration; without it the tool is taken as at rest. Uncompensated, a moving
    tool's inertia reads as contact, and a law that feeds F_e back (eq. 13's J^T F_e) pushes along it.
    """
    theta = x[2]
    c, s = math.cos(theta), math.sin(theta)
    fy_s, fz_s, m_s = wrench_sensor
    fy, fz = c * fy_s - s * fz_s, s * fy_s + c * fz_s  # sensor -> world
    m = model.tool_mass_kg
    lever = model.tool_length_m  # flange -> TCP along the tool axis
    back = lever - model.tool_com_m  # TCP -> centre of mass, backwards along the axis
    ay = az = alpha = 0.0
    if tcp_accel is not None:
        # a_c = a_tcp + alpha x r - omega^2 r with r = com - tcp = -back (c, s); omega^2 is dropped
        alpha = tcp_accel[2]
        ay, az = tcp_accel[0] + alpha * back * s, tcp_accel[1] - alpha * back * c
    weight = m * model.gravity_mps2
    contact_y, contact_z = fy + m * ay, fz + weight + m * az
    # about the flange: m_s = M_contact@flange + (com - flange) x (m g - m a_c) - I_t alpha
    com = model.tool_com_m
    m_contact_flange = m_s + com * c * weight + com * m * (c * az - s * ay) + model.tool_inertia_kgm2 * alpha
    # M_contact@tcp = M_contact@flange - (tcp - flange) x F_contact
    m_contact_tcp = m_contact_flange - lever * (c * contact_z - s * contact_y)
    return [-contact_y, -contact_z, -m_contact_tcp]


class ForceFilter:
    """First-order low-pass of F_e with cut-off ``cutoff_hz`` at tick ``dt``, and the force rate
    taken as the backward difference of the filtered signal (what eq. 15's F-dot has to be built
    from on a real sensor; its noise is therefore visible in the logs, not hidden)."""

    def __init__(self, cutoff_hz: float, dt: float) -> None:
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ValueError(f"gains.force_cutoff_hz must be > 0, got {cutoff_hz!r}")
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)
        self.dt = dt

    def update(self, previous: list | None, raw: list) -> tuple[list, list]:
        """(filtered, rate) from the previous filtered value (None on the first tick), as lists."""
        if previous is None:
            return list(raw), [0.0, 0.0, 0.0]
        a, rate = self.alpha, self.alpha / self.dt  # (filtered - previous) / dt = a (raw - previous) / dt
        d0, d1, d2 = raw[0] - previous[0], raw[1] - previous[1], raw[2] - previous[2]
        return ([previous[0] + a * d0, previous[1] + a * d1, previous[2] + a * d2],
                [rate * d0, rate * d1, rate * d2])
