"""(Around 400 lines: one function per column, each docstring its definition in the report.)

The metrics: ``metrics.parquet``'s columns, one function each, registered with ``@metric``
(``registry.py``), computed from one ``Trial`` (``trial.py``). ``/contact`` is the wrench the
environment exerts on the tool, so the paper's F_e (what the tool exerts on the environment) is
``-/contact``. ``evaluate(trial)`` makes a trial's whole row; ``pipeline.py`` runs it over a run
directory.

Imports numpy, polars, orjson, the contract and the standard library only.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson
import polars as pl

from .registry import METRICS, NotApplicable, Null, Unavailable, metric
from .trial import Trial

# --- parameters of the definitions (stated in the docstrings that use them) ---------------------
DEPTH_TOLERANCE_M = 1.0e-3
ALIGNED_DEG = 0.2
SWITCH_SETTLE_S = 0.2
SWITCH_MIN_SPAN_S = 0.5
LOSS_MIN_GAP_S = 0.005
PLATE_FORCE_TOLERANCE = 0.2
PLATE_FORCE_FLOOR_N = 1.0
S_EPS = 1e-9

#: The topics any metric reads (the others are not decoded).
TOPICS = ("/ee", "/ee_desired", "/ee_reference", "/contact", "/selection")
AXES = ("y", "z", "theta")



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
    JR3's Table 1 ranges, 200 N along the tool axis (Y here) and 100 N across it).
    plate: |final_tilt_deg| < 0.2 deg, ``in_contact`` on every sample of the last 0.5 s, and
    steady_force_error_n <= 20 % of |F_d| along the push axis (1 N if F_d = 0)."""
    if tr.scene not in ("peg", "plate"):
        raise NotApplicable(f"no success criterion for scene {tr.scene}")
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


def _contact_magnitude(tr: Trial, contact: pl.DataFrame) -> np.ndarray:
    """sqrt(fy^2 + fz^2) of ``/contact`` samples: the in-plane contact force."""
    return np.hypot(tr.column("/contact", "fy", contact), tr.column("/contact", "fz", contact))


@metric("peak_contact_force_n", "N", pl.Float64)
def peak_contact_force_n(tr: Trial) -> float:
    """Largest in-plane contact force over the whole log, max_t sqrt(fy^2 + fz^2) of ``/contact``
    (the true environment force on the tool), N. 0 for a tool that never touched."""
    magnitude = _contact_magnitude(tr, tr.topic("/contact"))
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


def _switch_span(tr: Trial) -> tuple[float, float]:
    """(start, completion) of the selection switch, s: switch_time_s, and the first ``/selection``
    sample at or after it at which S on the force axes equals its final logged value (the log's
    last sample if it never does)."""
    t_start = tr.value("switch_time_s")
    t, s = _switch_signal(tr)
    done = (t >= t_start) & np.all(np.abs(s - s[-1]) <= S_EPS, axis=1)
    t_done = float(t[int(np.argmax(done))]) if done.any() else float(t[-1])
    return t_start, t_done


@metric("switch_transient_n", "N", pl.Float64)
def switch_transient_n(tr: Trial) -> float:
    """Peak in-plane contact force sqrt(fy^2 + fz^2) of ``/contact`` from the switch's start
    (switch_time_s) to 0.2 s after the later of (a) the switch's completion and (b) 0.5 s after
    its start, N. The switch completes at the first sample at or after its start at which S on
    the force axes equals its final logged value. (b) gives an abrupt switch the same 0.7 s
    window as the paper's 5-step one (at most 0.5 s at the default 0.1 s a step), so the two are
    compared over equal spans. Null if there is no switch."""
    t_start, t_done = _switch_span(tr)
    t_end = max(t_done, t_start + SWITCH_MIN_SPAN_S) + SWITCH_SETTLE_S
    contact = tr.topic("/contact")
    tc = contact["t"].to_numpy()
    inside = (tc >= t_start) & (tc <= t_end)
    if not inside.any():
        raise Unavailable("/contact has no samples in the switch window")
    return float(np.nanmax(_contact_magnitude(tr, contact)[inside]))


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
    try:
        row["software"] = orjson.dumps(tr.meta("software"), option=orjson.OPT_SORT_KEYS).decode()
    except Unavailable:
        row["software"] = ""
    row["problems"] = "; ".join(dict.fromkeys(tr.problems))
    row["unavailable"] = "; ".join(unavailable)
    row["not_applicable"] = "; ".join(not_applicable)
    return row
