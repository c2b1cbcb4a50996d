"""Position-control laws in joint space: the baseline PD (eq. 6) and Salisbury's stiffness control
(eq. 7, "implicit" force control: no force feedback, compliance set through Kpx)."""

from __future__ import annotations

from .base import Controller, LawOutput, Ref, matvec, per_axis, solve3, transpose_matvec
from .gains import ImplicitGains, JointPDGains
from .model import Dynamics, ik_lists, kinematics_lists


def desired_joint_state(model, ref: Ref) -> tuple[list, list]:
    """theta_d = IK(X_d) and theta_d-dot = J(theta_d)^-1 Xd-dot (eq. 3)."""
    theta_d = ik_lists(model, ref.x)
    return theta_d, solve3(kinematics_lists(model, theta_d)[1], ref.xd)


class JointPD(Controller):
    """eq. 6: tau = Kp (theta_d - theta) + Kv (theta_d' - theta') + G(theta).

    Inputs: joint angles/rates (rad, rad/s), X_d and its rate. Output: joint torques (N m). The
    position-control baseline: stiff in every direction, it ignores the wrench entirely."""

    id = "joint_pd"

    def __init__(self, model, gains: JointPDGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._kp, self._kv = list(gains.kp), list(gains.kv)

    def law(self, memory, t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        theta_d, theta_d_rate = desired_joint_state(self.model, ref)
        kp, kv, g = self._kp, self._kv, d.G
        tau = [kp_i * (th_d - th) + kv_i * (th_d_rate - th_rate) + g_i
               for kp_i, th_d, th, kv_i, th_d_rate, th_rate, g_i in zip(kp, theta_d, q, kv, theta_d_rate, qd, g)]
        return LawOutput(tau, ref.x, [1.0, 1.0, 1.0])


class Implicit(Controller):
    """eq. 7 (Salisbury): tau = J^T Kpx J (theta_d - theta) + Kv (theta_d' - theta') + G(theta).

    At steady state the TCP behaves as a spring of stiffness Kpx (eqs. 2-5), reduced along the task's
    force axes. No force sensing: the transient force is whatever the dynamics make it (3.2.1)."""

    id = "implicit"

    def __init__(self, model, gains: ImplicitGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._kpx = per_axis(task, gains.kpx_stiff, gains.kpx_compliant)
        self._kv = list(gains.kv)

    def law(self, memory, t, d: Dynamics, q, qd, x_rate, ref: Ref, f_e, f_rate) -> LawOutput:
        theta_d, theta_d_rate = desired_joint_state(self.model, ref)
        dx = matvec(d.J, [th_d - th for th_d, th in zip(theta_d, q)])  # J (theta_d - theta)
        spring = transpose_matvec(d.J, [k * e for k, e in zip(self._kpx, dx)])
        kv, g = self._kv, d.G
        tau = [sp + kv_i * (th_d_rate - th_rate) + g_i
               for sp, kv_i, th_d_rate, th_rate, g_i in zip(spring, kv, theta_d_rate, qd, g)]
        return LawOutput(tau, ref.x, [1.0, 1.0, 1.0])
