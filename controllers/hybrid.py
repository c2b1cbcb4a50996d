"""Hybrid control (section 2.4): the selection matrix S splits the task axes into a position- and a
force-controlled subspace, switched from all-position to the task's split as contact is made.

The switch (section 3.2.3) divides "the selection matrix transition section into 5 steps
corresponding to the position of the end-effector": S depends on the pose alone, never on time or
force, and is the same rule for every scene. The position it follows is the tool's leading point:
the point of the task's ``tool_outline`` furthest along the approach axis at the current pose (the
peg's tip, a tilted plate's leading corner), so that the transition ends where that point meets
the contact surface, whatever the tilt. It begins where the leading point passes the task's
``switch_start_m`` (the contact surface less a margin) and moves S on each force axis linearly from
1 to 0 with the point's advance over ``switch_steps`` x ``switch_step_m`` (5 x 1 mm): continuous
within each step, not jumps of 1/5. S only ever moves towards force control: a tool that retreats
keeps the furthest advance it reached; one that is blocked keeps S where it is.
``hybrid_pf_abrupt`` is the same law with no transition section: S jumps from 1 to its final value
in one tick at the same start point (the paper's unstable case). Switching during the approach is
the point (section 2.4): handed abruptly to the force law, which with F = 0 < F_d accelerates the
tool, the end-effector hits the environment hard; interpolated, the position loop's share keeps the
approach slow.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .base import Controller, LawOutput, Ref, computed_torque
from .gains import HybridImpedanceGains, HybridPFAbruptGains, HybridPFGains
from .impedance import NewReference, impedance_matrices, inner_loop_acceleration, new_reference
from .model import Dynamics


class Switch(NamedTuple):
    """The selection switch's progress: ``fraction`` of the way from all position (0) to the task's
    split (1); the furthest advance of the leading point along the transition section so far."""

    fraction: float = 0.0


class SwitchAndReference(NamedTuple):
    """Hybrid impedance's memory: the switch, and eq. 11's X_r with its rate (None before the first
    tick)."""

    switch: Switch = Switch()
    reference: NewReference | None = None


def leading_coordinate(x: list, outline, axis: int) -> float:
    """Where along the approach ``axis`` the tool's leading point is at pose ``x`` = (y, z, theta):
    the furthest, towards +, of the ``outline`` discs (along, across, radius in the TCP frame; the
    tool axis points along theta). On the rotation axis, theta itself."""
    if axis == 2:
        return x[2]
    c, s = math.cos(x[2]), math.sin(x[2])
    if axis == 0:
        return x[0] + max(along * c - across * s + radius for along, across, radius in outline)
    return x[1] + max(along * s + across * c + radius for along, across, radius in outline)


def switch_fraction(previous: float, x_along: float, start_m: float, ramp_m: float) -> float:
    """The switch's progress after this tick, from the leading point's position ``x_along`` on the
    approach axis: its advance past ``start_m`` over the transition's length ``ramp_m``, within
    [0, 1] (a step at ``start_m`` when ``ramp_m`` is 0), and never less than ``previous``."""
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
    return [(1.0 - s_i) * f for s_i, f in zip(s, f_e)]


def position_acceleration(ref: Ref, x, x_rate, kp, kd) -> list:
    """eq. 14: a_T = Xd'' + Kpp (Xd - X) + Kdp (Xd' - X')."""
    return [xdd_d + kp_i * (x_d - x_i) + kd_i * (xd_d - xd_i)
            for xdd_d, kp_i, x_d, x_i, kd_i, xd_d, xd_i in zip(ref.xdd, kp, ref.x, x, kd, ref.xd, x_rate)]


class _Hybrid(Controller):
    def __init__(self, model, gains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        if task.switch_start_m is None:
            raise ValueError("task.switch_start_m is required by the hybrid laws: where along the approach axis "
                             "the selection switch begins")
        self._kpp, self._kdp = list(gains.kpp), list(gains.kdp)
        self._ramp_m = self.transition_m(gains)

    @staticmethod
    def transition_m(gains) -> float:
        """The transition section's length along the approach axis (m)."""
        return gains.switch_steps * gains.switch_step_m

    def switched_position_law(self, switch: Switch, d: Dynamics, x_rate, ref: Ref):
        """(switch, diag S, a_T): the switch's progress and eq. 14's position acceleration."""
        task = self.task
        leading = leading_coordinate(d.x, task.tool_outline, task.approach_axis)
        switch = Switch(switch_fraction(switch.fraction, leading, task.switch_start_m, self._ramp_m))
        s = selection_diagonal(switch.fraction, task.force_axes)
        return switch, s, position_acceleration(ref, d.x, x_rate, self._kpp, self._kdp)


