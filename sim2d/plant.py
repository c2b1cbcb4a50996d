"""The plant as its callers see it, whatever engine simulates it: the ``Plant`` protocol, the
state it reports each tick, its time stepping, and the one factory that builds an engine's plant.

The runner, the brakes of a protective stop, the viewer and the benchmarks use a plant only
through ``Plant``; nothing outside ``sim2d`` constructs an engine's plant (``make_plant``). What
the engines build from is data: the arm (``arm.py``), the scene's surfaces and mounts
(``scenes.py``) and the tool's collision geometry (``tool.py``). Engines (``ENGINES``):

- ``chipmunk`` (``chipmunk_plant.py``, the default): Pymunk's Chipmunk, sequential impulses;
- ``mujoco`` (``mujoco_plant.py``): MuJoCo's soft-constraint contact and joint friction, and the
  joints' reflected rotor inertia (``ArmParams.rotor_inertia_kgm2``), which Chipmunk cannot model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from contract.vocabulary import ENGINES

from .arm import N_JOINTS, ArmParams
from .scenes import Scene
from .sensor import SensorParams, WristSensor
from .tool import in_sensor_frame, resting_wrist_wrench


@dataclass(frozen=True)
class PhysicsParams:
    """Time stepping: a control tick of ``dt`` s is ``substeps`` steps of ``engine``, its solver
    running up to ``iterations`` per step; ``collision_slop_m``: the overlap Chipmunk lets contacts
    keep (MuJoCo has none to set)."""

    dt: float = 1e-3
    substeps: int = 10
    iterations: int = 30
    collision_slop_m: float = 1e-7
    engine: str = "chipmunk"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"physics.dt must be > 0, got {self.dt!r}")
        for name in ("substeps", "iterations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"physics.{name} must be an integer >= 1, got {value!r}")
        if not (math.isfinite(self.collision_slop_m) and self.collision_slop_m >= 0):
            raise ValueError(f"physics.collision_slop_m must be >= 0, got {self.collision_slop_m!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"physics.engine must be one of {', '.join(ENGINES)}, got {self.engine!r}")


@dataclass(frozen=True)
class PlantState:
    """One tick's truth and sensing. World frame (Y, Z, about X), SI units.

    ``contact_wrench``: the wrench the environment exerts on the tool, moment about the TCP.
    ``wrist_wrench_world``: the true wrench the tool exerts on the flange, moment about the flange.
    ``wrench_sensor``: what the sensor reports of it, in the sensor frame (see ``sensor.py``).
    ``tau_friction``: the friction torque the plant applied on each joint (opposing its motion),
    averaged over the tick that ended at ``t``.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    tau_friction: np.ndarray
    ee: np.ndarray
    contact_wrench: np.ndarray
    wrist_wrench_world: np.ndarray
    wrench_sensor: np.ndarray
    sensor_saturated: bool
    n_contacts: int
    max_penetration_m: float


class Plant(Protocol):
    """What a plant offers: the arm of ``arm`` in ``scene``, stepped one control tick at a time.

    ``step(tau, external_wrench)`` applies joint torques (N m, clipped to the actuator limits) for
    one tick, and optionally a wrench (fy, fz, mx; world, at the TCP) on the tool, which counts as
    part of the environment's wrench on it; ``engage_brakes`` is a protective stop: the drives cut,
    each joint held by its brake up to ``arm.brake_nm``."""

    engine: str
    version: str
    arm: ArmParams
    scene: Scene
    physics: PhysicsParams
    t: float

    def initial_state(self) -> PlantState: ...

    def step(self, tau: np.ndarray, external_wrench: np.ndarray | None = None) -> PlantState: ...

    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None: ...

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]: ...

    def joint_points(self) -> list[tuple[float, float]]:
        """(Y, Z) of the base, joint 2, joint 3, the flange and the TCP: the arm as a polyline."""

    def tcp_pose(self) -> np.ndarray: ...

    @property
    def braked(self) -> bool: ...

    def engage_brakes(self) -> None: ...

    def energy(self) -> float:
        """Kinetic plus gravitational potential energy of the arm (J), its rotors' included."""


def resting_state(arm: ArmParams, sensor: WristSensor, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                  ee: np.ndarray) -> PlantState:
    """The state at t = 0, before any torque, on either engine: the arm held at rest (by its
    brakes), so the wrist feels the tool's weight, plus the sensor's bias and noise."""
    theta = float(q.sum())
    wrist = resting_wrist_wrench(arm, theta)
    reported, saturated = sensor.read(in_sensor_frame(wrist, math.cos(theta), math.sin(theta)))
    return PlantState(
        t=t, q=q, qd=qd, tau=tau, tau_friction=np.zeros(N_JOINTS), ee=ee,
        contact_wrench=np.zeros(3), wrist_wrench_world=np.array(wrist), wrench_sensor=reported,
        sensor_saturated=saturated, n_contacts=0, max_penetration_m=0.0,
    )


def check_plant_inputs(arm: ArmParams, scene: Scene, q0) -> np.ndarray:
    """What every engine refuses alike: a tool that does not fit the scene, bad joint angles."""
    scene.check_tool(arm.tool.width_m)
    if scene.tool_shape != arm.tool.shape:
        raise ValueError(f"scene.kind {scene.kind!r} needs a {scene.tool_shape} tool, got tool.shape {arm.tool.shape!r}")
    q0 = np.asarray(q0, dtype=float)
    if q0.shape != (N_JOINTS,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"q0 must be {N_JOINTS} finite joint angles, got {q0!r}")
    return q0


def _engine_module(engine: str):
    if engine == "chipmunk":
        from . import chipmunk_plant as module
    elif engine == "mujoco":
        from . import mujoco_plant as module
    else:
        raise ValueError(f"physics.engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    return module


def make_plant(arm: ArmParams, scene: Scene, q0: np.ndarray, *, physics: PhysicsParams = PhysicsParams(),
               sensor: SensorParams = SensorParams(), seed: int = 0) -> Plant:
    """The plant of ``physics.engine``: the arm at rest at joint angles ``q0`` in ``scene``."""
    module = _engine_module(physics.engine)
    return module.PLANT(arm, scene, q0, physics=physics, sensor=sensor, seed=seed)


def check_buildable(arm: ArmParams, scene: Scene, physics: PhysicsParams) -> None:
    """ValueError naming the field when ``physics.engine`` cannot build this arm or scene (before
    anything is written)."""
    _engine_module(physics.engine).check_buildable(arm, scene)


def physics_record(physics: PhysicsParams) -> dict:
    """The log's ``physics`` record: the engine, its version, the time stepping, its solver."""
    module = _engine_module(physics.engine)
    return {"engine": physics.engine, "version": module.VERSION, "dt": physics.dt, "substeps": physics.substeps,
            "solver": module.solver_settings(physics)}
