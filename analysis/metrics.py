"""Per-trial metrics from the logs alone: DESIGN.md's ``metrics.parquet``, one row per trial.

Every column is one function below, registered with ``@metric(name, unit, dtype)`` in
``METRICS`` (name -> ``Metric``: the function, its unit and its definition text, which is the
function's docstring and what the report prints). A function takes a ``Trial`` (the decoded
topics, the ``trial`` metadata record, the index row) and returns the value, or raises

- ``NotApplicable(reason)``: the metric has no meaning here (insertion time on the plate, a
  switch time for a law without a selection switch): null;
- ``Unavailable(reason)``: it would apply, but a topic, field or metadata key it needs is
  missing, or the log ends too early: null.

Both reasons are kept in the row (columns ``unavailable`` and ``not_applicable``).

Conventions (DESIGN.md): world frame, Y horizontal, Z up, theta about +X; SI units. ``/contact``
is the wrench the environment exerts on the tool, so the paper's F_e (what the tool exerts on the
environment) is ``-/contact``. "The last 0.5 s" is the samples with t > t_last - 0.5 s of that
topic. A *steady* metric (one over the last 0.5 s) needs a log that reaches the trial's planned end
(``trajectory.duration_s`` less 10 ms); a log that stops earlier (a diverged or unfinished trial)
gives it null.

``compute_metrics(rundir)`` analyses every trial of ``RUNDIR/index.parquet`` and every log under
``RUNDIR/trials`` (``<id>.mcap``, or ``<id>.mcap.partial`` while a trial runs or after it was
killed), tolerating damaged and missing logs, and writes ``RUNDIR/metrics.parquet`` atomically.
Rows whose log (size, mtime), index entry and this code are unchanged are reused from the
previous ``metrics.parquet`` (see ``cache_key``).

Imports numpy, polars, orjson and the standard library only (and ``analysis.logs``).
"""

from __future__ import annotations

import hashlib
import inspect
import math
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import polars as pl

from contract import records
from contract.files import MCAP_SUFFIX, read_parquet, write_atomically

from .logs import LogError, read_trial

# --- parameters of the definitions (stated in the docstrings that use them) ---------------------
STEADY_WINDOW_S = 0.5
END_TOLERANCE_S = 0.01
DEPTH_TOLERANCE_M = 1.0e-3
ALIGNED_DEG = 0.2
SWITCH_SETTLE_S = 0.2
SWITCH_MIN_SPAN_S = 0.5
LOSS_MIN_GAP_S = 0.005
PLATE_FORCE_TOLERANCE = 0.2
PLATE_FORCE_FLOOR_N = 1.0
S_EPS = 1e-9
PARALLEL_MIN_LOGS = 8

#: The topics any metric reads (the others are not decoded).
TOPICS = ("/ee", "/ee_desired", "/ee_reference", "/contact", "/selection")
AXES = ("y", "z", "theta")
PARTIAL_SUFFIX = MCAP_SUFFIX + ".partial"


