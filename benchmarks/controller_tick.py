"""One control-law evaluation per controller, on realistic inputs, against the 1 kHz budget.

For each controller id the plate is pushed onto a spring-mounted wall and slid along it (the
closed-loop set-up of the tests), recording every tick's (state, Sensed, Reference). Those inputs
are then replayed through ``controller.step`` and each call timed with perf_counter_ns.
Prints ``<id>_tick_us_median``, ``<id>_tick_us_p99`` and ``rt_budget_us 1000``.
Target: every median <= 15 us and every p99 <= 60 us. Run: ``python benchmarks/controller_tick.py``.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

import controllers as C
from controllers.model import ik
from sim2d import ArmParams, Mount, PlateScene, make_plant, plate_tool
from trials.trajectory import minimum_jerk

REPEATS = 3


def recorded_inputs(controller_id: str):
    arm = ArmParams().with_tool(plate_tool())
    scene = PlateScene(tilt_deg=0.0, mount=Mount(stiffness_n_per_m=2e4))
    model = C.ArmModel.from_arm_record(dataclasses.asdict(arm))
    task = C.Task(force_axes=C.PLATE_TASK.force_axes, switch_start_m=scene.wall_y_m - 0.005)
    start = np.array([scene.wall_y_m - 0.02, scene.wall_center_z_m, 0.0])
    end = start + np.array([0.02, 0.03, 0.0])
    plant = make_plant(arm, scene, ik(model, start))
    controller = C.make_controller(controller_id, model, task, 1e-3)
    state, observation, inputs = controller.initial_state(), plant.initial_state(), []
    for k in range(3000):
        x, xd, xdd = minimum_jerk(start, end, 2.0, k * 1e-3)
        ref = C.Reference(x, xd, xdd, np.array([10.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))
        sensed = C.Sensed(observation.t, observation.q, observation.qd, observation.wrench_sensor)
        inputs.append((state, sensed, ref))
        command, state = controller.step(state, sensed, ref)
        observation = plant.step(command.tau)
    return controller, inputs


def main() -> None:
    for controller_id in C.CONTROLLERS:
        controller, inputs = recorded_inputs(controller_id)
        samples = []
        for _ in range(REPEATS):
            for state, sensed, ref in inputs:
                t0 = time.perf_counter_ns()
                controller.step(state, sensed, ref)
                samples.append((time.perf_counter_ns() - t0) / 1000)
        print(f"{controller_id}_tick_us_median {statistics.median(samples):.1f} us")
        print(f"{controller_id}_tick_us_p99 {np.percentile(samples, 99):.1f} us")
    print("rt_budget_us 1000 us")


if __name__ == "__main__":
    main()
