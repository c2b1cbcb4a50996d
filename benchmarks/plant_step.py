"""Plant tick cost against bare Pymunk on the same space, side by side, peg scene in contact, with
the trials' default physics and environment (compliant surfaces, 10 substeps of 10 iterations).

Prints ``name value unit`` lines: ``tick_us`` (one 1 ms control tick of the plant with all its
substeps and readings, median), ``bare_pymunk_tick_us`` (the same number of ``space.step`` calls on
the same space and nothing else, median) and ``plant_overhead_ratio`` (the first over the second).
Targets: ``tick_us`` <= 60 (a MuJoCo model of the same scene took 52 us a tick in contact on
this machine), ratio <= 1.5. The plant calls Chipmunk's ``cpSpaceStep`` itself, skipping Pymunk's Python
wrapper, so the stricter ``plant_over_c_step_ratio`` (against bare ``cpSpaceStep`` calls) is printed
too. Run: ``python benchmarks/plant_step.py``.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np
from pymunk._chipmunk_cffi import lib

from controllers.model import ArmModel, dynamics, ik
from sim2d.chipmunk_plant import ChipmunkPlant
from sim2d.plant import make_plant
from trials.params import TrialParams
from trials.tasks import build

ROUNDS, TICKS_PER_ROUND = 15, 200


def pressed_peg(engine: str = "chipmunk") -> tuple[ChipmunkPlant, np.ndarray]:
    """A peg 20 mm inside a 0.5 mm-clearance bore, pressed down and forward: in contact."""
    setup = build(TrialParams(clearance_mm=0.5, engine=engine))
    arm, scene = setup.arm, setup.scene
    model = ArmModel.from_arm_record(dataclasses.asdict(arm))
    q0 = ik(model, np.array([scene.entry_y_m + 0.02, scene.axis_z_m - 0.0002, 0.0]))
    plant = make_plant(arm, scene, q0, physics=setup.physics, sensor=setup.sensor)
    d = dynamics(model, q0, np.zeros(3))
    tau = d.G + d.J.T @ np.array([5.0, -8.0, 0.0])
    for _ in range(300):
        state = plant.step(tau)
    if state.n_contacts == 0:
        raise RuntimeError("benchmark set-up lost contact: it would measure free space")
    return plant, tau


def main() -> None:
    plant, tau = pressed_peg()
    space, h, substeps = plant.space, plant.physics.dt / plant.physics.substeps, plant.physics.substeps
    tick, bare, bare_c = [], [], []
    for _ in range(ROUNDS):  # interleaved, so machine load falls on both alike
        t0 = time.perf_counter()
        for _ in range(TICKS_PER_ROUND):
            plant.step(tau)
        tick.append((time.perf_counter() - t0) / TICKS_PER_ROUND * 1e6)
        t0 = time.perf_counter()
        for _ in range(TICKS_PER_ROUND):
            for _ in range(substeps):
                space.step(h)
        bare.append((time.perf_counter() - t0) / TICKS_PER_ROUND * 1e6)
        t0 = time.perf_counter()
        for _ in range(TICKS_PER_ROUND):
            for _ in range(substeps):
                lib.cpSpaceStep(space._space, h)
        bare_c.append((time.perf_counter() - t0) / TICKS_PER_ROUND * 1e6)
    tick_us, bare_us, bare_c_us = statistics.median(tick), statistics.median(bare), statistics.median(bare_c)
    print(f"contacts_at_end {plant.step(tau).n_contacts} count")
    print(f"tick_us {tick_us:.1f} us")
    print(f"bare_pymunk_tick_us {bare_us:.1f} us")
    print(f"plant_overhead_ratio {tick_us / bare_us:.3f} ratio")
    print(f"bare_c_step_tick_us {bare_c_us:.1f} us")
    print(f"plant_over_c_step_ratio {tick_us / bare_c_us:.3f} ratio")


if __name__ == "__main__":
    main()
