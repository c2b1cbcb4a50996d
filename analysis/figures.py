"""The report's figures, drawn with matplotlib's object API on the Agg canvas (no pyplot, no display).

- ``trial_figure``: one trial in the panels of the paper's Figs. 1-5 (``PAPER_FIGURES``): the pose
  X against X_d and X_r, X - X_r, the contact force F_e (= -/contact; plate: and M_x), the joint
  torques and diag S against time, and S and M_x against the TCP's position along the approach
  axis. ``draw_trial`` is the same from a log file, a job for a worker process.
- ``clearance_figure``: peak contact force and insertion time against clearance, per controller.
- ``switch_figure``: the selection switch's contact-force transient per hybrid law and condition.
- ``tilt_figure``: final tilt and alignment time against the initial tilt, per controller.

Each function takes the data (polars frames, decoded logs) and a path, writes one PNG and returns
the path, or None when there is nothing to draw.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import polars as pl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator
from PIL import Image

from contract import records
from contract.files import write_atomically
from contract.vocabulary import CONTROLLER_IDS, JR3_RANGE

from .claims import PAPER_IMPEDANCE
from .logs import LogError, TrialLog, read_trial
from .metrics import TOPICS
from .selection import nominal, ordered

_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
            "#7f7f7f", "#bcbd22", "#17becf")
DPI = 90
SENSOR_SHEAR_N = JR3_RANGE[1]  # the sensor's smaller force range: across the tool axis


def color(controller: str) -> str:
    if controller in CONTROLLER_IDS:
        return _PALETTE[CONTROLLER_IDS.index(controller)]
    return _PALETTE[7 + sum(map(ord, controller)) % 3]


def _recorded(log: TrialLog, section: str, key: str):
    """A value of the log's ``trial`` record, read through the contract, or None if the record
    lacks it: a figure then goes without that guide line (the metrics say why it is missing)."""
    try:
        return records.checked_section(records.adapt(log.metadata), section).get(key)
    except records.RecordError:
        return None


def _save(fig: Figure, path: Path, key: str = "") -> Path:
    """Render with Agg (headless: no pyplot, no window, no global backend change). key: the
    figure's identity, kept in the PNG (``rows_key``)."""
    FigureCanvasAgg(fig)
    write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png",
                                                   metadata={FIGURE_KEY: key} if key else None))
    return path


def remove_unfinished(out: Path) -> None:
    """The temporary files of figures whose writer was killed (``write_atomically``'s own cleanup
    runs only in a process that unwinds)."""
    for tmp in out.glob(".fig_*.png.*.tmp"):
        tmp.unlink(missing_ok=True)


# --- one trial: the paper's Figs. 1-5 --------------------------------------------------------------

#: What a trial figure reads of a log: the metrics' topics and the joint torques.
FIGURE_TOPICS = (*TOPICS, "/joint_state")
#: The paper's figure of each (scene, law), its number and caption (section 3).
PAPER_FIGURES = {
    ("peg", "implicit"): (1, "Implicit control for peg-in-a-hole"),
    ("peg", PAPER_IMPEDANCE): (2, "Impedance control for peg-in-a-hole"),
    ("peg", "hybrid_impedance"): (3, "Hybrid Impedance control for peg-in-a-hole"),
    ("plate", PAPER_IMPEDANCE): (4, "Impedance control for contact stability"),
    ("plate", "hybrid_impedance"): (5, "Hybrid Impedance control for contact stability"),
}
PAPER_LAWS = {scene: tuple(law for (where, law) in PAPER_FIGURES if where == scene)
              for scene in ("peg", "plate")}
AXIS_COLORS = {"y": "#1f77b4", "z": "#d62728", "theta": "#2ca02c"}
JOINT_COLORS = ("#9467bd", "#8c564b", "#17becf")
SIGNAL_STYLES = {"X": dict(ls="-", lw=1.3), "X_d": dict(ls="--", lw=1.0), "X_r": dict(ls=":", lw=1.8)}
SIGNAL_TOPICS = {"X": "/ee", "X_d": "/ee_desired", "X_r": "/ee_reference"}
# thick under thin, so that entries of S at one value stay visible on top of each other
S_STYLES = (dict(lw=4.0, alpha=0.45), dict(lw=2.2, alpha=0.8), dict(lw=1.0, alpha=1.0))
THIN_BINS = 600  # a panel is ~400 px wide: each bin keeps its minimum and maximum
RAD_DEG = 180 / math.pi


