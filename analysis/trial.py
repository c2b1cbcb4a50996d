"""One trial as the metric functions see it: its decoded topics, its ``trial`` record (read
through the contract), its index row and the state of its log file.

Conventions (docs/log-format.md): world frame, Y horizontal, Z up, theta about +X; SI units.
"The last 0.5 s" is the samples with t > t_last - 0.5 s of that topic. A *steady* metric (one over
the last 0.5 s) needs a log that reaches the trial's planned end (``trajectory.duration_s`` less
10 ms); a log that stops earlier (a diverged or unfinished trial) gives it null.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from contract import records

from .registry import METRICS, NotApplicable, Null, Unavailable

STEADY_WINDOW_S = 0.5
END_TOLERANCE_S = 0.01


@dataclass
class Trial:
    """A trial's decoded log and bookkeeping. ``log`` is the state of its file: ``complete``,
    ``partial`` (a ``.mcap.partial``: still running or killed), ``damaged`` (final name, not
    intact), ``unreadable`` or ``missing``."""

    trial_id: str
    topics: dict[str, pl.DataFrame]
    metadata: dict[str, Any]
    index_row: dict[str, Any] | None
    log: str
    problems: list[str] = field(default_factory=list)
    outcome: dict[str, Any] | None = None  # the log's own record of how the trial ended
    stability: dict[str, Any] | None = None  # the log's ``stability`` record: the predicted margin and mode
    _memo: dict[Any, Any] = field(default_factory=dict, repr=False)

    # metadata and parameters
    def meta(self, *keys: str) -> Any:
        """``metadata[k0][k1]...`` of the ``trial`` record, read through the contract: the record
        adapted to this version and its section ``k0`` checked against its schema. A record, section
        or key that is missing or ill-typed is Unavailable naming it, never a default."""
        if "record" not in self._memo:
            try:
                self._memo["record"] = records.adapt(self.metadata) if self.metadata else None
            except records.RecordError as error:
                self._memo["record"] = error
        record = self._memo["record"]
        if record is None:
            raise Unavailable("metadata record 'trial' missing")
        if isinstance(record, records.RecordError):
            raise Unavailable(str(record))
        section = self._memo.get(("section", keys[0]))
        if section is None:  # checked once per trial: a schema check costs more than most metrics
            try:
                section = records.checked_section(record, keys[0])
            except records.RecordError as error:
                section = error
            self._memo[("section", keys[0])] = section
        if isinstance(section, records.RecordError):
            raise Unavailable(str(section))
        value: Any = section
        for i, key in enumerate(keys[1:], start=2):
            if not isinstance(value, dict) or value.get(key) is None:
                raise Unavailable(f"metadata {'.'.join(keys[:i])} missing")
            value = value[key]
        return value

    def param(self, name: str) -> Any:
        """A TrialParams field: from the log's ``params`` (checked), else from the index row."""
        try:
            value = self.meta("params", name)
        except Unavailable as error:
            if self.index_row is not None and self.index_row.get(name) is not None:
                return self.index_row[name]
            raise Unavailable(f"parameter {name} in neither the log's metadata ({error.reason}) nor "
                              "the index") from None
        return value

    @property
    def scene(self) -> str:
        try:
            kind = self.meta("scene", "kind")
        except Unavailable:
            kind = self.param("scene")
        return str(kind)

    def absent(self, what: str) -> Null:
        """The Null for an event that is not in the log: NotApplicable for a log that is whole,
        Unavailable for one that may have been cut before the event (partial or damaged)."""
        if self.log in ("partial", "damaged"):
            return Unavailable(f"{what} in the {self.log} log")
        return NotApplicable(what)

    def require_scene(self, kind: str) -> None:
        if self.scene != kind:
            raise NotApplicable(f"{kind} scene only")

    # signals
    def topic(self, name: str) -> pl.DataFrame:
        frame = self.topics.get(name)
        if frame is None or frame.height == 0:
            if self.log in ("missing", "unreadable"):
                raise Unavailable(f"no readable log ({self.log})")
            raise Unavailable(f"topic {name} missing from the log")
        return frame

    def column(self, topic: str, name: str, frame: pl.DataFrame | None = None) -> np.ndarray:
        frame = self.topic(topic) if frame is None else frame
        if name not in frame.columns:
            raise Unavailable(f"field {name} missing from {topic}")
        series = frame[name]
        if series.dtype == pl.Boolean:
            return series.fill_null(False).to_numpy()
        return series.cast(pl.Float64).to_numpy()

    def joined(self, a: str, b: str) -> pl.DataFrame:
        """Topics a and b on their common sample times; b's columns get suffix ``_b``."""
        return self.topic(a).join(self.topic(b), on="t", how="inner", suffix="_b")

    def require_full_length(self, frame: pl.DataFrame, topic: str) -> None:
        """Unavailable unless ``frame`` reaches the trial's planned end (steady metrics)."""
        t_last = float(frame["t"][-1])
        try:
            duration = float(self.meta("trajectory", "duration_s"))
        except Unavailable:
            self.problems.append("metadata trajectory.duration_s missing: steady state taken "
                                 "at the end of the log")
            return
        if t_last < duration - END_TOLERANCE_S:
            raise Unavailable(f"{topic} ends at t = {t_last:.3f} s, before the trial's end "
                              f"({duration:.3f} s): no steady state")

    def steady_mask(self, frame: pl.DataFrame, topic: str) -> np.ndarray:
        """Which samples of a full-length ``frame`` are in its last STEADY_WINDOW_S."""
        self.require_full_length(frame, topic)
        t = frame["t"].to_numpy()
        return t > t[-1] - STEADY_WINDOW_S

    def last_window(self, frame: pl.DataFrame, topic: str) -> pl.DataFrame:
        """The samples of the last STEADY_WINDOW_S of a full-length ``frame``."""
        return frame.filter(self.steady_mask(frame, topic))

    def compute(self, name: str) -> Any:
        """A metric's value, or the Null that says why there is none (memoised)."""
        if name not in self._memo:
            try:
                self._memo[name] = METRICS[name].function(self)
            except Null as null:
                self._memo[name] = null
        return self._memo[name]

    def value(self, name: str) -> Any:
        """Another metric's value, for a metric that depends on it; its Null propagates, with
        the dependency named."""
        result = self.compute(name)
        if isinstance(result, Null):
            reason = result.reason
            raise type(result)(reason if reason.startswith("needs ") else f"needs {name}: {reason}")
        return result

    # task description
    def force_axes(self) -> list[bool]:
        axes = self.meta("task", "force_axes")
        if not (isinstance(axes, list) and len(axes) == 3):
            raise Unavailable(f"metadata task.force_axes is not 3 booleans: {axes!r}")
        return [bool(a) for a in axes]

    def push_axis(self) -> int:
        """The task's force direction: the approach axis if it is force-controlled (plate: y),
        else the first force axis (peg: z)."""
        axes = self.force_axes()
        approach = self.meta("task", "approach_axis")
        return approach if axes[approach] else axes.index(True)
