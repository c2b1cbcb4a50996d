"""Impedance control (section 2.3): the model-based law of eq. 10 and the position-based form of
eqs. 11-12, which integrates the target impedance into a new reference X_r and tracks it with an
inner position loop so that joint friction is fought by feedback instead of by the model."""

from __future__ import annotations

from typing import NamedTuple

from .base import Controller, LawOutput, Ref, computed_torque, per_axis
from .gains import ImpedanceGains, ImpedanceInnerGains, critical
from .model import Dynamics


def target_acceleration(ref: Ref, x, xd, f_e, md, bd, kd) -> list:
    """The acceleration that realises eq. 8, Md (Xd'' - X'') + Bd (Xd' - X') + Kd (Xd - X) = F_e,
    solved for X'' (per axis: the impedance matrices are diagonal)."""
    return [xdd_d + (bd_i * (xd_d - xd_i) + kd_i * (x_d - x_i) - f) / md_i
            for xdd_d, bd_i, xd_d, xd_i, kd_i, x_d, x_i, f, md_i in zip(ref.xdd, bd, ref.xd, xd, kd, ref.x, x, f_e, md)]


def impedance_matrices(md, kd) -> tuple[list, list, list]:
    """(Md, Bd, Kd) of a diagonal target impedance as lists, Bd critical: 2 sqrt(Kd Md)."""
    return list(md), list(critical(tuple(kd), tuple(md))), list(kd)


class NewReference(NamedTuple):
    """The reference a law integrates (eq. 11): X_r and its rate, plain lists."""

    x_r: list
    xd_r: list


def new_reference(previous: "NewReference | None", ref: Ref, f_e, md, bd, kd, dt: float) -> tuple[NewReference, list]:
    """eq. 11, Md (Xd'' - Xr'') + Bd (Xd' - Xr') + Kd (Xd - Xr) = F_e, over one tick: (X_r and X_r'
    after it, X_r''), by semi-implicit Euler from ``previous`` (X_d and its rate before the first
    tick: in free space X_r stays on X_d)."""
    x_r, xd_r = (ref.x, ref.xd) if previous is None else previous
    xdd_r = target_acceleration(ref, x_r, xd_r, f_e, md, bd, kd)
    xd_r = [v + a * dt for v, a in zip(xd_r, xdd_r)]
    return NewReference([p + v * dt for p, v in zip(x_r, xd_r)], xd_r), xdd_r


def inner_loop_acceleration(r: NewReference, xdd_r: list, x, x_rate, kp, kd) -> list:
    """eq. 12's bracket: Xr'' + Kp (Xr - X) + Kd_i (Xr' - X'), X_r'' fed forward (see
    ``ImpedanceInner``)."""
    return [xdd_r_i + kp_i * (x_r - x_i) + kd_i * (xd_r - xd_i)
            for xdd_r_i, kp_i, x_r, x_i, kd_i, xd_r, xd_i in zip(xdd_r, kp, r.x_r, x, kd, r.xd_r, x_rate)]


class _ImpedanceLaw(Controller):
    def __init__(self, model, gains: ImpedanceGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._md, self._bd, self._kd = impedance_matrices(gains.md, per_axis(task, gains.kd_stiff, gains.kd_compliant))


class Impedance(_ImpedanceLaw):
    """eq. 10, model-based impedance control:

        tau = M J^-1 [Xd'' + Md^-1 (Bd (Xd' - X') + Kd (Xd - X) - F_e) - J' theta'] + V + G + J^T F_e

    Eq. 10 as printed omits ``- F_e`` inside the bracket; without it F_e cancels out and eq. 8 is
    not realised (the law becomes computed-torque position control), so the term is restored here
    as the derivation from eqs. 1, 8 and 9 gives it. Inputs: q, q' (rad, rad/s), F_e (filtered, N,
    N m), X_d and rates. Output: torques (N m). Joint friction is not in the model, so it acts as an
    unmodelled force: the realised stiffness is off by it (the paper's reason for eqs. 11-12)."""

    id = "impedance"

    def law(self, memory, t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        a = target_acceleration(ref, d.x, x_rate, f_e, self._md, self._bd, self._kd)
        return LawOutput(computed_torque(d, a, f_e), ref.x, [1.0, 1.0, 1.0])


class ImpedanceInner(_ImpedanceLaw):
    """eqs. 11-12, impedance through a new reference and an inner position loop:

        eq. 11:  Md (Xd'' - Xr'') + Bd (Xd' - Xr') + Kd (Xd - Xr) = F_e      -> integrated for X_r
        eq. 12:  tau = M J^-1 [Xr'' + Kp (Xr - X) + Kd_i (Xr' - X') - J' theta'] + V + G + J^T F_e

    X_r is integrated with semi-implicit Euler at the control period (``new_reference``). Eq. 12 as
    printed has no Xr'' term; it is added as feed-forward (X_r'' is known exactly from eq. 11), which
    makes the inner error obey e'' + Kd_i e' + Kp e = 0. Logged: X_r, the paper's "new reference
    trajectory"."""

    id = "impedance_inner"

    def __init__(self, model, gains: ImpedanceInnerGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._inner_kp, self._inner_kd = list(gains.inner_kp), list(gains.inner_kd)

    def law(self, memory: "NewReference | None", t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        r, xdd_r = new_reference(memory, ref, f_e, self._md, self._bd, self._kd, self.dt)  # eq. 11
        a = inner_loop_acceleration(r, xdd_r, d.x, x_rate, self._inner_kp, self._inner_kd)  # eq. 12
        return LawOutput(computed_torque(d, a, f_e), r.x_r, [1.0, 1.0, 1.0], r)