class HybridPF(_Hybrid):
    """eqs. 13-15, hybrid position/force control:

        tau = M J^-1 (a - J' theta') + V + G + J^T F_e,   a = S a_T + (I - S) a_N
        a_T = Xd'' + Kpp (Xd - X) + Kdp (Xd' - X')                                  (eq. 14)
        a_N = C (Fd'' + Kpf (Fd - F) + Kdf (Fd' - F')) - Kvf X'                     (eq. 15)

    F and F' are the filtered F_e and its backward difference: on a noisy sensor F' is noisy, which
    is the paper's objection to this law. C (m/N, rad/(N m)) is the assumed contact compliance that
    turns eq. 15's force dynamics into an acceleration; Kvf X' is active damping (see
    ``HybridPFAbruptGains``). F_e has the tool's inertia removed (``contact_wrench_from_sensor``):
    uncompensated, it closes a positive loop through J^T F_e that ran the arm away in free space.
    Inputs: q, q', the sensor reading, X_d, F_d and their rates. Outputs: torques (N m) and diag(S)."""

    id = "hybrid_pf"
    default_gains = HybridPFGains()

    def initial_memory(self) -> Switch:
        return Switch()

    def law(self, memory: Switch, t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        g = self.gains
        switch, s, a_t = self.switched_position_law(memory, d, x_rate, ref)
        kpf, kdf = g.kpf, g.kdf
        a_n = [c * (fdd_d + kpf * (f_d - f) + kdf * (fd_d - fd)) - kv * xd
               for c, fdd_d, f_d, f, fd_d, fd, kv, xd in zip(g.force_compliance, ref.fdd, ref.f, f_e, ref.fd, f_rate,
                                                             g.kvf, x_rate)]  # eq. 15
        a = [s_i * a_t_i + (1.0 - s_i) * a_n_i for s_i, a_t_i, a_n_i in zip(s, a_t, a_n)]
        return LawOutput(computed_torque(d, a, f_e), ref.x, s, switch)


class HybridPFAbrupt(HybridPF):
    """``hybrid_pf`` with the selection matrix switched in one tick: a transition section of no
    length, so its gains have no switch steps."""

    id = "hybrid_pf_abrupt"
    default_gains = HybridPFAbruptGains()

    @staticmethod
    def transition_m(gains) -> float:
        return 0.0


class HybridImpedance(_Hybrid):
    """Hybrid impedance control, as section 2.4 chooses it: "impedance control with inner position
    control loop is chosen as the force controller and PD-type computed torque controller is chosen
    as the position controller", combined through S as in eq. 13:

        tau = M J^-1 (a - J' theta') + V + G + J^T (I - S) F_e,   a = S a_T + (I - S) a_F
        a_T = Xd'' + Kpp (Xd - X) + Kdp (Xd' - X')                                      (eq. 14)
        Md (Xd'' - Xr'') + Bd (Xd' - Xr') + Kd (Xd - Xr) = F_e                           (eq. 11)
        a_F = Xr'' + Kp (Xr - X) + Kd_i (Xr' - X')                                       (eq. 12)

    Eqs. 11-12 are impedance_inner's, by the same functions (``new_reference``,
    ``inner_loop_acceleration``) and the same gains: Md, the compliant Kd (on every axis; only the
    force axes' share is used), Bd critical, the inner loop's Kp, Kd_i. X_r is integrated from
    X_d at the first tick, so in free space it stays on X_d ("in absence of contact, the new
    reference trajectory is same as the original desired trajectory", 3.2.2) and the two
    subspaces' laws agree there: the switch then changes nothing until contact.

    F_d does not enter. Eq. 11's right-hand side is F_e, and the paper gives hybrid impedance no
    equation of its own; it finds its results "similar to that of experiments using impedance
    control" (3.2.3) and sets its contact-stability experiment beside impedance control's (3.3).
    So the force along a force axis is set as impedance control sets it, by where X_d is placed:
    it settles at Kd (X_d - X_surface), which the scenes provide (the peg's X_d follows the bore
    with F_d = 0; the plate's X_d runs ``press_mm`` past the wall). Driving eq. 11 by F_e - F_d
    instead would count the push twice on the plate (F_d + Kd (X_d - X_wall)). The contact wrench
    is compensated in the force subspace only (``force_subspace``; eqs. 12 and 13 write J^T F_e in
    full, for a law in one subspace). Outputs: torques (N m), X_r where S < 1 (X_d on the
    position axes), diag(S)."""

    id = "hybrid_impedance"
    default_gains = HybridImpedanceGains()

    def __init__(self, model, gains: HybridImpedanceGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._md, self._bd, self._kd = impedance_matrices(gains.md, gains.kd_compliant)
        self._inner_kp, self._inner_kd = list(gains.inner_kp), list(gains.inner_kd)

    def initial_memory(self) -> SwitchAndReference:
        return SwitchAndReference()

    def law(self, memory: SwitchAndReference, t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        switch, s, a_t = self.switched_position_law(memory.switch, d, x_rate, ref)
        r, xdd_r = new_reference(memory.reference, ref, f_e, self._md, self._bd, self._kd, self.dt)  # eq. 11
        a_f = inner_loop_acceleration(r, xdd_r, d.x, x_rate, self._inner_kp, self._inner_kd)  # eq. 12
        a = [s_i * a_t_i + (1.0 - s_i) * a_f_i for s_i, a_t_i, a_f_i in zip(s, a_t, a_f)]
        x_logged = [x_r if s_i < 1.0 else x_d for s_i, x_r, x_d in zip(s, r.x_r, ref.x)]
        return LawOutput(computed_torque(d, a, force_subspace(s, f_e)), x_logged, s, SwitchAndReference(switch, r))