class Null(Exception):
    """The metric's value is null; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class NotApplicable(Null):
    """The metric does not apply to this trial (a scene or a law it is not defined for)."""


class Unavailable(Null):
    """The metric applies but cannot be computed: missing topic, field, metadata or log time."""


@dataclass(frozen=True)
class Metric:
    name: str
    unit: str
    dtype: Any
    function: Callable[[Trial], Any]

    @property
    def definition(self) -> str:
        """The function's docstring, reflowed (a line break kept before ``peg:`` / ``plate:``
        only): what the report prints."""
        text = inspect.cleandoc(self.function.__doc__ or "").replace("``", "`")
        lines = []
        for line in text.splitlines():
            if lines and not line.startswith(("peg:", "plate:")):
                lines[-1] += " " + line.strip()
            else:
                lines.append(line.strip())
        return "\n".join(lines)


METRICS: dict[str, Metric] = {}


def metric(name: str, unit: str, dtype: Any) -> Callable[[Callable], Callable]:
    """Register a metric function under ``name`` (a metrics.parquet column)."""

    def register(function: Callable) -> Callable:
        if name in METRICS:
            raise ValueError(f"metric {name!r} defined twice")
        METRICS[name] = Metric(name, unit, dtype, function)
        return function

    return register


# --- one trial, as the metric functions see it ---------------------------------------------------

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
    _memo: dict[str, Any] = field(default_factory=dict, repr=False)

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
        try:
            value: Any = records.checked_section(record, keys[0])
        except records.RecordError as error:
            raise Unavailable(str(error)) from None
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

    def last_window(self, frame: pl.DataFrame, topic: str) -> pl.DataFrame:
        """The samples of the last STEADY_WINDOW_S of a full-length ``frame``."""
        self.require_full_length(frame, topic)
        t_last = float(frame["t"][-1])
        return frame.filter(pl.col("t") > t_last - STEADY_WINDOW_S)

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


# --- identity columns ----------------------------------------------------------------------------

@metric("trial_id", "", pl.Utf8)
def trial_id(tr: Trial) -> str:
    """The trial's id: the index's ``trial_id``; for a log the index does not name, its file name
    less ``.mcap`` / ``.mcap.partial`` (the runner names each log after its trial)."""
    return tr.trial_id


@metric("controller", "", pl.Utf8)
def controller(tr: Trial) -> str:
    """The control law's id (DESIGN.md's controller table), from the trial's parameters."""
    return str(tr.param("controller"))


@metric("scene", "", pl.Utf8)
def scene(tr: Trial) -> str:
    """``peg`` or ``plate``: metadata ``scene.kind``, else the parameters' ``scene``."""
    return tr.scene


@metric("clearance_mm", "mm", pl.Float64)
def clearance_mm(tr: Trial) -> float:
    """Bore diameter minus peg diameter (Table 2), mm: metadata ``scene.clearance_mm``, else the
    parameter. Peg only."""
    tr.require_scene("peg")
    try:
        return float(tr.meta("scene", "clearance_mm"))
    except Unavailable:
        return float(tr.param("clearance_mm"))


@metric("tilt_deg", "deg", pl.Float64)
def tilt_deg(tr: Trial) -> float:
    """The plate's initial tilt relative to the wall, deg: metadata ``scene.tilt_deg``, else the
    parameter. Plate only."""
    tr.require_scene("plate")
    try:
        return float(tr.meta("scene", "tilt_deg"))
    except Unavailable:
        return float(tr.param("tilt_deg"))


@metric("seed", "", pl.Int64)
def seed(tr: Trial) -> int:
    """The trial's random seed (sensor noise), from the parameters."""
    return int(tr.param("seed"))


@metric("status", "", pl.Utf8)
def status(tr: Trial) -> str:
    """How the trial ended, from the index (else from the log's ``outcome`` record): ``ok`` (ran
    its course), ``diverged`` (left the safe envelope: runaway, protective stop, a controller fault
    held; see ``reason``) or ``error`` (the software failed). A log with neither: ``partial`` for
    a ``.mcap.partial`` (running or killed), else ``unindexed``."""
    if tr.index_row is not None and tr.index_row.get("status"):
        return str(tr.index_row["status"])
    if tr.outcome is not None and tr.outcome.get("status"):
        return str(tr.outcome["status"])
    return "partial" if tr.log == "partial" else "unindexed"


# --- outcome ---------------------------------------------------------------------------------------

def _sensor_range(tr: Trial) -> tuple[float, float, float]:
    return tuple(float(v) for v in tr.meta("sensor", "range"))  # type: ignore[return-value]


