"""One trial, end to end: build the plant and the controller from the trial's parameters, close
the loop for the trial's duration and stream every tick to MCAP and Rerun.

The only place where plant, controller and recorder meet. A trial whose simulation goes wrong
(non-finite state, a joint spinning past ``RUNAWAY_RAD_S``, the tool leaving the workspace) stops
there, keeps its log up to that point under its final name, and is reported ``failed`` with the
reason; a bug (any other exception) leaves no log and is reported ``failed`` too. Either way the
batch goes on.
"""

from __future__ import annotations

import dataclasses
import math
import platform
import time
from importlib import metadata as importlib_metadata
from pathlib import Path

from sim2d import Plant

from .loop import run_loop
from .params import TrialParams
from .recorder import Tick, TrialRecorder
from .rundir import trial_paths
from .tasks import TrialSetup, build, make_controller

RUNAWAY_RAD_S = 50.0  # far beyond any commanded motion: a blown-up simulation or controller
ARM_EVERY_TICKS = 10  # the arm's drawing at 100 Hz is enough for the viewers


class TrialFailed(Exception):
    """The simulation left the physically plausible: the trial stops and is recorded as failed."""


def software_versions() -> dict:
    versions = {"python": platform.python_version()}
    for package in ("forcelab", "numpy", "pymunk", "mcap", "rerun-sdk", "polars"):
        try:
            versions[package] = importlib_metadata.version(package)
        except importlib_metadata.PackageNotFoundError:
            versions[package] = "unknown"
    return versions


def trial_metadata(setup: TrialSetup, resolved_gains) -> dict:
    """The ``trial`` MCAP metadata record: enough to re-run the trial and to check the log against
    rigid-body dynamics without this code."""
    scene = setup.scene
    scene_record = {"kind": scene.kind, **dataclasses.asdict(scene), "polygons": scene.polygons()}
    if scene.kind == "peg":
        scene_record.update(bore_diameter_mm=scene.bore_diameter_mm, bottom_y_m=scene.bottom_y_m)
    return {
        "trial_id": setup.params.trial_id,
        "params": setup.params.as_dict(),
        "scene": scene_record,
        "trajectory": {"start": setup.start.tolist(), "end": setup.end.tolist(), "force": setup.force.tolist(),
                       "duration_s": setup.duration_s, "speed_mps": setup.params.speed_mps},
        "task": dataclasses.asdict(setup.task),
        "gains": dataclasses.asdict(resolved_gains),
        "arm": dataclasses.asdict(setup.arm),
        "physics": dataclasses.asdict(setup.physics),
        "sensor": dataclasses.asdict(setup.sensor),
        "software": software_versions(),
        "seed": setup.params.seed,
    }


def run_trial(params: TrialParams, rundir: Path | None, *, record: bool = True, spawn: bool = False) -> dict:
    """Run one trial; with ``record`` its log goes to ``rundir/trials``. Returns the index row:
    trial_id, status ('ok' | 'failed'), error, wall_s, sim_s, ticks."""
    started = time.perf_counter()
    row = {"trial_id": params.trial_id, "status": "ok", "error": "", "wall_s": 0.0, "sim_s": 0.0, "ticks": 0}
    setup = build(params)
    plant = Plant(setup.arm, setup.scene, setup.q0, physics=setup.physics, sensor=setup.sensor, seed=params.seed)
    controller = make_controller(setup)
    n_ticks = int(round(setup.duration_s / setup.physics.dt))
    recorder = None
    if record:
        mcap_path, rrd_path = trial_paths(rundir, params.trial_id)
        mcap_path.parent.mkdir(parents=True, exist_ok=True)
        recorder = TrialRecorder(mcap_path, rrd_path, trial_metadata(setup, controller.gains),
                                 {"environment": setup.scene.polygons()}, spawn=spawn)
    count = 0
    reach_limit = sum(link.length_m for link in setup.arm.links) + setup.arm.tool.length_m + 0.1
    base_y, base_z = setup.arm.base_yz_m

    def on_tick(ref, command, observation) -> None:
        nonlocal count
        qd = observation.qd
        rates = qd.tolist()  # floats: these checks run every tick
        if not math.isfinite(sum(observation.q.tolist()) + sum(rates)):
            raise TrialFailed(f"non-finite joint state at t = {observation.t:.3f} s")
        if max(abs(r) for r in rates) > RUNAWAY_RAD_S:
            raise TrialFailed(f"runaway: a joint passed {RUNAWAY_RAD_S:g} rad/s at t = {observation.t:.3f} s")
        tcp_y, tcp_z, _ = observation.ee.tolist()
        if math.hypot(tcp_y - base_y, tcp_z - base_z) > reach_limit:
            raise TrialFailed(f"the tool left the workspace at t = {observation.t:.3f} s")
        if recorder is not None:
            recorder.append(Tick(
                t=observation.t, q=observation.q, qd=qd, tau=command.tau, tau_friction=observation.tau_friction,
                ee=observation.ee, ee_desired=ref.x, ee_reference=command.x_reference,
                wrench=observation.wrench_sensor, contact=observation.contact_wrench,
                in_contact=observation.n_contacts > 0, max_penetration=observation.max_penetration_m,
                selection=command.selection,
                joints_yz=plant.joint_points() if count % ARM_EVERY_TICKS == 0 else None,
            ))
        count += 1

    try:
        run_loop(plant, controller, setup.reference, n_ticks, on_tick)
    except TrialFailed as failure:
        row.update(status="failed", error=str(failure))
    except Exception as error:  # a bug: no log under a final name, the batch goes on
        if recorder is not None:
            recorder.abort()
        row.update(status="failed", error=f"{type(error).__name__}: {error}", ticks=count,
                   wall_s=time.perf_counter() - started)
        return row
    if recorder is not None:
        recorder.finish()
    row.update(ticks=count, sim_s=count * setup.physics.dt, wall_s=time.perf_counter() - started)
    return row


__all__ = ["run_trial", "TrialFailed"]