def _thin(y: np.ndarray) -> np.ndarray:
    """Indices of y that keep its shape at panel resolution: the first and last samples and each
    bin's minimum and maximum, in time order (a peak is kept; a 7 s log draws ~6 x fewer points)."""
    n = y.size
    k = n // THIN_BINS
    if k < 3:
        return np.arange(n)
    m = k * THIN_BINS
    block = np.nan_to_num(y[:m], nan=0.0).reshape(THIN_BINS, k)
    base = np.arange(THIN_BINS) * k
    pairs = np.sort(np.stack([base + block.argmin(1), base + block.argmax(1)], 1), axis=1).ravel()
    return np.unique(np.concatenate([[0], pairs, np.arange(m, n)]))


def _signal(log: TrialLog, topic: str, column: str, scale: float = 1.0, offset: float = 0.0):
    """(t, (column - offset) * scale) of a topic, as numpy arrays; None if the log lacks it."""
    frame = log.topics.get(topic)
    if frame is None or column not in frame.columns:
        return None
    return frame["t"].to_numpy(), (frame[column].cast(pl.Float64).to_numpy() - offset) * scale


def _line(ax, data, x=None, **style) -> None:
    """A signal (t, values) against t, or against x (values on the same time base)."""
    if data is None or (x is not None and x.size != data[1].size):
        return
    i = _thin(data[1])
    ax.plot((data[0] if x is None else x)[i], data[1][i], **style)


_SYMBOL = {"y": "y", "z": "z", "theta": "θ"}
CONTACT_STYLE = dict(color="0.55", lw=0.8, ls="-.")
SWITCH_STYLE = dict(color="#7f3fbf", lw=0.8, ls=":")
FACE_STYLE = dict(color="0.3", lw=0.6)
MOMENT_STYLE = dict(color="0.2", lw=0.6, alpha=0.8)