@metric("success", "", pl.Boolean)
def success(tr: Trial) -> bool:
    """Whether the task was done, judged at the end of a trial that ran to its end
    (status ``ok`` or an unindexed complete log; a ``diverged`` or ``error`` trial is False; an
    unfinished log is null).
    peg: the TCP (peg tip) ends within 1.0 mm of the desired path's end in Y
    (``trajectory.end[0]``, itself 0.5 mm short of the bore's bottom: full depth), i.e.
    y(t_last) >= end_y - 1.0 mm, and the contact force never exceeded the wrist sensor's range on
    any axis (max |fy| and max |fz| of ``/contact`` below the metadata's ``sensor.range``: the
    JR3's Table 1 ranges, 100 and 200 N).
    plate: |final_tilt_deg| < 0.2 deg, ``in_contact`` on every sample of the last 0.5 s, and
    steady_force_error_n <= 20 % of |F_d| along the push axis (1 N if F_d = 0)."""
    state = tr.value("status")
    if state in ("diverged", "error"):
        return False
    if state not in ("ok", "unindexed"):
        raise Unavailable(f"trial not finished (status {state})")
    if tr.log != "complete":
        raise Unavailable(f"the log is not whole (log {tr.log})")
    if tr.scene == "peg":
        ee = tr.topic("/ee")
        end_y = float(tr.meta("trajectory", "end")[0])
        y = tr.column("/ee", "y", ee)
        if not np.isfinite(y[-1]):
            return False
        contact = tr.topic("/contact")
        fy = np.abs(tr.column("/contact", "fy", contact))
        fz = np.abs(tr.column("/contact", "fz", contact))
        limit = _sensor_range(tr)
        in_range = bool(np.nanmax(fy) < limit[0] and np.nanmax(fz) < limit[1])
        return bool(y[-1] >= end_y - DEPTH_TOLERANCE_M) and in_range
    aligned = abs(tr.value("final_tilt_deg")) < ALIGNED_DEG
    contact = tr.topic("/contact")
    window = tr.last_window(contact, "/contact")
    held = bool(tr.column("/contact", "in_contact", window).all())
    f_d = float(tr.meta("trajectory", "force")[tr.push_axis()])
    tolerance = PLATE_FORCE_TOLERANCE * abs(f_d) if f_d != 0 else PLATE_FORCE_FLOOR_N
    return bool(aligned and held and tr.value("steady_force_error_n") <= tolerance)


@metric("contact_onset_s", "s", pl.Float64)
def contact_onset_s(tr: Trial) -> float:
    """Simulation time of the first ``/contact`` sample with ``in_contact`` true, s. Null if the
    tool never touched."""
    contact = tr.topic("/contact")
    touching = tr.column("/contact", "in_contact", contact)
    if not touching.any():
        raise tr.absent("never in contact")
    return float(contact["t"][int(np.argmax(touching))])


@metric("insertion_time_s", "s", pl.Float64)
def insertion_time_s(tr: Trial) -> float:
    """Peg only. Time from contact onset to the first ``/ee`` sample at full depth,
    y >= trajectory.end[0] - 1.0 mm, s. For a peg that never touches, from the tip crossing the
    entry face (y >= scene.entry_y_m). Null if full depth is never reached."""
    tr.require_scene("peg")
    ee = tr.topic("/ee")
    t, y = ee["t"].to_numpy(), tr.column("/ee", "y", ee)
    end_y = float(tr.meta("trajectory", "end")[0])
    deep = np.nan_to_num(y, nan=-np.inf) >= end_y - DEPTH_TOLERANCE_M
    if not deep.any():
        raise tr.absent("full depth never reached")
    t_deep = float(t[int(np.argmax(deep))])
    try:
        start = tr.value("contact_onset_s")
    except NotApplicable:
        entered = np.nan_to_num(y, nan=-np.inf) >= float(tr.meta("scene", "entry_y_m"))
        start = float(t[int(np.argmax(entered))])
    return t_deep - start


@metric("peak_contact_force_n", "N", pl.Float64)
def peak_contact_force_n(tr: Trial) -> float:
    """Largest in-plane contact force over the whole log, max_t sqrt(fy^2 + fz^2) of ``/contact``
    (the true environment force on the tool), N. 0 for a tool that never touched."""
    contact = tr.topic("/contact")
    magnitude = np.hypot(tr.column("/contact", "fy", contact), tr.column("/contact", "fz", contact))
    if np.all(np.isnan(magnitude)):
        raise Unavailable("/contact fy, fz are all null")
    return float(np.nanmax(magnitude))


