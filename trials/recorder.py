"""One recorder per trial: ticks in, an MCAP log and a Rerun recording out.

Lifecycle::

    with TrialRecorder(mcap_path, rrd_path, metadata, geometry) as rec:   # files: *.partial
        for ...:
            rec.append(Tick(...))          # buffered; every chunk_ticks ticks one chunk is written
    # clean exit -> finish(): both files complete, renamed to their final names
    # exception  -> abort():  both partial files deleted, nothing under a final name

Files are written as ``<final name>.partial`` in the final directory and renamed with
``os.replace`` in ``finish()``, the ``.rrd`` first and the ``.mcap`` last, so a final ``.mcap``
name means the trial's files are complete. A killed process leaves only ``.partial`` files;
their MCAP holds every chunk flushed so far (one chunk per ``chunk_ticks`` ticks, 1 s of
simulation by default), which ``analysis.logs.read_trial`` recovers.

The recorder itself knows nothing of the plant or the controllers: the trial runner fills a
``Tick`` from them. MCAP details are in ``mcap_sink.py``, Rerun's in ``rerun_sink.py``,
topics and schemas in ``topics.py``.
"""

from __future__ import annotations

import gc
import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path
from typing import Any, Union

import numpy as np

from contract.files import PARTIAL_SUFFIX
from contract.vocabulary import ARM_EVERY_TICKS

from .mcap_sink import McapSink
from .rerun_sink import RerunSink

Vec3 = Union[tuple[float, float, float], Sequence[float], np.ndarray]


@dataclass(frozen=True, slots=True)
class Tick:
    """One control tick as logged. World frame (Y horizontal, Z up, angles about +X), SI.

    t: simulation time [s], >= 0, non-decreasing from tick to tick.
    q, qd: joint angles [rad] and velocities [rad/s]; tau: commanded torque after saturation
        [N*m]; tau_friction: the plant's friction torque [N*m] (3 each, joints from the base).
    ee, ee_desired, ee_reference: TCP pose X, X_d and X_r as (y [m], z [m], theta [rad]).
    wrench: what the wrist sensor reports (fy [N], fz [N], mx [N*m]).
    contact: true environment wrench on the tool, moment about the TCP (fy, fz, mx).
    in_contact: whether the tool touches the environment; max_penetration: deepest
        penetration this tick [m].
    selection: diagonal of S over (y, z, theta), 1 = position-controlled.
    fault: the controller's fault code ('' for none); saturated: per joint, whether its torque
        was clipped at the actuator limit; sensor_clipped: whether the wrench reading was clipped
        at the sensor's range.
    joints_yz: optional arm polyline for the scene views, (Y, Z) of base, joint 2, joint 3,
        flange and TCP (5 x 2) [m]; the arm is not drawn for ticks without it.
    """

    t: float
    q: Vec3
    qd: Vec3
    tau: Vec3
    tau_friction: Vec3
    ee: Vec3
    ee_desired: Vec3
    ee_reference: Vec3
    wrench: Vec3
    contact: Vec3
    in_contact: bool
    max_penetration: float
    selection: Vec3
    fault: str = ""
    saturated: tuple[bool, bool, bool] = (False, False, False)
    sensor_clipped: bool = False
    joints_yz: Sequence[Sequence[float]] | np.ndarray | None = None


_VECTORS = ("q", "qd", "tau", "tau_friction", "ee", "ee_desired", "ee_reference", "wrench",
            "contact", "selection")
_get_vectors = attrgetter(*_VECTORS)