class _Panels:
    """One scene's six panels, built once per process and redrawn for each trial (making axes,
    ticks and the key costs more than drawing them). One key for the figure: a colour per
    coordinate (y, z, theta: of X, X - X_r, F_e and S alike), a line style per signal.
    Positions are taken from the environment: on the peg, y from the bore's entry face and z from
    its axis; on the plate, y from the wall's face. Where a plate panel mixes units, the second
    quantity (theta, M_x) has its own axis on the right."""

    def __init__(self, scene: str) -> None:
        self.scene = scene
        plate = scene == "plate"
        fig = self.fig = Figure(figsize=(11.0, 8.2))
        FigureCanvasAgg(fig)
        fig.subplots_adjust(left=0.07, right=0.93, top=0.865, bottom=0.065, hspace=0.34, wspace=0.3)
        axes = fig.subplots(3, 2)
        self.pos, self.err, self.force, self.torque, self.sel, self.along = axes.ravel()
        self.timed = (self.pos, self.err, self.force, self.torque, self.sel)
        for ax in self.timed[1:]:
            ax.sharex(self.pos)
        for ax in axes.ravel():
            ax.tick_params(labelsize=7)
            ax.grid(True, lw=0.3, alpha=0.6)
            ax.yaxis.set_major_locator(MaxNLocator(nbins=5))  # fewer labels: text is the cost
        for ax in (self.pos, self.err, self.force):
            ax.tick_params(labelbottom=False)
        for ax in (self.torque, self.sel):
            ax.set_xlabel("t (s)", fontsize=8)
        face = "the wall face" if plate else "the entry face"
        titles = (
            (self.pos, "pose X, X_d, X_r: " + ("y from the wall face, tilt θ" if plate
                                              else "y from the entry face, z from the bore axis"),
             "y (mm)" if plate else "y, z (mm)"),
            (self.err, "X - X_r: the law's tracking of its reference", "y (mm)" if plate else "y, z (mm)"),
            (self.force, "contact force F_e (the tool's on the environment)" + (" and moment M_x" if plate else ""),
             "F_e (N)"),
            (self.torque, "joint torques", "τ (N m)"),
            (self.sel, "selection S (1: position control, 0: force control)", "diag S"),
            (self.along, "S and M_x against the TCP's position along the approach axis", "diag S"),
        )
        for ax, title, ylabel in titles:
            ax.set_title(title, loc="left", fontsize=8)
            ax.set_ylabel(ylabel, fontsize=8, color=AXIS_COLORS["y"] if plate and ax in (self.pos, self.err) else "k")
        self.tilt = self._twin(self.pos, AXIS_COLORS["theta"], "θ (deg)") if plate else None
        self.err_tilt = self._twin(self.err, AXIS_COLORS["theta"], "θ (deg)") if plate else None
        self.moment = self._twin(self.force, "0.2", "M_x (N m)") if plate else None
        self.along_moment = self._twin(self.along, "0.2", "M_x (N m)")
        self.along.set_xlabel(f"TCP y from {face} (mm)", fontsize=8)
        for ax in (self.sel, self.along):
            ax.set_ylim(-0.08, 1.08)
        self.title = fig.suptitle("", fontsize=10, x=0.07, ha="left", y=0.985)
        # the key in two rows, what is drawn above what marks it; legends fill column by column
        first = [(Line2D([], [], color=AXIS_COLORS[a], lw=2.5), _SYMBOL[a]) for a in ("y", "z", "theta")]
        first += [(Line2D([], [], color="0.25", **style), name) for name, style in SIGNAL_STYLES.items()]
        first += [(Line2D([], [], color="k", ls="--", lw=0.8), "F_d,y")] if plate else []
        second = [(Line2D([], [], color=c, lw=1.2), f"τ_{j + 1}") for j, c in enumerate(JOINT_COLORS)]
        second += [(Line2D([], [], **MOMENT_STYLE), "M_x"), (Line2D([], [], **CONTACT_STYLE), "contact onset"),
                   (Line2D([], [], **SWITCH_STYLE), "switch start"),
                   (Line2D([], [], **FACE_STYLE), "environment's face")]
        blank = (Line2D([], [], lw=0), "")
        n = max(len(first), len(second))
        key = [entry for pair in zip(first + [blank] * (n - len(first)), second + [blank] * (n - len(second)))
               for entry in pair]
        fig.legend(*zip(*key), loc="upper left", bbox_to_anchor=(0.065, 0.955), ncol=n, fontsize=7.5,
                   frameon=False, handlelength=2.4, columnspacing=1.4)

    @staticmethod
    def _twin(ax, color_: str, label: str):
        other = ax.twinx()
        other.yaxis.set_major_locator(MaxNLocator(nbins=5))
        other.tick_params(labelsize=7, colors=color_)
        other.set_ylabel(label, fontsize=8, color=color_)
        return other

    def _axes(self) -> list:
        return [ax for ax in (*self.timed, self.along, self.tilt, self.err_tilt, self.moment,
                              self.along_moment) if ax is not None]

    def _clear(self) -> None:
        for ax in self._axes():
            for artist in [*ax.lines, *ax.texts]:
                artist.remove()
            ax.set_facecolor("white")
            ax.relim()

    def draw(self, log: TrialLog, row: dict[str, Any], title: str) -> None:
        self._clear()
        if self.scene == "peg":
            y0 = _recorded(log, "scene", "entry_y_m") or 0.0
            z0 = _recorded(log, "scene", "axis_z_m") or 0.0
            self._pose(self.pos, log, "y", 1e3, y0)
            self._pose(self.pos, log, "z", 1e3, z0)
            bottom = _recorded(log, "scene", "bottom_y_m")
            if bottom is not None:
                self.pos.axhline((bottom - y0) * 1e3, **{**FACE_STYLE, "ls": (0, (6, 3))})
            self._error(self.err, log, "y", 1e3)
            self._error(self.err, log, "z", 1e3)
            self._forces(log)
        else:
            y0 = _recorded(log, "scene", "wall_y_m") or 0.0
            self._pose(self.pos, log, "y", 1e3, y0)
            self._pose(self.tilt, log, "theta", RAD_DEG, 0.0)
            self._error(self.err, log, "y", 1e3)
            self._error(self.err_tilt, log, "theta", RAD_DEG)
            self._forces(log)
            force_d = _recorded(log, "trajectory", "force")
            if force_d is not None and force_d[0]:
                self.force.axhline(force_d[0], color="k", ls="--", lw=0.8)
            _line(self.moment, _signal(log, "/contact", "mx", -1.0), **MOMENT_STYLE)
        self.pos.axhline(0.0, **FACE_STYLE)
        for j in range(3):
            _line(self.torque, _signal(log, "/joint_state", f"tau{j}"), color=JOINT_COLORS[j], lw=0.9)
        constant = self._selection(self.sel, log)
        if constant is not None:
            self.sel.text(0.5, 0.5, f"S = diag({constant}) throughout: no selection switch",
                          ha="center", va="center", transform=self.sel.transAxes, color="0.3",
                          fontsize=8, bbox=dict(facecolor="white", edgecolor="none"))
        self._along(log, y0, switches=constant is None)
        if not log.topics:
            self.pos.text(0.5, 0.5, "no data in the log", ha="center", va="center",
                          transform=self.pos.transAxes, color="0.3", fontsize=8)
        for ax in self.timed:
            if row.get("contact_onset_s") is not None:
                ax.axvline(row["contact_onset_s"], **CONTACT_STYLE)
            if row.get("switch_time_s") is not None:
                ax.axvline(row["switch_time_s"], **SWITCH_STYLE)
        if row.get("status") in ("diverged", "error"):
            for ax in (*self.timed, self.along):
                ax.set_facecolor("#fff0f0")
        self.title.set_text(title)

    @staticmethod
    def _pose(ax, log: TrialLog, axis: str, scale: float, offset: float) -> None:
        for name, topic in SIGNAL_TOPICS.items():
            _line(ax, _signal(log, topic, axis, scale, offset), color=AXIS_COLORS[axis], **SIGNAL_STYLES[name])

    @staticmethod
    def _error(ax, log: TrialLog, axis: str, scale: float) -> None:
        x, xr = _signal(log, "/ee", axis, scale), _signal(log, "/ee_reference", axis, scale)
        if x is not None and xr is not None and x[1].size == xr[1].size:
            _line(ax, (x[0], x[1] - xr[1]), color=AXIS_COLORS[axis], lw=1.0)

    def _forces(self, log: TrialLog) -> None:
        for axis in ("y", "z"):  # F_e = -(the environment's force on the tool)
            _line(self.force, _signal(log, "/contact", f"f{axis}", -1.0), color=AXIS_COLORS[axis], lw=0.9)

    @staticmethod
    def _selection(ax, log: TrialLog, x=None) -> str | None:
        """diag S against t (or x); its value as text ("1, 1, 1") if it never changes."""
        values = []
        for j, axis in enumerate(("y", "z", "theta")):
            data = _signal(log, "/selection", f"s{j}")
            if data is not None and data[1].size:
                s = data[1]
                values.append(f"{s[0]:g}" if np.nanmax(s) - np.nanmin(s) <= 1e-9 else None)
                _line(ax, data, x, color=AXIS_COLORS[axis], **S_STYLES[j])
        return ", ".join(values) if values and None not in values else None

    def _along(self, log: TrialLog, origin: float, switches: bool) -> None:
        """S and M_x against the TCP's position along the approach axis: the paper schedules its
        switch "corresponding to the position of the end-effector" (section 3.2.3)."""
        pose = _signal(log, "/ee", "y", 1e3, origin)
        if pose is not None:
            self._selection(self.along, log, pose[1])
            _line(self.along_moment, _signal(log, "/contact", "mx", -1.0), pose[1], **MOMENT_STYLE)
        start = _recorded(log, "task", "switch_start_m")
        if start is not None and switches:
            self.along.axvline((start - origin) * 1e3, **SWITCH_STYLE)
        self.along.axvline(0.0, **FACE_STYLE)


