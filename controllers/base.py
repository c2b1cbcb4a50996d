"""The controller interface and the tick pipeline every law shares.

A controller is built from the believed arm model, its gains, the task's axes and the control
period; all of that is fixed. Each tick is a pure function

    (state, Sensed, Reference) -> (Command, new state)

where ``state`` is a small frozen ``ControllerState``: what the pipeline carries (the filtered
force, the last torque, the last J q') and ``memory``, the law's own state, of a type each law
defines (an integrated reference, a switch's progress; None for a law that keeps none). Nothing is
stored on the controller between ticks, so a trial can be replayed, checkpointed or run on another
machine from its state alone.

The pipeline: reject non-finite inputs and clip wrench readings to the sensor's range (flagged),
convert the reading to F_e, low-pass it (for the laws that read it), evaluate the law, saturate the torques at the actuators'
limits (flagged). A law implements ``law(memory, ...) -> LawOutput`` and, if it keeps state,
``initial_memory()``; it is registered once in ``controllers/__init__.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .gains import force_cutoff_hz
from .model import ArmModel, Dynamics, dynamics_lists
from .signals import Command, ForceFilter, Reference, Sensed, contact_wrench_from_sensor

AXES = ("y", "z", "theta")


@dataclass(frozen=True)
class Task:
    """The task's directions, in world axes (y, z, theta).

    ``force_axes``: the directions that are force-controlled once in contact (S = 0 there); the
    others stay position-controlled. Stiffness and impedance laws are compliant along them.
    ``approach_axis``: the direction (towards +) the tool moves in to make contact;
    ``switch_start_m``: where along it the hybrid laws begin switching S (the contact surface less
    a margin, which a real cell knows from its fixture; None: no switch, which the hybrid laws
    refuse).
    ``tool_outline``: the tool's end as discs (along the tool axis from the TCP, across it towards
    +theta, radius; m): the vertices of its convex outline with radius 0, its rounded corners with
    theirs. The hybrid laws' switch follows the point of it furthest along the approach axis (a
    tilted plate's leading corner). Default: the TCP alone.
    ``sensor_range``: the wrist sensor's range per axis (N, N, N m), or None.
    """

    force_axes: tuple[bool, bool, bool]
    approach_axis: int = 0
    switch_start_m: float | None = None
    tool_outline: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
    sensor_range: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if len(self.force_axes) != 3 or not any(self.force_axes) or all(self.force_axes):
            raise ValueError(f"task.force_axes must mark 1 or 2 of (y, z, theta), got {self.force_axes!r}")
        if self.approach_axis not in (0, 1, 2):
            raise ValueError(f"task.approach_axis must be 0, 1 or 2, got {self.approach_axis!r}")
        outline = tuple(tuple(float(v) for v in disc) for disc in self.tool_outline)
        if not outline or any(len(disc) != 3 or not all(map(math.isfinite, disc)) or disc[2] < 0 for disc in outline):
            raise ValueError(f"task.tool_outline must be discs (along, across, radius >= 0) in m, got {self.tool_outline!r}")
        object.__setattr__(self, "tool_outline", outline)

    @property
    def contact_selection(self) -> np.ndarray:
        """S once in contact: 1 = position-controlled, 0 = force-controlled."""
        return np.array([0.0 if f else 1.0 for f in self.force_axes])


PEG_TASK = Task(force_axes=(False, True, False))  # section 3.2: Y position, Z force
PLATE_TASK = Task(force_axes=(True, False, True))  # section 3.3: Z position, Y and theta force


class ControllerState(NamedTuple):
    """What the pipeline carries from one tick to the next, vectors as plain lists of floats, and
    the law's own ``memory`` (its type is the law's). A NamedTuple, like the tick's other records
    (``signals.py``)."""

    f_filtered: list | None = None
    tau: list | None = None
    x_rate: list | None = None  # J q' at the previous tick, for the tool-inertia estimate
    memory: Any = None


class LawOutput(NamedTuple):
    """One tick of a law: torques before saturation (N m), the reference it tracks (X_r, or X_d),
    the diagonal of S over (y, z, theta), and its memory for the next tick. Plain lists."""

    tau: list
    x_reference: list
    selection: list
    memory: Any = None


class Ref(NamedTuple):
    """A Reference as plain lists, for the law's arithmetic."""

    x: list
    xd: list
    xdd: list
    f: list
    fd: list
    fdd: list


# --- 3-vector arithmetic on floats: numpy's per-call overhead would cost more than the maths. Per
# axis, the laws zip their vectors (a third faster than indexing them over range(3)).


def matvec(m: list, v: list) -> list:
    return [m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2]]


def transpose_matvec(m: list, v: list) -> list:
    return [m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2]]


class SingularJacobian(ArithmeticError):
    """J(q) cannot be inverted at this pose (the arm at or near a singularity)."""