@dataclass(frozen=True)
class TickBlock:
    """A chunk of ticks as columns: what the sinks consume. Rows are ticks in order;
    ``first_index`` is the trial-wide index of row 0. Vectors are float64 arrays (n, 3);
    ``joints_yz`` (m, k, 2) holds the arm of rows ``joints_rows`` (None if no tick had one)."""

    first_index: int
    t: np.ndarray
    t_ns: list[int]
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    tau_friction: np.ndarray
    ee: np.ndarray
    ee_desired: np.ndarray
    ee_reference: np.ndarray
    wrench: np.ndarray
    contact: np.ndarray
    selection: np.ndarray
    in_contact: np.ndarray
    max_penetration: np.ndarray
    fault: list[str]
    saturated: np.ndarray  # (n, 3) bool
    sensor_clipped: np.ndarray
    joints_rows: np.ndarray
    joints_yz: np.ndarray | None

    @classmethod
    def from_ticks(cls, ticks: Sequence[Tick], first_index: int) -> TickBlock:
        n = len(ticks)
        if n == 0:
            raise ValueError("a TickBlock needs at least one tick")
        vectors = {}
        for name, column in zip(_VECTORS, zip(*map(_get_vectors, ticks))):
            try:
                values = np.array(column, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"Tick.{name} must be 3 numbers in every tick ({exc})") from None
            if values.shape != (n, 3):
                raise ValueError(f"Tick.{name} must be 3 numbers in every tick, got shape "
                                 f"{values.shape[1:]} (ticks {first_index}..{first_index + n - 1})")
            vectors[name] = values
        t = np.fromiter((k.t for k in ticks), np.float64, n)
        if not (np.all(np.isfinite(t)) and t[0] >= 0 and np.all(np.diff(t) >= 0)):
            raise ValueError(f"Tick.t must be finite, >= 0 and non-decreasing (ticks "
                             f"{first_index}..{first_index + n - 1}, t from {float(t[0])!r})")
        rows = [i for i, k in enumerate(ticks) if k.joints_yz is not None]
        joints = None
        if rows:
            try:
                joints = np.array([ticks[i].joints_yz for i in rows], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"Tick.joints_yz must have the same k x 2 shape in every tick "
                                 f"({exc})") from None
            if joints.ndim != 3 or joints.shape[2] != 2 or joints.shape[1] < 2:
                raise ValueError(f"Tick.joints_yz must be k >= 2 points (Y, Z), got shape "
                                 f"{joints.shape[1:]}")
        return cls(
            first_index=first_index, t=t, t_ns=np.rint(t * 1e9).astype(np.int64).tolist(),
            **vectors,
            in_contact=np.fromiter((bool(k.in_contact) for k in ticks), np.bool_, n),
            max_penetration=np.fromiter((k.max_penetration for k in ticks), np.float64, n),
            fault=[str(k.fault) for k in ticks],
            saturated=np.array([k.saturated for k in ticks], dtype=np.bool_).reshape(n, 3),
            sensor_clipped=np.fromiter((bool(k.sensor_clipped) for k in ticks), np.bool_, n),
            joints_rows=np.asarray(rows, dtype=np.intp), joints_yz=joints,
        )


@contextmanager
def _gc_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while a chunk is encoded. Encoding makes ~10^4
    short-lived, acyclic containers per chunk (rows, dicts), enough to set off collections of
    the whole heap: ~6 us a tick measured. Reference counting frees them all anyway."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def partial_path(final: Path) -> Path:
    """Where a file is written until it is complete: ``<final name>.partial``, same directory."""
    return final.with_name(final.name + PARTIAL_SUFFIX)