@metric("reference_shift_z_m", "m", pl.Float64)
def reference_shift_z_m(tr: Trial) -> float:
    """Median over the last 0.5 s of z_r - z_d, ``/ee_reference`` z minus ``/ee_desired`` z at
    the same sample times, m: how far above the original path the tracked reference ends
    (section 3.2.2's "about 1.4 cm"). 0 for laws without a reference of their own (X_r = X_d).
    Steady: needs the log to reach the trial's end."""
    both = tr.joined("/ee_reference", "/ee_desired")
    if both.height == 0:
        raise Unavailable("/ee_reference and /ee_desired share no sample times")
    window = tr.last_window(both, "/ee_reference")
    z_r = tr.column("/ee_reference", "z", window)
    z_d = tr.column("/ee_desired", "z_b", window)
    return float(np.nanmedian(z_r - z_d))


def _switch_signal(tr: Trial) -> tuple[np.ndarray, np.ndarray]:
    """(t, s over the force axes) of ``/selection``: the rows of S the switch changes."""
    selection = tr.topic("/selection")
    axes = [i for i, f in enumerate(tr.force_axes()) if f]
    s = np.column_stack([tr.column("/selection", f"s{i}", selection) for i in axes])
    return selection["t"].to_numpy(), s


@metric("switch_time_s", "s", pl.Float64)
def switch_time_s(tr: Trial) -> float:
    """Start of the selection switch: the first ``/selection`` sample at which any entry of
    diag S on a force axis (``task.force_axes``) is below 1, s. Null for a law whose S stays 1
    (no switch)."""
    t, s = _switch_signal(tr)
    switching = np.any(s < 1.0 - S_EPS, axis=1)
    if not switching.any():
        raise tr.absent("no selection switch (S stays 1 on the force axes)")
    return float(t[int(np.argmax(switching))])


@metric("switch_transient_n", "N", pl.Float64)
def switch_transient_n(tr: Trial) -> float:
    """Peak in-plane contact force sqrt(fy^2 + fz^2) of ``/contact`` from the switch's start
    (switch_time_s) to 0.2 s after the later of (a) the switch's completion and (b) 0.5 s after
    its start, N. The switch completes at the first sample at or after its start at which S on
    the force axes equals its final logged value. (b) gives an abrupt switch the same 0.7 s
    window as the paper's 5-step one (at most 0.5 s at the default 0.1 s a step), so the two are
    compared over equal spans. Null if there is no switch."""
    t_start = tr.value("switch_time_s")
    t, s = _switch_signal(tr)
    final = s[-1]
    after = t >= t_start
    done = after & np.all(np.abs(s - final) <= S_EPS, axis=1)
    t_done = float(t[int(np.argmax(done))]) if done.any() else float(t[-1])
    t_end = max(t_done, t_start + SWITCH_MIN_SPAN_S) + SWITCH_SETTLE_S
    contact = tr.topic("/contact")
    tc = contact["t"].to_numpy()
    inside = (tc >= t_start) & (tc <= t_end)
    if not inside.any():
        raise Unavailable("/contact has no samples in the switch window")
    magnitude = np.hypot(tr.column("/contact", "fy", contact), tr.column("/contact", "fz", contact))
    return float(np.nanmax(magnitude[inside]))


@metric("steady_force_error_n", "N", pl.Float64)
def steady_force_error_n(tr: Trial) -> float:
    """Mean over the last 0.5 s of |F_e,a - F_d,a| along the task's force direction a, N, with
    F_e = -``/contact`` (the force the tool exerts on the environment) and F_d =
    ``trajectory.force``. a is the approach axis if it is force-controlled (plate: y, F_d = the
    push force), else the first force axis (peg: z, F_d = 0: the lateral force the bore takes).
    Steady: needs the log to reach the trial's end."""
    axis = tr.push_axis()
    if axis == 2:
        raise NotApplicable("the force direction is a moment axis")
    f_d = float(tr.meta("trajectory", "force")[axis])
    contact = tr.topic("/contact")
    window = tr.last_window(contact, "/contact")
    f_e = -tr.column("/contact", ("fy", "fz")[axis], window)
    return float(np.nanmean(np.abs(f_e - f_d)))


