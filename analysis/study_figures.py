"""The study sections' figures (matplotlib object API on Agg, like ``figures.py``).

- ``success_heatmaps``: success rate over misalignment x clearance, one panel per controller,
  each cell annotated with k/n and its Wilson 95 % interval.
- ``sensitivity_curves``: median peak contact force and median insertion time (with their
  order-statistic intervals) against each swept parameter, one line per controller.

Each takes aggregated tables (``analysis.studies.aggregate``) and a path, writes one PNG and
returns the path, or None when there is nothing to draw.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl
from matplotlib.figure import Figure

from .figures import _save, color
from .selection import ordered
from .studies import AXIS_TEXT


def success_heatmaps(heat: pl.DataFrame, path: Path) -> Path | None:
    """``heat``: aggregate(..., by=("clearance_mm", "misalignment_mm"))."""
    if heat.height == 0:
        return None
    controllers = ordered(heat["controller"].unique().to_list())
    clearances = sorted(set(heat["clearance_mm"].drop_nulls().to_list()), reverse=True)
    shifts = sorted(set(heat["misalignment_mm"].drop_nulls().to_list()), key=lambda m: (abs(m), m))
    if not clearances or not shifts:
        return None
    ncols = min(4, len(controllers))
    nrows = math.ceil(len(controllers) / ncols)
    fig = Figure(figsize=(3.2 * ncols + 0.8, 0.55 * len(shifts) * nrows + 1.2 * nrows + 0.4))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    image = None
    for i, controller in enumerate(controllers):
        ax = axes[i // ncols][i % ncols]
        grid = np.full((len(shifts), len(clearances)), np.nan)
        part = heat.filter(pl.col("controller") == controller)
        for r in part.iter_rows(named=True):
            if r["success_rate"] is None:
                continue
            y, x = shifts.index(r["misalignment_mm"]), clearances.index(r["clearance_mm"])
            grid[y, x] = r["success_rate"]
            ax.text(x, y, f"{r['successes']}/{r['n']}\n[{r['success_lo']:.2f}, {r['success_hi']:.2f}]",
                    ha="center", va="center", fontsize=6.5,
                    color="white" if r["success_rate"] < 0.35 else "black")
        image = ax.imshow(grid, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
        ax.set_title(controller, fontsize=9)
        ax.set_xticks(range(len(clearances)), [f"{c:g}" for c in clearances], fontsize=7)
        ax.set_yticks(range(len(shifts)), [f"{m:g}" for m in shifts], fontsize=7)
        ax.set_xlabel("clearance (mm)", fontsize=7)
        if i % ncols == 0:
            ax.set_ylabel("misalignment (mm)", fontsize=7)
    for j in range(len(controllers), nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    if image is not None:
        fig.colorbar(image, ax=axes.ravel().tolist(), shrink=0.8, label="success rate")
    return _save(fig, path)


def sensitivity_curves(curves: dict[str, pl.DataFrame], path: Path) -> Path | None:
    """``curves``: swept axis -> aggregate(..., by=(axis,)) of the one-at-a-time rows."""
    curves = {a: c for a, c in curves.items() if c.height}
    if not curves:
        return None
    metrics = (("peak_contact_force_n", "median peak contact force (N)"),
               ("insertion_time_s", "median insertion time (s)"))
    fig = Figure(figsize=(3.6 * len(curves) + 1.6, 6.0), layout="constrained")
    axes = fig.subplots(2, len(curves), squeeze=False)
    for j, (axis, frame) in enumerate(curves.items()):
        values = sorted(set(frame[axis].drop_nulls().to_list()))
        positions = {v: k for k, v in enumerate(values)} if frame[axis].dtype == pl.Boolean else None
        for i, (name, label) in enumerate(metrics):
            ax = axes[i][j]
            for controller in ordered(frame["controller"].unique().to_list()):
                part = frame.filter(pl.col("controller") == controller).sort(axis)
                xs = [positions[v] if positions else v for v in part[axis].to_list()]
                med = np.array([np.nan if v is None else v for v in part[f"{name}_median"].to_list()], float)
                lo = np.array([np.nan if v is None else v for v in part[f"{name}_lo"].to_list()], float)
                hi = np.array([np.nan if v is None else v for v in part[f"{name}_hi"].to_list()], float)
                ax.errorbar(xs, med, yerr=[med - lo, hi - med], marker="o", ms=3, capsize=2, lw=1,
                            color=color(controller), label=controller)
            if positions:
                ax.set_xticks(list(positions.values()), ["off" if not v else "on" for v in positions])
            text, unit = AXIS_TEXT.get(axis, (axis, ""))
            ax.set_xlabel(f"{text} ({unit})" if unit else text, fontsize=8)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside right upper", fontsize=7)
    return _save(fig, path)