def solve3(a: list, b: list) -> list:
    """x with a x = b for a 3x3 ``a`` (Cramer's rule); ``a`` is always a Jacobian here. Raises
    ``SingularJacobian`` when its determinant vanishes."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    b0, b1, b2 = b
    c0 = a11 * a22 - a12 * a21
    c1 = a12 * a20 - a10 * a22
    c2 = a10 * a21 - a11 * a20
    det = a00 * c0 + a01 * c1 + a02 * c2
    if abs(det) < 1e-12:
        raise SingularJacobian(f"det J = {det:.3g}")
    return [(b0 * c0 + a01 * (a12 * b2 - b1 * a22) + a02 * (b1 * a21 - a11 * b2)) / det,
            (a00 * (b1 * a22 - a12 * b2) + b0 * c1 + a02 * (a10 * b2 - b1 * a20)) / det,
            (a00 * (a11 * b2 - b1 * a21) + a01 * (b1 * a20 - a10 * b2) + b0 * c2) / det]


def computed_torque(d: Dynamics, a: list, f_e: list) -> list:
    """tau = M J^-1 (a - Jdot qd) + V qd + G + J^T F_e: the form shared by eqs. 10, 12 and 13,
    which makes the TCP accelerate by ``a`` whatever the contact wrench ``f_e`` (if the model is
    right). Hybrid laws pass only the force subspace's share of F_e (see ``hybrid.py``)."""
    jdq = d.jdot_qd
    m_x = matvec(d.M, solve3(d.J, [a[0] - jdq[0], a[1] - jdq[1], a[2] - jdq[2]]))
    return [m + h + g + f for m, h, g, f in zip(m_x, d.h, d.G, transpose_matvec(d.J, f_e))]


def per_axis(task: Task, stiff, compliant) -> list:
    """The compliant value on the task's force axes, the stiff one elsewhere."""
    return [float(c if f else s) for s, c, f in zip(stiff, compliant, task.force_axes)]


class Controller:
    """Base of every law. Subclasses set ``id`` and implement ``law``."""

    id = ""

    def __init__(self, model: ArmModel, gains, task: Task, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"controller dt must be > 0, got {dt!r}")
        self.model, self.gains, self.task, self.dt = model, gains, task, dt
        # a law that reads no force has no filter gain: its F_e is the reading's, unfiltered
        cutoff_hz = force_cutoff_hz(gains)
        self.force_filter = None if cutoff_hz is None else ForceFilter(cutoff_hz, dt)
        self._tau_max = list(model.tau_max_nm)
        self._range = None if task.sensor_range is None else list(task.sensor_range)

    def initial_state(self) -> ControllerState:
        return ControllerState(memory=self.initial_memory())

    def initial_memory(self) -> Any:
        """The law's own state before the first tick (None: it keeps none)."""
        return None

    def law(self, memory: Any, t: float, d: Dynamics, q: list, qd: list, x_rate: list,
            ref: Ref, f_e: list, f_rate: list) -> LawOutput:
        """One tick from the law's memory, the time, the model's dynamics at q, q' (``d``), X' = J q'
        (``x_rate``), the reference and F_e with its rate (filtered)."""
        raise NotImplementedError

    def step(self, state: ControllerState, sensed: Sensed, ref: Reference) -> tuple[Command, ControllerState]:
        q, qd, wrench = sensed.q.tolist(), sensed.qd.tolist(), sensed.wrench_sensor.tolist()
        if not math.isfinite(sum(q) + sum(qd)):
            return self._hold(state, ref, "non_finite_joint_state", False), state
        d = dynamics_lists(self.model, q, qd)
        x_rate = matvec(d.J, qd)
        fault, clipped_reading = "", False
        if not math.isfinite(sum(wrench)):
            fault = "non_finite_wrench"  # hold the last filtered value
            raw = state.f_filtered if state.f_filtered is not None else [0.0, 0.0, 0.0]
        else:
            limit = self._range
            # a saturated sensor reports its range exactly: a reading there is clipped, not measured
            if limit is not None and (abs(wrench[0]) >= limit[0] or abs(wrench[1]) >= limit[1]
                                      or abs(wrench[2]) >= limit[2]):
                clipped_reading = True
                wrench = [min(max(w, -r), r) for w, r in zip(wrench, limit)]
            raw = contact_wrench_from_sensor(self.model, d.x, wrench, self._tcp_accel(state, x_rate))
        if self.force_filter is None:
            f_e, f_rate = raw, [0.0, 0.0, 0.0]
        else:
            f_e, f_rate = self.force_filter.update(state.f_filtered, raw)
        r = Ref(ref.x.tolist(), ref.xd.tolist(), ref.xdd.tolist(), ref.f.tolist(), ref.fd.tolist(), ref.fdd.tolist())
        try:
            tau, x_r, selection, memory = self.law(state.memory, sensed.t, d, q, qd, x_rate, r, f_e, f_rate)
        except SingularJacobian:
            return self._hold(state, ref, "singular_jacobian", clipped_reading), state
        if not math.isfinite(sum(tau)):
            return self._hold(state, ref, "non_finite_torque", clipped_reading), state
        m0, m1, m2 = self._tau_max
        t0, t1, t2 = tau
        clipped = [min(max(t0, -m0), m0), min(max(t1, -m1), m1), min(max(t2, -m2), m2)]
        saturated = (clipped[0] != t0, clipped[1] != t1, clipped[2] != t2)
        out = np.array((clipped, x_r, selection, f_e))  # one allocation for the four outputs
        return (Command(out[0], out[1], out[2], out[3], saturated, clipped_reading, fault),
                ControllerState(f_e, clipped, x_rate, memory))

    def _tcp_accel(self, state: ControllerState, x_rate: list) -> list | None:
        """The TCP's acceleration over the last tick, from the change of J q' (None on the first)."""
        if state.x_rate is None:
            return None
        previous, dt = state.x_rate, self.dt
        return [(now - before) / dt for now, before in zip(x_rate, previous)]

    def _hold(self, state: ControllerState, ref: Reference, fault: str, sensor_clipped: bool) -> Command:
        """Inputs the law cannot use: repeat the last torque (zero if none), bounded, and say why."""
        tau = np.zeros(3) if state.tau is None else np.array(state.tau)
        f_e = np.zeros(3) if state.f_filtered is None else np.array(state.f_filtered)
        return Command(tau, ref.x, np.ones(3), f_e, (False, False, False), sensor_clipped, fault)
