"""One recorder per trial: ticks in, an MCAP log and (unless its path is None) a Rerun recording out.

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
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from contract.files import PARTIAL_SUFFIX
from contract.vocabulary import ARM_EVERY_TICKS

from .mcap_sink import McapSink
from .rerun_sink import RerunSink
from .ticks import Tick, TickBlock

__all__ = ["CHUNK_TICKS", "Tick", "TickBlock", "TrialRecorder", "partial_path"]

CHUNK_TICKS = 1000  # ticks per MCAP chunk and per Rerun send: 1 s of simulation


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
    spawn: the gRPC URL of a live Rerun viewer to stream to as well (None: none), with or without
        an ``rrd_path``.
    chunk_ticks: ticks per MCAP chunk and per Rerun send (also what a crash can lose).
    scene_every: the Foxglove arm is logged every scene_every-th tick (10 -> 100 Hz at 1 kHz).
    records: further MCAP metadata records written with ``trial`` (name -> record), e.g. ``stability``.
    """

    def __init__(self, mcap_path: Path, rrd_path: Path | None, metadata: Mapping[str, Any],
                 geometry: Mapping[str, Any], *, spawn: str | None = None, chunk_ticks: int = CHUNK_TICKS,
                 scene_every: int = ARM_EVERY_TICKS, records: Mapping[str, Mapping[str, Any]] | None = None) -> None:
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
                                               environment, scene_every=scene_every, records=records)
        self._rerun: RerunSink | None = None
        if self.rrd_path is not None or spawn is not None:
            try:
                self._rerun = RerunSink(None if self.rrd_path is None else partial_path(self.rrd_path),
                                        trial_id, environment, live=spawn)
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
            if self.rrd_path is not None:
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
                try:
                    partial_path(path).unlink(missing_ok=True)
                except OSError:  # a directory that became unwritable: the error that aborted us is the news
                    pass

    def __enter__(self) -> TrialRecorder:
        return self

    def __exit__(self, exc_type, exc, traceback) -> bool:
        if exc_type is not None:
            self.abort()
        elif self._state == "open":
            self.finish()
        return False