_PANELS: dict[str, _Panels] = {}  # per scene, per process


def trial_figure(log: TrialLog, row: dict[str, Any], path: Path, title: str, key: str = "") -> Path:
    """One trial as the paper's Figs. 1-5 show one law, in six panels: the pose X, X_d and X_r
    against time; X - X_r; the contact force F_e (plate: and its moment M_x); the joint torques;
    diag S; and S and M_x against the TCP's position along the approach axis (``_Panels``).
    key: the figure's identity (``figure_key``), kept in the PNG."""
    scene = "plate" if row.get("scene") == "plate" else "peg"
    if scene not in _PANELS:
        _PANELS[scene] = _Panels(scene)
    panels = _PANELS[scene]
    panels.draw(log, row, title)
    # zlib level 1: encoding takes half the time of the default 6, the file grows ~6 %
    write_atomically(path, lambda tmp: panels.fig.savefig(tmp, dpi=DPI, format="png",
                                                          metadata={FIGURE_KEY: key} if key else None,
                                                          pil_kwargs={"compress_level": 1}))
    return path


FIGURE_KEY = "forcelab-figure"  # the PNG text entry holding the figure's identity
_FIGURE_CODE = hashlib.sha1(Path(__file__).read_bytes() + matplotlib.__version__.encode()).hexdigest()