@metric("max_penetration_m", "m", pl.Float64)
def max_penetration_m(tr: Trial) -> float:
    """Deepest penetration of the tool into the environment over the log, max of ``/contact``
    max_penetration, m (0 for a tool that never touched)."""
    values = tr.column("/contact", "max_penetration")
    if np.all(np.isnan(values)):
        raise Unavailable("/contact max_penetration is all null")
    return float(np.nanmax(values))


@metric("tracking_rmse_m", "m", pl.Float64)
def tracking_rmse_m(tr: Trial) -> float:
    """Free-space tracking error: sqrt(mean((y - y_d)^2 + (z - z_d)^2)) over the ``/ee`` and
    ``/ee_desired`` samples with t < contact_onset_s (all samples if the tool never touched), m.
    Null if contact is made at the first sample."""
    both = tr.joined("/ee", "/ee_desired")
    try:
        onset = tr.value("contact_onset_s")
        both = both.filter(pl.col("t") < onset)
    except NotApplicable:
        pass
    if both.height == 0:
        raise NotApplicable("no free-space samples before contact")
    dy = tr.column("/ee", "y", both) - tr.column("/ee_desired", "y_b", both)
    dz = tr.column("/ee", "z", both) - tr.column("/ee_desired", "z_b", both)
    return float(math.sqrt(np.nanmean(dy * dy + dz * dz)))


@metric("alignment_time_s", "s", pl.Float64)
def alignment_time_s(tr: Trial) -> float:
    """Plate only. Time from contact onset until the plate is parallel to the wall for good:
    t_a - contact_onset_s, where t_a is the first ``/ee`` sample at or after onset from which
    |theta| < 0.2 deg holds on every later sample (the wall's face is vertical, so theta = 0 is
    parallel), s. 0 if already aligned at onset. Null if |theta| >= 0.2 deg at the end or the
    tool never touched. Steady: needs the log to reach the trial's end."""
    tr.require_scene("plate")
    onset = tr.value("contact_onset_s")
    ee = tr.topic("/ee")
    tr.require_full_length(ee, "/ee")
    t = ee["t"].to_numpy()
    theta = tr.column("/ee", "theta", ee)
    off = ~(np.abs(np.degrees(theta)) < ALIGNED_DEG)  # NaN counts as not aligned
    after = t >= onset
    bad = np.flatnonzero(off & after)
    if bad.size and bad[-1] == len(t) - 1:
        raise tr.absent(f"|theta| >= {ALIGNED_DEG} deg at the end")
    if not bad.size:
        return 0.0
    return float(t[bad[-1] + 1] - onset)


@metric("final_tilt_deg", "deg", pl.Float64)
def final_tilt_deg(tr: Trial) -> float:
    """Plate only. Mean of ``/ee`` theta over the last 0.5 s, deg (signed; 0 = parallel to the
    wall). Steady: needs the log to reach the trial's end."""
    tr.require_scene("plate")
    ee = tr.topic("/ee")
    window = tr.last_window(ee, "/ee")
    return float(np.degrees(np.nanmean(tr.column("/ee", "theta", window))))


