"""Joint friction on both engines, side by side: each joint's breakaway torque and its creep rate
under a constant torque below it, the two numbers MuJoCo's friction-loss constraint is matched to
Chipmunk's stiction by (docs/engines.md). Prints ``name value unit`` lines.

Breakaway: on top of gravity compensation, an extra torque on one joint ramps from 0.5 to 1.5 x
its Coulomb level over 1 s; the breakaway torque is the extra torque when the joint first moves
faster than 1 mrad/s, as a multiple of the Coulomb level. Creep: 0.8 x the Coulomb level held for
1 s, the joint's mean rate over the second half.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.model import ArmModel, gravity
from sim2d import ArmParams, PegScene, PhysicsParams, SensorParams, make_plant

ARM = ArmParams()
MODEL = ArmModel.from_arm_record(dataclasses.asdict(ARM))
Q0 = np.array([0.3, 1.2, -1.5])
QUIET = SensorParams(noise_std=(0.0, 0.0, 0.0), lowpass_hz=None)
MOVING_RAD_S = 1e-3


def run(engine: str, joint: int, extra_of_t, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Ticks' times and the joint's rates under gravity compensation plus ``extra_of_t(t)`` on it."""
    plant = make_plant(ARM, PegScene(entry_y_m=5.0), Q0, physics=PhysicsParams(engine=engine), sensor=QUIET)
    times, rates = [], []
    state = plant.initial_state()
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        tau = gravity(MODEL, state.q)
        tau[joint] += extra_of_t(t)
        state = plant.step(tau)
        times.append(t)
        rates.append(state.qd[joint])
    return np.array(times), np.array(rates)


def breakaway(engine: str, joint: int) -> float:
    coulomb = ARM.friction.coulomb_nm[joint]
    times, rates = run(engine, joint, lambda t: coulomb * (0.5 + t), 1.0)
    moving = np.flatnonzero(np.abs(rates) > MOVING_RAD_S)
    return float(0.5 + times[moving[0]]) if len(moving) else float("nan")


def creep(engine: str, joint: int) -> float:
    coulomb = ARM.friction.coulomb_nm[joint]
    _, rates = run(engine, joint, lambda t: 0.8 * coulomb, 1.0)
    return float(np.abs(rates[500:]).mean())


def main() -> None:
    for joint in range(3):
        for engine in ("chipmunk", "mujoco"):
            print(f"breakaway_{engine}_joint{joint + 1} {breakaway(engine, joint):.3f} x_coulomb")
            print(f"creep_at_0.8_{engine}_joint{joint + 1} {creep(engine, joint):.3e} rad/s")


if __name__ == "__main__":
    main()
