"""controllers: every control law of the paper, plant-agnostic (numpy and the arm model only).

``make_controller(id, model, task, dt, gains=None)`` builds a law by its contract id (DESIGN.md);
``CONTROLLERS`` lists them. Each law is pure: ``step(state, Sensed, Reference) -> (Command, state)``.
"""

from __future__ import annotations

from contract.vocabulary import CONTROLLER_IDS

from .base import PEG_TASK, PLATE_TASK, Controller, ControllerState, SingularJacobian, Task
from .gains import HybridGains, HybridImpedanceGains, ImpedanceGains, ImplicitGains, JointPDGains, with_overrides
from .hybrid import HybridImpedance, HybridPF, HybridPFAbrupt
from .impedance import Impedance, ImpedanceInner
from .joint_space import Implicit, JointPD
from .model import ArmModel, with_model_error
from .signals import FAULT_CODES, Command, Reference, Sensed, contact_wrench_from_sensor

_LAWS = {
    JointPD.id: (JointPD, JointPDGains()),
    Implicit.id: (Implicit, ImplicitGains()),
    Impedance.id: (Impedance, ImpedanceGains()),
    ImpedanceInner.id: (ImpedanceInner, ImpedanceGains()),
    HybridPF.id: (HybridPF, HybridPF.default_gains),
    HybridPFAbrupt.id: (HybridPFAbrupt, HybridPFAbrupt.default_gains),
    HybridImpedance.id: (HybridImpedance, HybridImpedance.default_gains),
}
CONTROLLERS = tuple(_LAWS)
if CONTROLLERS != CONTROLLER_IDS:
    raise RuntimeError(f"the registered laws {CONTROLLERS} are not the contract's {CONTROLLER_IDS}")


def default_gains(controller_id: str):
    if controller_id not in _LAWS:
        raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {controller_id!r}")
    return _LAWS[controller_id][1]


def make_controller(controller_id: str, model: ArmModel, task: Task, dt: float, gains: dict | None = None) -> Controller:
    resolved = with_overrides(default_gains(controller_id), gains or {})
    return _LAWS[controller_id][0](model, resolved, task, dt)


__all__ = [
    "CONTROLLERS", "FAULT_CODES", "PEG_TASK", "PLATE_TASK", "ArmModel", "Command", "Controller", "ControllerState",
    "HybridGains", "HybridImpedanceGains", "ImpedanceGains", "ImplicitGains", "JointPDGains",
    "Reference", "Sensed", "SingularJacobian", "Task", "contact_wrench_from_sensor", "default_gains", "make_controller",
    "with_model_error", "with_overrides",
]
