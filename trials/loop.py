"""The closed loop: the one place where a plant and a controller meet, through plain data.

Each control tick k at t_k = k dt: the controller sees the plant's observation at t_k (joint state
and the wrist sensor's reading) and the reference at t_k, and its torque is applied over
[t_k, t_k+1). ``on_tick`` receives (reference, command, observation) for t_k, in order.
"""

from __future__ import annotations

from typing import Callable

from controllers import Command, Controller, Reference, Sensed
from sim2d import Plant, PlantState

TickHandler = Callable[[Reference, Command, PlantState], None]


def run_loop(plant: Plant, controller: Controller, reference: Callable[[float], Reference], n_ticks: int,
             on_tick: TickHandler | None = None) -> PlantState:
    """Run ``n_ticks`` control ticks; returns the plant's state after the last one."""
    state = controller.initial_state()
    observation = plant.initial_state()
    for _ in range(n_ticks):
        ref = reference(observation.t)
        sensed = Sensed(observation.t, observation.q, observation.qd, observation.wrench_sensor)
        command, state = controller.step(state, sensed, ref)
        if on_tick is not None:
            on_tick(ref, command, observation)
        observation = plant.step(command.tau)
    return observation
