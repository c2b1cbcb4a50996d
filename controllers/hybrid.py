"""Hybrid control (section 2.4): the selection matrix S splits the task axes into a position- and a
force-controlled subspace, switched from all-position to the task's split as contact is made.

The switch (section 3.2.3) divides "the selection matrix transition section into 5 steps
corresponding to the position of the end-effector": S depends on the TCP's position along the
approach axis alone, never on time or force, and is the same rule for every scene. It begins where
the TCP passes the task's ``switch_start_m`` (the contact surface less a margin) and moves S on each
force axis linearly from 1 to 0 with the TCP's advance over ``switch_steps`` x ``switch_step_m``
(5 x 1 mm): continuous within each step, not jumps of 1/5. S only ever moves towards force
control: a TCP that retreats keeps the furthest advance it reached; one that is blocked keeps S
where it is. ``hybrid_pf_abrupt`` is the same law with ``switch_steps = 0``: a transition section
of no length, so S jumps from 1 to its final value in one tick at the same start point (the paper's
unstable case). Switching during the approach is the point (section 2.4): handed abruptly to the
force law, which with F = 0 < F_d accelerates the tool, the end-effector hits the environment hard;
interpolated, the position loop's share keeps the approach slow.
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

from .base import Controller, LawOutput, Ref, computed_torque
from .gains import HybridGains, HybridImpedanceGains
from .model import Dynamics


class Switch(NamedTuple):
    """The selection switch's progress: ``fraction`` of the way from all position (0) to the task's
    split (1); the furthest advance of the TCP along the transition section so far."""

    fraction: float = 0.0


class SwitchAndReference(NamedTuple):
    """Hybrid impedance's memory: the switch, and the force subspace's X_r and its rate (None until
    the switch begins)."""

    switch: Switch = Switch()
    x_r: list | None = None
    xd_r: list | None = None


def switch_fraction(previous: float, x_along: float, start_m: float, ramp_m: float) -> float:
    """The switch's progress after this tick, from the TCP's position ``x_along`` on the approach
    axis: its advance past ``start_m`` over the transition's length ``ramp_m``, within [0, 1] (a
    step at ``start_m`` when ``ramp_m`` is 0), and never less than ``previous``."""
    advance = x_along - start_m
    if advance < 0.0:
        return previous
    return max(previous, 1.0 if advance >= ramp_m else advance / ramp_m)


def selection_diagonal(fraction: float, force_axes) -> list:
    """diag(S): 1 on position axes; on force axes 1 - fraction (1 = position, 0 = force)."""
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
        if task.switch_start_m is None:
            raise ValueError("task.switch_start_m is required by the hybrid laws: where along the approach axis "
                             "the selection switch begins")
        self._kpp, self._kdp = list(gains.kpp), list(gains.kdp)
        self._ramp_m = gains.switch_steps * gains.switch_step_m

    def switched_position_law(self, switch: Switch, d: Dynamics, x_rate, ref: Ref):
        """(switch, diag S, a_T): the switch's progress and eq. 14's position acceleration."""
        task = self.task
        switch = Switch(switch_fraction(switch.fraction, d.x[task.approach_axis], task.switch_start_m, self._ramp_m))
        s = selection_diagonal(switch.fraction, task.force_axes)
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
        switch, s, a_t = self.switched_position_law(memory, d, x_rate, ref)
        c, kv = g.force_compliance, g.kvf
        a_n = [c[i] * (ref.fdd[i] + g.kpf * (ref.f[i] - f_e[i]) + g.kdf * (ref.fd[i] - f_rate[i])) - kv[i] * x_rate[i]
               for i in range(3)]  # eq. 15
        a = [s[i] * a_t[i] + (1.0 - s[i]) * a_n[i] for i in range(3)]
        return LawOutput(computed_torque(d, a, f_e), ref.x, s, switch)


class HybridPFAbrupt(HybridPF):
    """``hybrid_pf`` with the selection matrix switched in one tick: no transition section
    (``switch_steps = 0``)."""

    id = "hybrid_pf_abrupt"
    default_gains = replace(HybridGains(), switch_steps=0)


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
        switch, s, a_t = self.switched_position_law(memory.switch, d, x_rate, ref)
        kp, kd = self._kpp, self._kdp
        if switch.fraction == 0.0:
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
