"""Position-control laws in joint space: the baseline PD (eq. 6) and Salisbury's stiffness control
(eq. 7, "implicit" force control: no force feedback, compliance set through Kpx)."""

from __future__ import annotations

import numpy as np

from .base import Controller, ControllerState, solve3
from .gains import ImplicitGains, JointPDGains
from .model import Dynamics, ik, jacobian
from .signals import Reference


def desired_joint_state(model, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
    """theta_d = IK(X_d) and theta_d-dot = J(theta_d)^-1 Xd-dot (eq. 3)."""
    theta_d = ik(model, ref.x)
    return theta_d, solve3(jacobian(model, theta_d), ref.xd)


class JointPD(Controller):
    """eq. 6: tau = Kp (theta_d - theta) + Kv (theta_d' - theta') + G(theta).

    Inputs: joint angles/rates (rad, rad/s), X_d and its rate. Output: joint torques (N m). The
    position-control baseline: stiff in every direction, it ignores the wrench entirely."""

    id = "joint_pd"

    def __init__(self, model, gains: JointPDGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._kp, self._kv = np.asarray(gains.kp), np.asarray(gains.kv)

    def law(self, state: ControllerState, t, d: Dynamics, q, qd, ref: Reference, f_e, f_rate):
        theta_d, theta_d_rate = desired_joint_state(self.model, ref)
        tau = self._kp * (theta_d - q) + self._kv * (theta_d_rate - qd) + d.G
        return tau, ref.x, np.ones(3), state


class Implicit(Controller):
    """eq. 7 (Salisbury): tau = J^T Kpx J (theta_d - theta) + Kv (theta_d' - theta') + G(theta).

    At steady state the TCP behaves as a spring of stiffness Kpx (eqs. 2-5), reduced along the task's
    force axes. No force sensing: the transient force is whatever the dynamics make it (3.2.1)."""

    id = "implicit"

    def __init__(self, model, gains: ImplicitGains, task, dt) -> None:
        super().__init__(model, gains, task, dt)
        self._kpx = np.array([c if f else s for s, c, f in zip(gains.kpx_stiff, gains.kpx_compliant, task.force_axes)])
        self._kv = np.asarray(gains.kv)

    def law(self, state: ControllerState, t, d: Dynamics, q, qd, ref: Reference, f_e, f_rate):
        theta_d, theta_d_rate = desired_joint_state(self.model, ref)
        tau = d.J.T @ (self._kpx * (d.J @ (theta_d - q))) + self._kv * (theta_d_rate - qd) + d.G
        return tau, ref.x, np.ones(3), state