def figure_key(row: dict[str, Any], title: str) -> str:
    """A trial figure's identity: its metrics row's ``cache_key`` (the log file, its index row and
    the analysis code), the title, this module and matplotlib's version; '' for a row without a
    cache key (its figure is always drawn)."""
    if not row.get("cache_key"):
        return ""
    return hashlib.sha1(f"{row['cache_key']}|{title}|{_FIGURE_CODE}".encode()).hexdigest()


def rows_key(metrics: pl.DataFrame, name: str) -> str:
    """A figure of many trials' identity: its name, its rows' ``cache_key`` in order, this module
    and matplotlib's version; '' when a row has no cache key (the figure is always drawn)."""
    keys = metrics["cache_key"].to_list() if "cache_key" in metrics.columns else [None]
    if not all(keys):
        return ""
    return hashlib.sha1("|".join([name, *keys, _FIGURE_CODE]).encode()).hexdigest()


def drawn_key(path: Path) -> str:
    """The identity kept in the PNG at ``path`` ('' if none: absent, or not a PNG)."""
    try:
        with Image.open(path) as image:
            return str(image.info.get(FIGURE_KEY, ""))
    except (OSError, ValueError):  # absent, or not a PNG
        return ""


def draw_trial(log_path: str, row: dict[str, Any], path: str, title: str) -> str:
    """``trial_figure`` from the log file, a job for a worker process; a PNG already drawn from
    the same inputs (``figure_key``) is kept. Returns '' once drawn, else why there is no figure
    (the log could not be read)."""
    key = figure_key(row, title)
    if key and drawn_key(Path(path)) == key:
        return ""
    try:
        log = read_trial(log_path, FIGURE_TOPICS)
    except LogError as error:
        return error.reason
    trial_figure(log, row, Path(path), title, key)
    return ""


def _scatter_lines(ax, frame: pl.DataFrame, x: str, y: str) -> None:
    """Per controller: every trial as a marker (filled: success), a line through the medians."""
    for c in ordered(frame["controller"].unique().to_list()):
        part = frame.filter(pl.col("controller") == c, pl.col(y).is_not_null()).sort(x)
        if part.height == 0:
            continue
        line = part.group_by(x).agg(pl.col(y).median()).sort(x)
        ax.plot(line[x].to_numpy(), line[y].to_numpy(), color=color(c), lw=1.0, alpha=0.7,
                label=c)
        xs, ys = part[x].to_numpy(), part[y].to_numpy()
        ok = part["success"].fill_null(False).to_numpy()
        ax.scatter(xs[ok], ys[ok], color=color(c), s=22, zorder=3)
        ax.scatter(xs[~ok], ys[~ok], facecolors="white", edgecolors=color(c), s=22, zorder=3)


