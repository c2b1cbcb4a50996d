"""Hybrid control (section 2.4): the selection matrix S splits the task axes into a position- and a
force-controlled subspace, switched from all-position to the task's split as contact is made.

The switch (section 3.2.3) is divided into ``switch_steps`` levels "corresponding to the position of
the end-effector": it begins when the TCP passes the task's ``switch_start_m`` along the approach
axis (or on contact, |F_e| above the threshold, if that comes first) and climbs one level for every
``switch_step_m`` the TCP advances from there, or every ``switch_step_s`` if the tool is blocked.
Switching during the approach is the point (section 2.4): handed abruptly to the force law, which
with F = 0 < F_d accelerates the tool, the end-effector hits the environment hard; interpolated,
the position loop's share keeps the approach slow. ``hybrid_pf_abrupt`` is the same law with one
level: S jumps in one tick (the paper's unstable case).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .base import Controller, ControllerState, computed_torque
from .gains import HybridGains, HybridImpedanceGains
from .model import Dynamics
from .signals import Reference


def switch_progress(state: ControllerState, t: float, x: np.ndarray, f_e: np.ndarray, task,
                    gains: HybridGains) -> tuple[int, tuple[float, float] | None]:
    """(level, origin): the switch's level in 0..switch_steps and (t, TCP position along the
    approach axis) when it began."""
    axis, origin = task.approach_axis, state.switch_origin
    if origin is None:
        reached = task.switch_start_m is not None and x[axis] >= task.switch_start_m
        if not reached and math.hypot(f_e[0], f_e[1]) <= gains.contact_threshold_n:
            return 0, None
        origin = (t, x[axis])
    by_position = int((x[axis] - origin[1]) / gains.switch_step_m)
    by_time = int((t - origin[0]) / gains.switch_step_s)
    level = 1 + max(by_position, by_time, state.switch_level - 1)
    return min(gains.switch_steps, level), origin


def selection_diagonal(level: int, steps: int, force_axes) -> np.ndarray:
    """diag(S): 1 on position axes; on force axes 1 - level/steps (1 = position, 0 = force)."""
    fraction = level / steps
    return np.array([1.0 - fraction if f else 1.0 for f in force_axes])


def position_acceleration(ref: Reference, x, x_rate, kp, kd) -> np.ndarray:
    """eq. 14: a_T = Xd'' + Kpp (Xd - X) + Kdp (Xd' - X')."""
    return ref.xdd + kp * (ref.x - x) + kd * (ref.xd - x_rate)


class _Hybrid(Controller):
    def __init__(self, model, gains: HybridGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._kpp, self._kdp = np.asarray(gains.kpp), np.asarray(gains.kdp)


class HybridPF(_Hybrid):
    """eqs. 13-15, hybrid position/force control:

        tau = M J^-1 (a - J' theta') + V + G + J^T F_e,   a = S a_T + (I - S) a_N
        a_T = Xd'' + Kpp (Xd - X) + Kdp (Xd' - X')                                  (eq. 14)
        a_N = C (Fd'' + Kpf (Fd - F) + Kdf (Fd' - F')) - Kvf X'                     (eq. 15)

    F and F' are the filtered F_e and its backward difference: on a noisy sensor F' is noisy, which
    is the paper's objection to this law. C (m/N, rad/(N m)) is the assumed contact compliance that
    turns eq. 15's force dynamics into an acceleration; Kvf X' is active damping (see ``HybridGains``). Inputs: q, q', the sensor reading, X_d, F_d
    and their rates. Outputs: torques (N m) and diag(S)."""

    id = "hybrid_pf"
    default_gains = HybridGains()

    def law(self, state: ControllerState, t, d: Dynamics, q, qd, ref: Reference, f_e, f_rate):
        g = self.gains
        level, origin = switch_progress(state, t, d.x, f_e, self.task, g)
        s = selection_diagonal(level, g.switch_steps, self.task.force_axes)
        x_rate = d.J @ qd
        a_t = position_acceleration(ref, d.x, x_rate, self._kpp, self._kdp)
        a_n = np.asarray(g.force_compliance) * (ref.fdd + g.kpf * (ref.f - f_e) + g.kdf * (ref.fd - f_rate)) - g.kvf * x_rate
        a = s * a_t + (1.0 - s) * a_n
        state = ControllerState(state.f_filtered, None, None, level, origin, state.tau)
        return computed_torque(d, a, f_e), ref.x, s, state


class HybridPFAbrupt(HybridPF):
    """``hybrid_pf`` with the selection matrix switched in one tick."""

    id = "hybrid_pf_abrupt"
    default_gains = replace(HybridGains(), switch_steps=1)


class HybridImpedance(_Hybrid):
    """Hybrid impedance control (section 2.4): PD computed torque (eq. 14) in the position
    subspace; in the force subspace, impedance with the inner position loop (eqs. 11-12) driven by
    the force error with no stiffness term,

        Md (Xd'' - Xr'') + Bd (Xd' - Xr') = F_e - F_d,   a_F = Xr'' + Kp (Xr - X) + Kd_i (Xr' - X'),

    so the force settles at F_d without any force derivative. X_r starts at the tool's pose when
    the switch begins. Outputs: torques (N m), X_r (= X_d on position axes), diag(S)."""

    id = "hybrid_impedance"
    default_gains = HybridImpedanceGains()

    def law(self, state: ControllerState, t, d: Dynamics, q, qd, ref: Reference, f_e, f_rate):
        g = self.gains
        level, origin = switch_progress(state, t, d.x, f_e, self.task, g)
        s = selection_diagonal(level, g.switch_steps, self.task.force_axes)
        x_rate = d.J @ qd
        a = position_acceleration(ref, d.x, x_rate, self._kpp, self._kdp)
        if level == 0:
            return computed_torque(d, a, f_e), ref.x, s, state
        x_r = d.x if state.x_r is None else state.x_r
        xd_r = x_rate if state.xd_r is None else state.xd_r
        xdd_r = ref.xdd + (np.asarray(g.bd_force) * (ref.xd - xd_r) - (f_e - ref.f)) / np.asarray(g.md_force)
        xd_r = xd_r + xdd_r * self.dt
        x_r = x_r + xd_r * self.dt
        a_f = xdd_r + self._kpp * (x_r - d.x) + self._kdp * (xd_r - x_rate)
        a = s * a + (1.0 - s) * a_f
        state = ControllerState(state.f_filtered, x_r, xd_r, level, origin, state.tau)
        x_logged = np.where(s < 1.0, x_r, ref.x)
        return computed_torque(d, a, f_e), x_logged, s, state
