"""Shared set-ups for the closed-loop tests: a plant, a controller and a reference, wired through
trials.loop exactly as trials are."""

from __future__ import annotations

import dataclasses

import numpy as np

import controllers as C
from controllers.model import ik
from sim2d import ArmParams, JointFriction, Mount, PegScene, PlateScene, SensorParams, make_plant, plate_tool
from trials.loop import run_loop
from trials.trajectory import minimum_jerk

WITH_FRICTION = ArmParams()
FRICTIONLESS = ArmParams(friction=JointFriction(enabled=False))
OUT_OF_REACH = PegScene(entry_y_m=5.0)
DT = 1e-3


def model_of(arm: ArmParams) -> C.ArmModel:
    return C.ArmModel.from_arm_record(dataclasses.asdict(arm))


def build(controller_id, arm, scene, x0, task, gains=None, sensor=SensorParams()):
    model = model_of(arm)
    plant = make_plant(arm, scene, ik(model, np.asarray(x0, dtype=float)), sensor=sensor)
    return plant, C.make_controller(controller_id, model, task, DT, gains)


def segment(x0, x1, duration_s, start_s=0.0, f_d=(0.0, 0.0, 0.0)):
    """A reference function: rest at x0, a minimum-jerk move to x1, rest; a constant F_d."""
    f_d = np.asarray(f_d, dtype=float)
    zero = np.zeros(3)

    def reference(t: float) -> C.Reference:
        x, xd, xdd = minimum_jerk(x0, x1, duration_s, t - start_s)
        return C.Reference(x, xd, xdd, f_d, zero, zero)

    return reference


def record(plant, controller, reference, duration_s):
    """Run the loop; returns per-tick rows of (reference, command, observation)."""
    rows = []
    run_loop(plant, controller, reference, int(round(duration_s / DT)), lambda r, c, o: rows.append((r, c, o)))
    return rows


def plate_against_wall(arm, mount=Mount()):
    """The plate tool, flush with a wall, its desired path ending on the wall's face."""
    arm = arm.with_tool(plate_tool())
    scene = PlateScene(tilt_deg=0.0, mount=mount)
    return arm, scene