def clearance_figure(metrics: pl.DataFrame, path: Path, key: str = "") -> Path | None:
    """Peak contact force and insertion time against clearance (log axes), per controller."""
    peg = nominal(metrics).filter(pl.col("scene") == "peg", pl.col("clearance_mm").is_not_null())
    if peg.height == 0:
        return None
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    left, right = fig.subplots(1, 2)
    _scatter_lines(left, peg, "clearance_mm", "peak_contact_force_n")
    left.axhline(SENSOR_SHEAR_N, color="k", ls="--", lw=0.8)
    left.text(peg["clearance_mm"].min(), SENSOR_SHEAR_N * 1.05, "sensor range across the tool", fontsize=7)
    left.set(xscale="log", yscale="log", xlabel="clearance (mm)", ylabel="peak contact force (N)",
             title="Peak contact force")
    _scatter_lines(right, peg, "clearance_mm", "insertion_time_s")
    right.set(xscale="log", xlabel="clearance (mm)", ylabel="insertion time (s)",
              title="Insertion time (contact onset to full depth)")
    for ax in (left, right):
        ax.grid(True, which="both", lw=0.3, alpha=0.6)
    fig.legend(*left.get_legend_handles_labels(), loc="outside right center", fontsize=8)
    fig.suptitle("Peg-in-hole across clearances (filled: success, hollow: not)", fontsize=10)
    return _save(fig, path, key)


def switch_figure(metrics: pl.DataFrame, path: Path, key: str = "") -> Path | None:
    """Grouped bars: switch_transient_n per condition, one bar per law with a selection switch."""
    data = nominal(metrics).filter(pl.col("switch_transient_n").is_not_null())
    if data.height == 0:
        return None
    data = data.with_columns(pl.when(pl.col("scene") == "peg")
                             .then(pl.format("peg\n{} mm", pl.col("clearance_mm")))
                             .otherwise(pl.format("plate\n{} deg", pl.col("tilt_deg")))
                             .alias("condition"))
    conditions = (data.select("scene", "clearance_mm", "tilt_deg", "condition").unique()
                  .sort("scene", "clearance_mm", "tilt_deg")["condition"].to_list())
    laws = ordered(data["controller"].unique().to_list())
    fig = Figure(figsize=(max(6.0, 1.1 * len(conditions) + 2), 4.0), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / len(laws)
    for k, law in enumerate(laws):
        part = data.filter(pl.col("controller") == law)
        values = []
        for cond in conditions:
            v = part.filter(pl.col("condition") == cond)["switch_transient_n"]
            values.append(float(v.median()) if v.len() else np.nan)
        xs = np.arange(len(conditions)) + (k - (len(laws) - 1) / 2) * width
        ax.bar(xs, values, width, color=color(law), label=law)
    ax.set_xticks(np.arange(len(conditions)), conditions, fontsize=8)
    ax.set_ylabel("peak contact force, switch start to 0.2 s after its end (N)", fontsize=8)
    ax.set_title("Selection-switch transient", fontsize=10)
    ax.grid(True, axis="y", lw=0.3, alpha=0.6)
    ax.legend(fontsize=8)
    return _save(fig, path, key)


def tilt_figure(metrics: pl.DataFrame, path: Path, key: str = "") -> Path | None:
    """Final tilt and alignment time against the initial tilt, per controller."""
    plate = nominal(metrics).filter(pl.col("scene") == "plate", pl.col("tilt_deg").is_not_null())
    if plate.height == 0:
        return None
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    left, right = fig.subplots(1, 2)
    _scatter_lines(left, plate, "tilt_deg", "final_tilt_deg")
    top = float(plate["tilt_deg"].max())
    left.plot([0, top], [0, top], color="0.5", ls="--", lw=0.8, label="no alignment")
    left.axhspan(-0.2, 0.2, color="#2ca02c", alpha=0.12, lw=0)
    left.set(xlabel="initial tilt (deg)", ylabel="final tilt (deg)",
             title="Final tilt (band: |tilt| < 0.2 deg)")
    _scatter_lines(right, plate, "tilt_deg", "alignment_time_s")
    right.set(xlabel="initial tilt (deg)", ylabel="alignment time (s)",
              title="Time from contact to |tilt| < 0.2 deg for good")
    for ax in (left, right):
        ax.grid(True, lw=0.3, alpha=0.6)
    fig.legend(*left.get_legend_handles_labels(), loc="outside right center", fontsize=8)
    fig.suptitle("Tilted plate (filled: success, hollow: not)", fontsize=10)
    return _save(fig, path, key)
