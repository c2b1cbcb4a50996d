"""The full control tick against the plant's own tick, side by side, over one peg trial's ticks.

The trial (peg, 0.5 mm, ``impedance_inner``, MCAP and Rerun logging) is run once with each part
timed around ``Plant.step``, ``Controller.step`` and the recorder's methods, which also keeps the
torques it commanded. Then, interleaved for ``ROUNDS`` rounds so that the machine's load falls on
both alike:

- (a) the plant alone: a fresh plant of the trial stepped with those torques (the same ticks:
  the replay's last state is checked against the trial's);
- (b) the full tick as the runner runs it: ``run_trial``, its loop (plant, sensor, law, runner's
  checks, recorder) and the recorder's ``finish`` (the last chunk) over its ticks.

Prints ``name value unit`` lines: ``plant_tick_us`` and ``full_tick_us`` (medians of the rounds),
``tick_ratio`` (the second over the first) with its spread over the rounds, the per-tick cost and
share of the full tick of each part from the timed run (``law``, the whole controller step with its
sensor conversion and filter; ``recorder``; ``glue``, everything else: reference, the runner's
checks, the ``Tick``, the loop, and the timing's own cost) and ``trial_fixed_ms``, a trial's set-up
and file completion outside its ticks. Every time is CPU time of the process (``process_time_ns``, all its
threads): on a loaded machine wall time mostly measures the other processes. Target:
``tick_ratio`` <= 1.4. Run: ``python benchmarks/tick.py``.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from controllers.base import Controller
from sim2d import make_plant
from sim2d.chipmunk_plant import ChipmunkPlant
from trials import runner
from trials.params import TrialParams
from trials.recorder import TrialRecorder
from trials.tasks import TrialSetup, build

ROUNDS = 5
TRIAL = TrialParams(scene="peg", controller="impedance_inner", clearance_mm=0.5)


@contextmanager
def patched(owner, name: str, wrapper):
    """``owner.name`` replaced by ``wrapper(original)`` for the block."""
    original = getattr(owner, name)
    setattr(owner, name, wrapper(original))
    try:
        yield
    finally:
        setattr(owner, name, original)


def accumulating(totals: dict, part: str):
    """A wrapper that adds each call's wall time (ns) to ``totals[part]``."""
    clock = time.process_time_ns

    def wrapper(function):
        def timed(*args, **kwargs):
            t0 = clock()
            try:
                return function(*args, **kwargs)
            finally:
                totals[part] += clock() - t0
        return timed
    return wrapper


def run_trial_timed(directory: Path, totals: dict, *sections) -> dict:
    """``run_trial`` of TRIAL into ``directory``; ``totals['ticks']`` gets its loop and final flush
    (ns), ``totals['trial']`` its whole time, plus what ``sections`` (owner, name, part) time."""
    parts = [("ticks", runner, "run_loop"), ("ticks", TrialRecorder, "finish"), *sections]
    with _all_patched([(owner, name, accumulating(totals, part)) for part, owner, name in parts]):
        t0 = time.process_time_ns()
        row = runner.run_trial(TRIAL, directory)
        totals["trial"] += time.process_time_ns() - t0
    if row["status"] != "ok":
        raise RuntimeError(f"benchmark trial ended {row['status']}: {row['reason']}")
    return row


@contextmanager
def _all_patched(patches):
    if not patches:
        yield
        return
    (owner, name, wrapper), *rest = patches
    with patched(owner, name, wrapper), _all_patched(rest):
        yield


def commanded_torques(directory: Path) -> tuple[list, dict, np.ndarray]:
    """One timed run of the trial: the torques each plant step got, the parts' totals (ns), and the
    trial's last joint angles."""
    torques, last = [], []

    def keeping(step):
        def kept(plant, tau, *args):
            torques.append(tau)
            state = step(plant, tau, *args)
            last[:] = [state.q]
            return state
        return kept

    totals = defaultdict(int)
    with patched(ChipmunkPlant, "step", keeping):
        row = run_trial_timed(directory, totals, ("plant", ChipmunkPlant, "step"), ("law", Controller, "step"),
                              ("recorder", TrialRecorder, "append"), ("recorder", TrialRecorder, "finish"))
    totals["n"] = row["ticks"]
    return torques, totals, last[0]


def replay(setup: TrialSetup, torques: list):
    """A fresh plant of the trial stepped with ``torques``, as ``run_trial`` builds it; (ns, last state)."""
    plant = make_plant(setup.arm, setup.scene, setup.q0, physics=setup.physics, sensor=setup.sensor,
                       seed=TRIAL.seed)
    step = plant.step
    t0 = time.process_time_ns()
    for tau in torques:
        state = step(tau)
    return time.process_time_ns() - t0, state


def main() -> None:
    setup = build(TRIAL)
    with tempfile.TemporaryDirectory() as tmp:
        torques, parts, q_last = commanded_torques(Path(tmp))
        n = parts["n"]
        plant_us, full_us, fixed_ms = [], [], []
        for k in range(ROUNDS):  # interleaved: A B A B
            elapsed, state = replay(setup, torques)
            if not np.array_equal(state.q, q_last):
                raise RuntimeError("the plant's replay left the trial's ticks: it would time other ticks")
            plant_us.append(elapsed / len(torques) / 1e3)
            totals = defaultdict(int)
            run_trial_timed(Path(tmp) / f"round{k}", totals)
            full_us.append(totals["ticks"] / n / 1e3)
            fixed_ms.append((totals["trial"] - totals["ticks"]) / 1e6)
    plant, full = statistics.median(plant_us), statistics.median(full_us)
    ratios = [f / p for f, p in zip(full_us, plant_us)]
    print(f"ticks {n} count")
    print(f"plant_tick_us {plant:.1f} us")
    print(f"full_tick_us {full:.1f} us")
    print(f"tick_ratio {full / plant:.3f} ratio")
    print(f"tick_ratio_rounds {min(ratios):.3f}-{max(ratios):.3f} ratio")
    # the parts, from the timed run: shares of its own full tick
    timed_full = parts["ticks"]
    glue = timed_full - parts["plant"] - parts["law"] - parts["recorder"]
    for name, total in (("plant", parts["plant"]), ("law", parts["law"]), ("recorder", parts["recorder"]),
                        ("glue", glue)):
        print(f"{name}_us_per_tick {total / n / 1e3:.1f} us")
        print(f"{name}_share {total / timed_full:.3f} fraction")
    print(f"trial_fixed_ms {statistics.median(fixed_ms):.0f} ms")


if __name__ == "__main__":
    main()