@metric("contact_losses", "", pl.Int64)
def contact_losses(tr: Trial) -> int:
    """Number of times contact was lost after first contact: runs of ``in_contact`` false that
    follow a true sample and last >= 5 ms, the run's length being the time from its first false
    sample to the next true one (for a run reaching the end of the log: to t_last plus one sample
    interval). Shorter gaps (chatter of the contact solver) are ignored. Null if never in
    contact."""
    contact = tr.topic("/contact")
    touching = tr.column("/contact", "in_contact", contact)
    if not touching.any():
        raise tr.absent("never in contact")
    t = contact["t"].to_numpy()
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    first = int(np.argmax(touching))
    x = touching[first:].astype(np.int8)
    tt = t[first:]
    starts = np.flatnonzero(np.diff(x) == -1) + 1  # first false sample of each gap
    ends = np.flatnonzero(np.diff(x) == 1) + 1  # first true sample after a gap
    losses = 0
    for a in starts:
        later = ends[ends > a]
        length = (tt[later[0]] - tt[a]) if later.size else (tt[-1] - tt[a] + dt)
        if length >= LOSS_MIN_GAP_S - 1e-9:
            losses += 1
    return losses


DESIGN_COLUMNS = (
    "trial_id", "controller", "scene", "clearance_mm", "tilt_deg", "seed", "status", "success",
    "contact_onset_s", "insertion_time_s", "peak_contact_force_n", "reference_shift_z_m",
    "switch_time_s", "switch_transient_n", "steady_force_error_n", "max_penetration_m",
    "tracking_rmse_m", "alignment_time_s", "final_tilt_deg", "contact_losses",
)
if tuple(METRICS) != DESIGN_COLUMNS:
    raise RuntimeError("METRICS must register DESIGN.md's columns, in order")

#: Columns beyond DESIGN's: parameters the claims need, and the row's bookkeeping.
EXTRA_COLUMNS: dict[str, Any] = {
    "label": pl.Utf8, "friction": pl.Boolean, "sensor_noise_n": pl.Float64,
    "env_stiffness_n_per_m": pl.Float64, "misalignment_mm": pl.Float64,
    "model_mass_scale": pl.Float64, "gain_set": pl.Utf8, "gains": pl.Utf8,
    "reason": pl.Utf8, "log": pl.Utf8, "log_file": pl.Utf8, "problems": pl.Utf8,
    "unavailable": pl.Utf8, "not_applicable": pl.Utf8, "software": pl.Utf8, "cache_key": pl.Utf8,
}
SCHEMA: dict[str, Any] = {**{m.name: m.dtype for m in METRICS.values()}, **EXTRA_COLUMNS}
_EXTRA_PARAMS = ("label", "friction", "sensor_noise_n", "env_stiffness_n_per_m",
                 "misalignment_mm", "model_mass_scale", "gain_set")


def evaluate(tr: Trial) -> dict[str, Any]:
    """Every metric of one trial: the metrics.parquet row (with the extra columns)."""
    row: dict[str, Any] = {}
    unavailable: list[str] = []
    not_applicable: list[str] = []
    for name in METRICS:
        result = tr.compute(name)
        row[name] = None if isinstance(result, Null) else result
        if isinstance(result, Unavailable):
            unavailable.append(f"{name}: {result.reason}")
        elif isinstance(result, NotApplicable):
            not_applicable.append(f"{name}: {result.reason}")
    if tr.log in ("missing", "unreadable"):  # one reason for all, not one per metric
        unavailable = [f"every metric from the log: no readable log ({tr.log})"] if unavailable else []
    for name in _EXTRA_PARAMS:
        try:
            value = tr.param(name)
        except Unavailable:
            value = None
        row[name] = value
    try:  # the trial's gain overrides (JSON), so gain sets can be shown side by side
        row["gains"] = orjson.dumps(tr.param("gains") or {}, option=orjson.OPT_SORT_KEYS).decode()
    except Unavailable:
        row["gains"] = None
    source = tr.index_row if tr.index_row is not None else (tr.outcome or {})
    row["reason"] = str(source.get("reason") or "")
    row["log"] = tr.log
    software = tr.metadata.get("software")
    row["software"] = orjson.dumps(software, option=orjson.OPT_SORT_KEYS).decode() if software else ""
    row["problems"] = "; ".join(dict.fromkeys(tr.problems))
    row["unavailable"] = "; ".join(unavailable)
    row["not_applicable"] = "; ".join(not_applicable)
    return row


