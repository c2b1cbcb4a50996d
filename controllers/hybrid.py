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
from typing import NamedTuple

from .base import Controller, LawOutput, Ref, computed_torque
from .gains import HybridGains, HybridImpedanceGains
from .model import Dynamics


class Switch(NamedTuple):
    """The selection switch's progress: ``level`` in 0 (all position) .. switch_steps (fully
    switched), and ``origin``, (t, TCP along the approach axis) when it began (None: not yet)."""

    level: int = 0
    origin: tuple[float, float] | None = None


class SwitchAndReference(NamedTuple):
    """Hybrid impedance's memory: the switch, and the force subspace's X_r and its rate (None until
    the switch begins)."""

    switch: Switch = Switch()
    x_r: list | None = None
    xd_r: list | None = None


def switch_progress(switch: Switch, t: float, x: list, f_e: list, task, gains: HybridGains) -> Switch:
    """The switch after this tick (see the module docstring)."""
    axis, origin = task.approach_axis, switch.origin
    if origin is None:
        reached = task.switch_start_m is not None and x[axis] >= task.switch_start_m
        if not reached and math.hypot(f_e[0], f_e[1]) <= gains.contact_threshold_n:
            return Switch()
        origin = (t, x[axis])
    by_position = int((x[axis] - origin[1]) / gains.switch_step_m)
    by_time = int((t - origin[0]) / gains.switch_step_s)
    level = 1 + max(by_position, by_time, switch.level - 1)
    return Switch(min(gains.switch_steps, level), origin)


def selection_diagonal(level: int, steps: int, force_axes) -> list:
    """diag(S): 1 on position axes; on force axes 1 - level/steps (1 = position, 0 = force)."""
    fraction = level / steps
    return [1.0 - fraction if f else 1.0 for f in force_axes]


def force_subspace(s: list, f_e: list) -> list:
    """(I - S) F_e: the share of the contact wrench that hybrid impedance compensates (J^T F_e).
    Along a position-controlled axis the contact force is left to the position loop: compensated
    there too, the measured (lagged) wall friction on the plate's Z axis fed back as a push of its
    own and became a ~10 Hz limit cycle of 0.12 mm RMS at every tilt; with (I - S) F_e, 0.0 mm.
    eq. 15 keeps the full J^T F_e: it has no integral action, and there the uncompensated friction's
    coupling through M_x left 8.4 instead of 10 N on the wall (tests/test_controllers.py)."""
    return [(1.0 - s[i]) * f_e[i] for i in range(3)]


def position_acceleration(ref: Ref, x, x_rate, kp, kd) -> list:
    """eq. 14: a_T = Xd'' + Kpp (Xd - X) + Kdp (Xd' - X')."""
    return [ref.xdd[i] + kp[i] * (ref.x[i] - x[i]) + kd[i] * (ref.xd[i] - x_rate[i]) for i in range(3)]


class _Hybrid(Controller):
    def __init__(self, model, gains: HybridGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._kpp, self._kdp = list(gains.kpp), list(gains.kdp)

    def switched_position_law(self, switch: Switch, t: float, d: Dynamics, x_rate, ref: Ref, f_e):
        """(switch, diag S, a_T): the switch's progress and eq. 14's position acceleration."""
        switch = switch_progress(switch, t, d.x, f_e, self.task, self.gains)
        s = selection_diagonal(switch.level, self.gains.switch_steps, self.task.force_axes)
        return switch, s, position_acceleration(ref, d.x, x_rate, self._kpp, self._kdp)


class HybridPF(_Hybrid):
    """eqs. 13-15, hybrid position/force control:

        tau = M J^-1 (a - J' theta') + V + G + J^T F_e,   a = S a_T + (I - S) a_N
        a_T = Xd'' + Kpp (Xd - X) + Kdp (Xd' - X')                                  (eq. 14)
        a_N = C (Fd'' + Kpf (Fd - F) + Kdf (Fd' - F')) - Kvf X'                     (eq. 15)

    F and F' are the filtered F_e and its backward difference: on a noisy sensor F' is noisy, which
    is the paper's objection to this law. C (m/N, rad/(N m)) is the assumed contact compliance that
    turns eq. 15's force dynamics into an acceleration; Kvf X' is active damping (see ``HybridGains``).
    F_e has the tool's inertia removed (``contact_wrench_from_sensor``): uncompensated, it closes a
    positive loop through J^T F_e that ran the arm away in free space. Inputs: q, q', the sensor
    reading, X_d, F_d and their rates. Outputs: torques (N m) and diag(S)."""

    id = "hybrid_pf"
    default_gains = HybridGains()

    def initial_memory(self) -> Switch:
        return Switch()

    def law(self, memory: Switch, t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        g = self.gains
        switch, s, a_t = self.switched_position_law(memory, t, d, x_rate, ref, f_e)
        c, kv = g.force_compliance, g.kvf
        a_n = [c[i] * (ref.fdd[i] + g.kpf * (ref.f[i] - f_e[i]) + g.kdf * (ref.fd[i] - f_rate[i])) - kv[i] * x_rate[i]
               for i in range(3)]  # eq. 15
        a = [s[i] * a_t[i] + (1.0 - s[i]) * a_n[i] for i in range(3)]
        return LawOutput(computed_torque(d, a, f_e), ref.x, s, switch)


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
    the switch begins; F_e is compensated in the force subspace only (``force_subspace``; the paper
    does not print this law's torque). Outputs: torques (N m), X_r (= X_d on position axes), diag(S)."""

    id = "hybrid_impedance"
    default_gains = HybridImpedanceGains()

    def initial_memory(self) -> SwitchAndReference:
        return SwitchAndReference()

    def law(self, memory: SwitchAndReference, t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        g = self.gains
        switch, s, a_t = self.switched_position_law(memory.switch, t, d, x_rate, ref, f_e)
        kp, kd = self._kpp, self._kdp
        if switch.level == 0:
            return LawOutput(computed_torque(d, a_t, force_subspace(s, f_e)), ref.x, s, memory._replace(switch=switch))
        x_r = d.x if memory.x_r is None else memory.x_r  # X_r starts at the tool's pose
        xd_r = x_rate if memory.xd_r is None else memory.xd_r
        md, bd, dt = g.md_force, g.bd_force, self.dt
        xdd_r = [ref.xdd[i] + (bd[i] * (ref.xd[i] - xd_r[i]) - (f_e[i] - ref.f[i])) / md[i] for i in range(3)]
        xd_r = [xd_r[i] + xdd_r[i] * dt for i in range(3)]
        x_r = [x_r[i] + xd_r[i] * dt for i in range(3)]
        a = [s[i] * a_t[i] + (1.0 - s[i]) * (xdd_r[i] + kp[i] * (x_r[i] - d.x[i]) + kd[i] * (xd_r[i] - x_rate[i]))
             for i in range(3)]
        x_logged = [x_r[i] if s[i] < 1.0 else ref.x[i] for i in range(3)]
        return LawOutput(computed_torque(d, a, force_subspace(s, f_e)), x_logged, s, SwitchAndReference(switch, x_r, xd_r))