def _environment(geometry: Mapping[str, Any]) -> dict[str, list[tuple[float, float]]]:
    environment = geometry.get("environment", {})
    if not isinstance(environment, Mapping):
        raise ValueError(f"geometry['environment'] must map names to polygons, got "
                         f"{type(environment).__name__}")
    polygons = {}
    for name, vertices in environment.items():
        points = np.asarray(vertices, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2 or not np.all(
                np.isfinite(points)):
            raise ValueError(f"geometry['environment'][{name!r}] must be >= 2 finite (y, z) "
                             f"vertices, got {vertices!r}")
        polygons[str(name)] = [(float(y), float(z)) for y, z in points]
    return polygons


class TrialRecorder:
    """Records one trial to ``mcap_path`` (always) and ``rrd_path`` (unless None).

    metadata: the trial's parameters, stored in the MCAP metadata record ``trial`` (each
        top-level value JSON-encoded); must hold ``trial_id``, also the Rerun recording id.
    geometry: ``{"environment": {name: [(y, z), ...]}}``, polygons drawn in the scene views.
    spawn: the gRPC URL of a live Rerun viewer to stream to as well (None: none).
    chunk_ticks: ticks per MCAP chunk and per Rerun send (also what a crash can lose).
    scene_every: the Foxglove arm is logged every scene_every-th tick (10 -> 100 Hz at 1 kHz).
    """

    def __init__(self, mcap_path: Path, rrd_path: Path | None, metadata: Mapping[str, Any],
                 geometry: Mapping[str, Any], *, spawn: str | None = None, chunk_ticks: int = 1000,
                 scene_every: int = ARM_EVERY_TICKS) -> None:
        trial_id = metadata.get("trial_id")
        if not isinstance(trial_id, str) or not trial_id:
            raise ValueError(f"metadata['trial_id'] must be a non-empty string, got {trial_id!r}")
        if not (isinstance(chunk_ticks, int) and chunk_ticks >= 1):
            raise ValueError(f"chunk_ticks must be an integer >= 1, got {chunk_ticks!r}")
        self.mcap_path = Path(mcap_path)
        self.rrd_path = None if rrd_path is None else Path(rrd_path)
        for path in (self.mcap_path, self.rrd_path):
            if path is not None and not path.parent.is_dir():
                raise FileNotFoundError(f"directory {path.parent} does not exist (for {path.name})")
        environment = _environment(geometry)
        self._chunk_ticks = chunk_ticks
        self._ticks: list[Tick] = []
        self._count = 0
        self._last_t = 0.0
        self._state = "open"
        self._mcap: McapSink | None = McapSink(partial_path(self.mcap_path), metadata,
                                               environment, scene_every=scene_every)
        self._rerun: RerunSink | None = None
        if self.rrd_path is not None:
            try:
                self._rerun = RerunSink(partial_path(self.rrd_path), trial_id, environment,
                                        live=spawn)
            except BaseException:
                self.abort()
                raise

    @property
    def state(self) -> str:
        """``open``, ``finished`` or ``aborted``."""
        return self._state

    @property
    def tick_count(self) -> int:
        """Ticks appended so far."""
        return self._count + len(self._ticks)

    def append(self, tick: Tick) -> None:
        """Buffer one tick; every ``chunk_ticks`` ticks the buffer is written to both sinks."""
        if self._state != "open":
            raise RuntimeError(f"append() on a recorder that is {self._state}")
        ticks = self._ticks
        ticks.append(tick)
        if len(ticks) >= self._chunk_ticks:
            self._flush()

    def _flush(self) -> None:
        if not self._ticks:
            return
        try:
            with _gc_paused():
                block = TickBlock.from_ticks(self._ticks, self._count)
                if block.t[0] < self._last_t:
                    raise ValueError(f"Tick.t must be non-decreasing: tick {self._count} has "
                                     f"t={float(block.t[0])!r} after t={self._last_t!r}")
                self._mcap.write_block(block)
                if self._rerun is not None:
                    self._rerun.write_block(block)
        except BaseException:
            self.abort()
            raise
        self._count += len(self._ticks)
        self._last_t = float(block.t[-1])
        self._ticks = []

    def finish(self, outcome: Mapping[str, Any] | None = None) -> None:
        """Write what is buffered, complete both files and give them their final names.
        ``outcome`` (how the trial ended) is stored as the MCAP metadata record ``outcome``."""
        if self._state != "open":
            raise RuntimeError(f"finish() on a recorder that is {self._state}")
        self._flush()
        renamed_rrd = False
        try:
            self._mcap.finish(outcome)
            if self._rerun is not None:
                self._rerun.finish()
                os.replace(partial_path(self.rrd_path), self.rrd_path)
                renamed_rrd = True
            os.replace(partial_path(self.mcap_path), self.mcap_path)
        except BaseException:
            if renamed_rrd:  # no final .rrd without its final .mcap
                self.rrd_path.unlink(missing_ok=True)
            self.abort()
            raise
        self._state = "finished"
        self._mcap = self._rerun = None

    def abort(self) -> None:
        """Stop and delete the partial files. No effect on a finished or aborted recorder."""
        if self._state != "open":
            return
        self._state = "aborted"
        self._ticks = []
        for sink in (self._mcap, self._rerun):
            if sink is not None:
                try:
                    sink.close()
                except Exception:  # noqa: BLE001 - closing is best effort; the files go anyway
                    pass
        self._mcap = self._rerun = None
        for path in (self.mcap_path, self.rrd_path):
            if path is not None:
                partial_path(path).unlink(missing_ok=True)

    def __enter__(self) -> TrialRecorder:
        return self

    def __exit__(self, exc_type, exc, traceback) -> bool:
        if exc_type is not None:
            self.abort()
        elif self._state == "open":
            self.finish()
        return False