# --- a run directory ---------------------------------------------------------------------------

def _code_hash() -> str:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for name in ("metrics.py", "logs.py"):
        digest.update((here / name).read_bytes())
    return digest.hexdigest()[:12]


def _log_state(path: Path | None, complete: bool) -> str:
    if path is None:
        return "missing"
    if path.name.endswith(PARTIAL_SUFFIX):
        return "partial"
    return "complete" if complete else "damaged"


def analyse_trial(trial_id: str, log_path: str | None, index_row: dict | None) -> dict[str, Any]:
    """One metrics row from one log (a module-level function, so a process pool can run it)."""
    path = None if log_path is None else Path(log_path)
    problems: list[str] = []
    topics: dict[str, pl.DataFrame] = {}
    metadata: dict[str, Any] = {}
    outcome = None
    if path is None:
        state = "missing"
        problems.append("no log file")
    else:
        try:
            log = read_trial(path, TOPICS)
            topics, metadata, outcome = log.topics, log.metadata, log.outcome
            state = _log_state(path, log.complete)
            problems += log.problems
        except LogError as error:
            state = "unreadable"
            problems.append(f"log unreadable: {error.reason}")
        if state == "partial":
            problems.insert(0, "log is a .partial file (trial running or killed)")
    tr = Trial(trial_id, topics, metadata, index_row, state, problems, outcome)
    row = evaluate(tr)
    row["log_file"] = "" if path is None else path.name
    return row


@dataclass(frozen=True)
class RunFiles:
    """What a run directory holds: the index rows and the log of each trial."""

    rundir: Path
    index: list[dict[str, Any]]
    logs: dict[str, Path]  # trial_id -> .mcap, else .mcap.partial
    problems: list[str]


class RunDirError(Exception):
    """Not a run directory (missing, or neither an index nor trial logs)."""


def scan_rundir(rundir: str | Path) -> RunFiles:
    """Read the index (if any) and list the logs; RunDirError if there is nothing to analyse."""
    rundir = Path(rundir)
    if not rundir.exists():
        raise RunDirError(f"no such run directory: {rundir}")
    if not rundir.is_dir():
        raise RunDirError(f"not a directory: {rundir}")
    problems: list[str] = []
    index: list[dict[str, Any]] = []
    index_path = rundir / "index.parquet"
    if index_path.exists():
        try:
            frame = read_parquet(index_path)
            if "trial_id" not in frame.columns:
                raise ValueError("no trial_id column")
            index = frame.to_dicts()
        except Exception as error:  # noqa: BLE001 - a bad index is reported; the logs still count
            problems.append(f"index.parquet unreadable ({type(error).__name__}: {error}); "
                            "analysed the logs alone")
    trials_dir = rundir / "trials"
    logs: dict[str, Path] = {}
    if trials_dir.is_dir():
        for path in sorted(trials_dir.iterdir()):
            name = path.name
            if name.endswith(PARTIAL_SUFFIX):
                logs.setdefault(name[: -len(PARTIAL_SUFFIX)], path)
            elif name.endswith(MCAP_SUFFIX):
                logs[name[: -len(MCAP_SUFFIX)]] = path  # a final name wins over a .partial
    if not index_path.exists() and not logs:
        raise RunDirError(f"{rundir} has neither index.parquet nor trial logs in trials/")
    if not index_path.exists():
        problems.append("no index.parquet: analysed the logs alone")
    return RunFiles(rundir, index, logs, problems)


def _jobs(files: RunFiles) -> list[tuple[str, str | None, dict | None]]:
    seen: set[str] = set()
    jobs = []
    for row in files.index:
        trial = str(row["trial_id"])
        if trial in seen:
            continue
        seen.add(trial)
        log = files.logs.get(trial)
        jobs.append((trial, None if log is None else str(log), row))
    for trial, log in files.logs.items():
        if trial not in seen:
            jobs.append((trial, str(log), None))
    return jobs


def _cache_key(log_path: str | None, index_row: dict | None, code: str) -> str:
    if log_path is None:
        stat = "none"
    else:
        try:
            st = os.stat(log_path)
            stat = f"{Path(log_path).name}:{st.st_size}:{st.st_mtime_ns}"
        except OSError:
            stat = "gone"
    entry = "" if index_row is None else f"{index_row.get('status')}|{index_row.get('reason')}"
    return hashlib.sha1(f"{code}|{stat}|{entry}".encode()).hexdigest()[:16]


def _previous(path: Path) -> dict[str, dict[str, Any]]:
    try:
        frame = read_parquet(path)
    except Exception:  # noqa: BLE001 - no usable cache: recompute
        return {}
    if "cache_key" not in frame.columns or set(SCHEMA) - set(frame.columns):
        return {}
    return {row["cache_key"]: row for row in frame.select(list(SCHEMA)).to_dicts()}


def frame_of(rows: list[dict[str, Any]]) -> pl.DataFrame:
    """Rows as a DataFrame with metrics.parquet's schema (DESIGN columns first)."""
    columns = {name: [row.get(name) for row in rows] for name in SCHEMA}
    return pl.DataFrame(columns, schema=SCHEMA)


def _analyse_in_pool(jobs: list[tuple], n_workers: int) -> list[dict[str, Any]] | None:
    """analyse_trial over jobs in spawned processes; None if the pool cannot run."""
    import multiprocessing
    import sys
    from concurrent.futures.process import BrokenProcessPool

    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    if main_file is not None and not os.path.exists(main_file):
        return None  # spawn re-imports __main__ from its file: "<stdin>" cannot be
    try:
        with ProcessPoolExecutor(n_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            return list(pool.map(analyse_trial, *zip(*jobs),
                                 chunksize=max(1, len(jobs) // (4 * n_workers))))
    except (BrokenProcessPool, OSError):
        return None


def compute_metrics(rundir: str | Path, *, workers: int | None = None,
                    use_cache: bool = True) -> pl.DataFrame:
    """Metrics of every trial of a run directory; writes ``RUNDIR/metrics.parquet``.

    workers: processes reading logs in parallel (spawned; default: the CPU count; 1: in this
    process). Fewer than ``PARALLEL_MIN_LOGS`` logs to read are read in this process (a worker's
    start-up, ~0.5 s, costs more than the ~40 ms a log takes); if the pool cannot start (e.g. a
    ``__main__`` read from stdin cannot be re-imported by spawn), reading falls back to serial.
    use_cache: reuse rows of an earlier metrics.parquet whose log file (name, size, mtime), index
    entry and analysis code are unchanged.
    Raises RunDirError if ``rundir`` is not a run directory.
    """
    files = scan_rundir(rundir)
    out_path = files.rundir / "metrics.parquet"
    code = _code_hash()
    previous = _previous(out_path) if use_cache else {}
    jobs = _jobs(files)
    keys = [_cache_key(log, row, code) for _trial, log, row in jobs]
    rows: list[dict[str, Any] | None] = [previous.get(key) for key in keys]
    todo = [i for i, row in enumerate(rows) if row is None]
    n_workers = min(max(1, workers or os.cpu_count() or 1), len(todo))
    results = None
    if n_workers > 1 and len(todo) >= PARALLEL_MIN_LOGS:
        results = _analyse_in_pool([jobs[i] for i in todo], n_workers)
    if results is None:
        results = [analyse_trial(*jobs[i]) for i in todo]
    for i, result in zip(todo, results):
        rows[i] = result
    for key, row in zip(keys, rows):
        row["cache_key"] = key  # type: ignore[index]
    frame = frame_of(rows)  # type: ignore[arg-type]
    write_atomically(out_path, frame.write_parquet)
    return frame


def definitions_table() -> list[dict[str, str]]:
    """The registry as rows (name, unit, definition) for the report."""
    return [{"name": m.name, "unit": m.unit, "definition": m.definition} for m in METRICS.values()]

