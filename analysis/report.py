"""The run report: ``RUNDIR/report/index.html`` and ``report.md``, figures beside them as PNG.

``write_report(rundir)`` lays the report out once, as a list of blocks (headings, paragraphs,
tables, figures, preformatted text, collapsible sections), and renders it twice: to HTML (one
self-contained file with inline CSS; the figures are PNG files in the same folder, referenced by
relative name, so the folder opens offline) and to Markdown. Contents: the claims table, the
figures in the style of the paper's Figs. 1-5 for a representative condition (peg at the
clearance nearest 0.5 mm, plate at the tilt nearest 3 deg) and the cross-trial figures, the
metric tables (controllers x clearances / tilts), every trial's metrics, the metric definitions
(from ``analysis.metrics.METRICS``), what is missing, and the run's provenance.

``main(rundir)`` is the ``forcelab report RUNDIR`` command: metrics, report, a short summary;
returns 0, or prints ``forcelab report: <reason>`` to stderr and returns 2 for a run directory
that is missing or holds nothing to analyse.
"""

from __future__ import annotations

import html
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import polars as pl

from contract.files import read_parquet, write_atomically

from . import figures, studies, study_figures
from .claims import VERDICT_RULES, claims_table
from .logs import LogError, TrialLog, read_trial
from .selection import nominal, ordered
from .metrics import DESIGN_COLUMNS, METRICS, TOPICS, RunDirError, _code_hash, compute_metrics, scan_rundir

REPRESENTATIVE_CLEARANCE_MM = 0.5
REPRESENTATIVE_TILT_DEG = 3.0
PEG_TABLES = ("success", "contact_onset_s", "insertion_time_s", "peak_contact_force_n",
              "reference_shift_z_m", "switch_transient_n", "steady_force_error_n",
              "max_penetration_m", "tracking_rmse_m", "contact_losses")
PLATE_TABLES = ("success", "contact_onset_s", "peak_contact_force_n", "switch_transient_n",
                "steady_force_error_n", "alignment_time_s", "final_tilt_deg", "max_penetration_m",
                "tracking_rmse_m", "contact_losses")


# --- the document model ------------------------------------------------------------------------

@dataclass(frozen=True)
class Cell:
    text: str
    css: str = ""


@dataclass(frozen=True)
class Block:
    kind: str  # h1 h2 h3 p table img pre details
    text: str = ""
    headers: tuple[str, ...] = ()
    rows: tuple[tuple[Cell, ...], ...] = ()
    children: tuple[Block, ...] = ()


def h(level: int, text: str) -> Block:
    return Block(f"h{level}", text)


def p(text: str) -> Block:
    return Block("p", text)


def table(headers: Iterable[str], rows: Iterable[Iterable[Any]]) -> Block:
    cells = tuple(tuple(c if isinstance(c, Cell) else Cell(str(c)) for c in row) for row in rows)
    return Block("table", headers=tuple(headers), rows=cells)


def img(path: Path, caption: str) -> Block:
    return Block("img", text=caption, headers=(path.name,))


def pre(text: str) -> Block:
    return Block("pre", text)


def details(summary: str, children: Iterable[Block]) -> Block:
    return Block("details", summary, children=tuple(children))


CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1400px; padding: 0 1em;
       color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; vertical-align: top; text-align: left;
         white-space: pre-line; }
th { background: #f0f0f0; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.reproduced { background: #d9f2d9; } td.partly { background: #fff3c4; }
td.not-reproduced { background: #f8d0d0; } td.not-tested { background: #e8e8e8; }
td.bad { color: #a00; }
img { max-width: 100%; border: 1px solid #ddd; }
figure { margin: 1em 0 2em; } figcaption { font-size: 0.9em; color: #555; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
details { margin: 0.4em 0; } summary { cursor: pointer; }
"""


def render_html(title: str, blocks: list[Block]) -> str:
    out = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
           f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>"]
    out += [_html(block) for block in blocks]
    out.append("</body></html>\n")
    return "\n".join(out)


def _html(block: Block) -> str:
    e = html.escape
    if block.kind in ("h1", "h2", "h3"):
        anchor = "".join(ch if ch.isalnum() else "-" for ch in block.text.lower())
        return f"<{block.kind} id=\"{anchor}\">{e(block.text)}</{block.kind}>"
    if block.kind == "p":
        return f"<p>{e(block.text)}</p>"
    if block.kind == "pre":
        return f"<pre>{e(block.text)}</pre>"
    if block.kind == "img":
        return (f"<figure><img src=\"{e(block.headers[0])}\" alt=\"{e(block.text)}\">"
                f"<figcaption>{e(block.text)}</figcaption></figure>")
    if block.kind == "table":
        head = "".join(f"<th>{e(x)}</th>" for x in block.headers)
        body = "".join("<tr>" + "".join(
            f"<td class=\"{c.css}\">{e(c.text)}</td>" if c.css else f"<td>{e(c.text)}</td>"
            for c in row) + "</tr>" for row in block.rows)
        return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    if block.kind == "details":
        inner = "\n".join(_html(b) for b in block.children)
        return f"<details><summary>{e(block.text)}</summary>{inner}</details>"
    raise ValueError(f"unknown block {block.kind!r}")


def render_markdown(blocks: list[Block]) -> str:
    return "\n\n".join(_md(block) for block in blocks) + "\n"


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", "<br>")


def _md(block: Block) -> str:
    if block.kind in ("h1", "h2", "h3"):
        return "#" * int(block.kind[1]) + " " + block.text
    if block.kind == "p":
        return block.text
    if block.kind == "pre":
        return "```\n" + block.text.rstrip("\n") + "\n```"
    if block.kind == "img":
        return f"![{block.text}]({block.headers[0]})\n\n*{block.text}*"
    if block.kind == "table":
        lines = ["| " + " | ".join(_md_cell(x) for x in block.headers) + " |",
                 "|" + "---|" * len(block.headers)]
        lines += ["| " + " | ".join(_md_cell(c.text) for c in row) + " |" for row in block.rows]
        return "\n".join(lines)
    if block.kind == "details":
        return f"**{block.text}**\n\n" + "\n\n".join(_md(b) for b in block.children)
    raise ValueError(f"unknown block {block.kind!r}")


# --- formatting values ---------------------------------------------------------------------------

def display_unit(name: str) -> str:
    """The unit a table prints a metric in (lengths in mm)."""
    if name.endswith("_m"):
        return "mm"
    unit = METRICS[name].unit if name in METRICS else ""
    return unit


def fmt(name: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, float):
        if name.endswith("_m"):
            return f"{value * 1e3:.3g}"
        if name.endswith("_s"):
            return f"{value:.3f}"
        return f"{value:.3g}"
    return str(value)


def _num(name: str, value: Any) -> Cell:
    css = "num"
    if name == "success" and value is False:
        css = "num bad"
    return Cell(fmt(name, value), css)


# --- choosing what to show -------------------------------------------------------------------------

def representative(metrics: pl.DataFrame, scene: str) -> tuple[str, list[dict[str, Any]]]:
    """(condition text, one row per controller) at the condition nearest the paper's example."""
    column, target, unit = (("clearance_mm", REPRESENTATIVE_CLEARANCE_MM, "mm") if scene == "peg"
                            else ("tilt_deg", REPRESENTATIVE_TILT_DEG, "deg"))
    frame = nominal(metrics).filter(pl.col("scene") == scene, pl.col(column).is_not_null())
    if frame.height == 0:
        return "", []
    values = sorted(set(frame[column].to_list()))
    chosen = min(values, key=lambda v: (abs(v - target), v))
    frame = frame.filter(pl.col(column) == chosen).sort("seed")
    rows = []
    for c in ordered(frame["controller"].unique().to_list()):
        rows.append(frame.filter(pl.col("controller") == c).row(0, named=True))
    label = "clearance" if scene == "peg" else "initial tilt"
    return f"{label} {chosen:g} {unit}", rows


def _load_logs(rundir: Path, rows: list[dict[str, Any]]) -> dict[str, TrialLog | str]:
    logs: dict[str, TrialLog | str] = {}
    for row in rows:
        name = row.get("log_file") or ""
        if not name:
            logs[row["trial_id"]] = "missing"
            continue
        try:
            logs[row["trial_id"]] = read_trial(rundir / "trials" / name, TOPICS)
        except LogError as error:
            logs[row["trial_id"]] = error.reason
    return logs


# --- sections --------------------------------------------------------------------------------------

def _condition_columns(frame: pl.DataFrame, scene: str) -> tuple[str, list[float]]:
    column = "clearance_mm" if scene == "peg" else "tilt_deg"
    return column, sorted(set(frame[column].drop_nulls().to_list()))


def metric_tables(metrics: pl.DataFrame, scene: str) -> list[Block]:
    frame = metrics.filter(pl.col("scene") == scene)
    if frame.height == 0:
        return [p(f"No {scene} trials in this run.")]
    column, values = _condition_columns(frame, scene)
    unit = "mm" if scene == "peg" else "deg"
    keys = []
    for row in frame.select("controller", "label").unique().iter_rows(named=True):
        keys.append((row["controller"], row["label"] or ""))
    order = ordered(sorted({k[0] for k in keys}))
    keys.sort(key=lambda k: (order.index(k[0]), k[1]))
    blocks = []
    for name in PEG_TABLES if scene == "peg" else PLATE_TABLES:
        headers = [f"{name} ({display_unit(name)})" if display_unit(name) else name]
        headers += [f"{v:g} {unit}" for v in values]
        rows = []
        for controller, label in keys:
            cells: list[Any] = [controller + (f" [{label}]" if label else "")]
            part = frame.filter(pl.col("controller") == controller,
                                pl.col("label").fill_null("") == label)
            for v in values:
                series = part.filter(pl.col(column) == v)[name]
                cells.append(_aggregate(name, series))
            rows.append(cells)
        blocks.append(table(headers, rows))
    return blocks


def _aggregate(name: str, series: pl.Series) -> Cell:
    """A table cell: the value; over several seeds, the median (success: k/n) and n."""
    values = series.drop_nulls()
    if series.len() == 0:
        return Cell("", "num")
    if series.len() == 1:
        return _num(name, series[0])
    if values.len() == 0:
        return Cell("—", "num")
    if series.dtype == pl.Boolean:
        return Cell(f"{int(values.sum())}/{values.len()}", "num")
    median = values.median()
    if series.dtype in (pl.Int64, pl.Int32):
        return Cell(f"{median:g} (n={values.len()})", "num")
    return Cell(f"{fmt(name, float(median))} (n={values.len()})", "num")


def claims_blocks(claims: pl.DataFrame) -> list[Block]:
    counts = claims.group_by("verdict").len()
    tally = ", ".join(f"{r['len']} {r['verdict']}" for r in counts.sort("verdict").iter_rows(named=True))
    blocks = [p(f"{claims.height} claims: {tally}. Verdict rules: comparison claims — "
                f"{VERDICT_RULES['comparison']}. 'About' claims — {VERDICT_RULES['about']}. "
                "The margins (larger: > 10 %, excessive: > 1.5 x, similar: ratio 0.8-1.25) are "
                "fixed in analysis/claims.py, the same for every controller. Claims are tested on "
                "the trials at the nominal parameters (no label; several seeds of a condition "
                "count as their median); the friction and sensor-noise claims also use the trials "
                "that vary those. Each claim's comparisons are listed below the table.")]
    rows = []
    for r in claims.iter_rows(named=True):
        css = r["verdict"].replace(" ", "-")
        rule = r["rule"] + (f". Note: {r['note']}" if r["note"] else "")
        rows.append([r["section"], r["claim"], r["metrics"], r["paper_value"], r["measured"],
                     Cell(r["verdict"], css), rule])
    blocks.append(table(("section", "claim", "metric(s)", "paper", "measured", "verdict",
                         "rule and note"), rows))
    evidence = []
    for r in claims.iter_rows(named=True):
        if r["details"]:
            evidence.append(details(f"{r['section']} {r['key']}: {r['verdict']} — the "
                                    f"comparisons ({len(r['details'])})",
                                    [table(("comparison",), [[d] for d in r["details"]])]))
    return blocks + evidence


def missing_blocks(metrics: pl.DataFrame, run_problems: list[str]) -> list[Block]:
    blocks: list[Block] = []
    if run_problems:
        blocks.append(table(("run directory",), [[x] for x in run_problems]))
    indexed = metrics.filter(pl.col("status").is_in(["partial", "unindexed"]).not_())
    no_log = indexed.filter(pl.col("log") != "complete")
    if no_log.height:
        blocks.append(p(f"{no_log.height} trial(s) of the index without a complete log:"))
        blocks.append(table(("trial", "status", "log", "problems"), no_log.select(
            "trial_id", "status", "log", "problems").rows()))
    stopped = metrics.filter(pl.col("status").is_in(["diverged", "error"]))
    if stopped.height:
        blocks.append(p(f"{stopped.height} trial(s) that did not run their course: diverged (the physics "
                        "left the safe envelope; metrics from the log up to there, steady-state metrics "
                        "null) or error (the software failed; no log):"))
        blocks.append(table(("trial", "status", "reason", "log"),
                            stopped.select("trial_id", "status", "reason", "log").rows()))
    unindexed = metrics.filter(pl.col("status").is_in(["partial", "unindexed"]))
    if unindexed.height:
        blocks.append(p(f"{unindexed.height} log(s) not in the index (running, killed, or from "
                        "another run):"))
        blocks.append(table(("trial", "status", "log file", "problems"), unindexed.select(
            "trial_id", "status", "log_file", "problems").rows()))
    unavailable = metrics.filter(pl.col("unavailable") != "")
    if unavailable.height:
        blocks.append(p("Metrics that apply but could not be computed (null), and why:"))
        blocks.append(table(("trial", "null metrics"), unavailable.select(
            "trial_id", "unavailable").rows()))
    damaged = metrics.filter(pl.col("problems") != "", pl.col("log") != "missing")
    if damaged.height:
        blocks.append(p("Problems reading the logs:"))
        blocks.append(table(("trial", "log", "problems"), damaged.select(
            "trial_id", "log", "problems").rows()))
    if not blocks:
        blocks.append(p("Nothing: every trial of the index has a complete log and every "
                        "applicable metric was computed."))
    return blocks


def provenance_blocks(rundir: Path, metrics: pl.DataFrame) -> list[Block]:
    blocks: list[Block] = []
    spec = rundir / "spec.toml"
    if spec.exists():
        blocks += [h(3, "Spec (spec.toml)"), pre(spec.read_text(errors="replace"))]
    else:
        blocks.append(p("No spec.toml in the run directory."))
    versions: dict[str, int] = {}
    for text in metrics["software"].to_list():
        if text:
            versions[text] = versions.get(text, 0) + 1
    if versions:
        rows = []
        for text, n in versions.items():
            decoded = orjson.loads(text)
            rows.append([", ".join(f"{k} {v}" for k, v in decoded.items()), str(n)])
        blocks += [h(3, "Software (from the logs' metadata)"), table(("versions", "trials"), rows)]
    seeds = sorted(set(metrics["seed"].drop_nulls().to_list()))
    blocks.append(p(f"Seeds: {', '.join(map(str, seeds)) or 'none recorded'}. Analysis code "
                    f"(analysis/metrics.py + logs.py) hash {_code_hash()}."))
    index = rundir / "index.parquet"
    if index.exists():
        try:
            frame = read_parquet(index)
            parts = [f"{frame.height} trials in index.parquet"]
            for column, what in (("sim_s", "simulated"), ("wall_s", "wall time")):
                if column in frame.columns:
                    parts.append(f"{float(frame[column].sum()):.1f} s {what}")
            blocks.append(p("; ".join(parts) + "."))
        except Exception as error:  # noqa: BLE001 - reported in "what is missing" as well
            blocks.append(p(f"index.parquet unreadable: {error}"))
    return blocks


def definitions_block() -> Block:
    rows = [[m.name, m.unit or "—", m.definition] for m in METRICS.values()]
    return table(("column", "unit (stored)", "definition"), rows)


def trials_table(metrics: pl.DataFrame) -> Block:
    headers = [f"{c} ({display_unit(c)})" if display_unit(c) else c for c in DESIGN_COLUMNS]
    order = ordered(metrics["controller"].drop_nulls().unique().to_list())
    frame = metrics.with_columns(pl.col("controller").replace_strict(
        {c: i for i, c in enumerate(order)}, default=len(order), return_dtype=pl.Int64)
        .alias("_order")).sort("scene", "_order", "clearance_mm", "tilt_deg", "seed",
                               nulls_last=True)
    rows = [[_num(c, row[c]) if c not in ("trial_id", "controller", "scene", "status")
             else Cell(str(row[c])) for c in DESIGN_COLUMNS]
            for row in frame.iter_rows(named=True)]
    return table(headers, rows)


# --- the report ------------------------------------------------------------------------------------

def _atomic_write(path: Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _figure_blocks(rundir: Path, out: Path, metrics: pl.DataFrame) -> list[Block]:
    blocks: list[Block] = []
    for scene, draw, name in (("peg", figures.peg_time_series, "fig_peg_time_series.png"),
                              ("plate", figures.plate_time_series, "fig_plate_time_series.png")):
        condition, rows = representative(metrics, scene)
        if not rows:
            blocks.append(p(f"No {scene} trials: no {scene} time-series figure."))
            continue
        path = draw(rows, _load_logs(rundir, rows), out / name, condition)
        if path is not None:
            paper = "Figs. 1-3" if scene == "peg" else "Figs. 4-5"
            blocks.append(img(path, f"{scene}, {condition}, one row per controller (the paper's "
                                    f"{paper}). Red background: the trial diverged."))
    for draw, name, caption in (
            (figures.clearance_figure, "fig_clearance.png",
             "Peak contact force and insertion time against clearance, per controller."),
            (figures.switch_figure, "fig_switch.png",
             "Selection-switch transient (switch_transient_n) per hybrid law and condition."),
            (figures.tilt_figure, "fig_tilt.png",
             "Final tilt and alignment time against the initial tilt, per controller.")):
        path = draw(metrics, out / name)
        if path is not None:
            blocks.append(img(path, caption))
    return blocks


def _interval(row: dict, name: str) -> str:
    median = row[f"{name}_median"]
    if median is None:
        return "—"
    coverage = row[f"{name}_coverage"]
    mark = "" if coverage is None or coverage >= studies.LEVEL else f" ({coverage:.0%})"
    return (f"{fmt(name, median)} [{fmt(name, row[f'{name}_lo'])}, {fmt(name, row[f'{name}_hi'])}]"
            f"{mark} n={row[f'{name}_n']}")


def _condition_label(row: dict, columns: list[str]) -> str:
    parts = []
    for c in columns:
        value = row.get(c)
        if value is None:
            continue
        text, unit = studies.AXIS_TEXT.get(c, (c.replace("_deg", "").replace("_", " "), "deg" if c.endswith("_deg") else ""))
        parts.append(f"{text} {studies._fmt_value(c, value)}" + (" deg" if c == "tilt_deg" else ""))
    return ", ".join(parts)


def gain_set_blocks(frame: pl.DataFrame) -> list[Block]:
    """Each controller's gain sets side by side (e.g. the paper's defaults against ``forcelab
    tune``'s): the overrides each set applies, and what they give over every condition of the run."""
    aggregated = studies.aggregate(frame, by=("gain_set",))
    overrides = {(r["controller"], r["gain_set"]): r["gains"] for r in frame.select("controller", "gain_set", "gains").unique().to_dicts()}
    rows = []
    for r in aggregated.to_dicts():
        gains = overrides.get((r["controller"], r["gain_set"])) or "{}"
        rows.append([r["controller"], r["gain_set"], "defaults" if gains == "{}" else gains,
                     f"{r['successes']}/{r['n']}", _rounded(r["peak_contact_force_n_median"], 1),
                     _rounded(r["insertion_time_s_median"], 2)])
    return [h(3, "Gain sets side by side"),
            p("Per controller and gain set, over every condition of this run: the gain overrides the set "
              "applies (gains not named keep controllers/gains.py's defaults), successes, median peak "
              "contact force (N) and median insertion time (s)."),
            table(["controller", "gain set", "gain overrides", "successes", "peak force", "insertion time"], rows)]


def _rounded(value, digits: int) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def study_blocks(out: Path, metrics: pl.DataFrame) -> list[Block]:
    """The study sections (a run with several seeds or a varied study axis): the computed
    findings, success-rate heat maps, sensitivity curves and the ranking per condition."""
    frame = metrics.filter(pl.col("success").is_not_null())
    varying = studies.varying_axes(frame)
    seeds = studies.max_seeds(frame)
    nominal = studies.nominal_values(frame)
    blocks = [p(f"This run varies {', '.join(varying) or 'no parameter'} with up to {seeds} seed(s) "
                "per controller and condition (a seed changes only the sensor noise). Success rates "
                "are k/n with a Wilson 95 % interval; medians are given with the distribution-free "
                "order-statistic interval (its coverage is printed where fewer than 6 values make "
                f"95 % impossible). Nominal values (the most frequent in the run): "
                + (", ".join(f"{k} {studies._fmt_value(k, v)}" for k, v in nominal.items()) or "none")
                + ". Defined in analysis/studies.py.")]
    if "gain_set" in varying:
        blocks += gain_set_blocks(frame)
    blocks.append(h(3, "Beyond the paper (computed from this run)"))
    sentences = studies.findings(frame)
    blocks += [p(s) for s in sentences] or [p("No peg trials to compare.")]
    peg = frame.filter(pl.col("scene") == "peg")
    heat_drawn = False
    if "misalignment_mm" in varying and peg.height:
        heat = studies.aggregate(studies.at_nominal(peg, ("misalignment_mm",)),
                                 by=("clearance_mm", "misalignment_mm"))
        path = study_figures.success_heatmaps(heat, out / "fig_study_success.png")
        if path is not None:
            heat_drawn = True
            blocks += [h(3, "Success rate: misalignment x clearance"),
                       img(path, "Success rate per controller over lateral misalignment x clearance "
                                 "(peg; other study axes at their nominal values); each cell k/n "
                                 "[Wilson 95 % interval].")]
    swept = [a for a in varying if a in studies.STUDY_AXES and not (heat_drawn and a == "misalignment_mm")]
    if swept and peg.height:
        curves = {}
        for axis in swept:
            part = studies.at_nominal(peg, (axis,))
            if "clearance_mm" in varying:
                values = sorted(set(part["clearance_mm"].drop_nulls().to_list()))
                part = part.filter(pl.col("clearance_mm") == min(
                    values, key=lambda c: (abs(c - REPRESENTATIVE_CLEARANCE_MM), c)))
            curves[axis] = studies.aggregate(part, by=(axis,))
        path = study_figures.sensitivity_curves(curves, out / "fig_study_sensitivity.png")
        if path is not None:
            blocks += [h(3, "Sensitivity curves"),
                       img(path, "Median peak contact force and insertion time (with order-statistic "
                                 "intervals) against each swept parameter, the others at their "
                                 "nominal values (peg).")]
    ranked = studies.rank(studies.aggregate(frame))
    shown = [c for c in studies.CONDITION_COLUMNS if c in ranked.columns and (c == "scene" or c in varying)]
    rows = []
    for r in ranked.iter_rows(named=True):
        rate = "—" if r["success_rate"] is None else (
            f"{r['successes']}/{r['n']} [{r['success_lo']:.2f}, {r['success_hi']:.2f}]")
        rows.append([_condition_label(r, shown), str(r["rank"]), r["controller"], Cell(rate, "num"),
                     Cell(_interval(r, "peak_contact_force_n"), "num"),
                     Cell(_interval(r, "insertion_time_s"), "num")])
    n_conditions = ranked.select(shown).unique().height if ranked.height else 0
    blocks += [h(3, "Ranking of the controllers per condition"),
               p(f"Rule: {studies.RANKING_RULE}. {n_conditions} conditions."),
               details(f"the ranking table ({len(rows)} rows)", [table(
                   ("condition", "rank", "controller", "success k/n [95 %]",
                    "peak_contact_force_n median [interval] (N)",
                    "insertion_time_s median [interval] (s)"), rows)])]
    return blocks


def build_blocks(rundir: Path, out: Path, metrics: pl.DataFrame, claims: pl.DataFrame,
                 run_problems: list[str]) -> list[Block]:
    n = metrics.height
    complete = metrics.filter(pl.col("log") == "complete").height
    diverged = metrics.filter(pl.col("status") == "diverged").height
    errored = metrics.filter(pl.col("status") == "error").height
    missing = metrics.filter(pl.col("log") == "missing").height
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    blocks = [h(1, f"forcelab report: {rundir.name}"),
              p(f"{n} trials ({complete} complete logs, {missing} without a log; {diverged} diverged, "
                f"{errored} error). "
                f"Written {stamp} from the MCAP logs in {rundir / 'trials'} alone. "
                "Lengths in the tables are in mm; stored values (metrics.parquet) are SI.")]
    blocks += [h(2, "Claims of the paper"), *claims_blocks(claims)]
    if studies.is_study(metrics.filter(pl.col("success").is_not_null())):
        blocks += [h(2, "Study: beyond the paper's conditions"), *study_blocks(out, metrics)]
    blocks += [h(2, "Figures"), *_figure_blocks(rundir, out, metrics)]
    blocks.append(h(2, "Metrics: peg-in-hole (controllers x clearance)"))
    blocks += metric_tables(metrics, "peg")
    blocks.append(h(2, "Metrics: tilted plate (controllers x initial tilt)"))
    blocks += metric_tables(metrics, "plate")
    blocks += [h(2, "Every trial"), details(f"all {n} trials", [trials_table(metrics)])]
    blocks += [h(2, "Metric definitions"), definitions_block()]
    blocks += [h(2, "What is missing"), *missing_blocks(metrics, run_problems)]
    blocks += [h(2, "Provenance"), *provenance_blocks(rundir, metrics)]
    return blocks


def write_report(rundir: str | Path, metrics: pl.DataFrame | None = None) -> dict[str, Any]:
    """Write ``RUNDIR/report/index.html``, ``report.md`` and the figures beside them.

    metrics: the metrics table (default: ``RUNDIR/metrics.parquet`` if present, else computed).
    Returns {"html": path, "markdown": path, "figures": [paths], "claims": claims table}.
    Raises RunDirError if ``rundir`` is not a run directory.
    """
    files = scan_rundir(rundir)
    rundir = files.rundir
    if metrics is None:
        saved = rundir / "metrics.parquet"
        metrics = read_parquet(saved) if saved.exists() else compute_metrics(rundir)
    out = rundir / "report"
    out.mkdir(exist_ok=True)
    claims = claims_table(metrics)
    blocks = build_blocks(rundir, out, metrics, claims, files.problems)
    html_path, md_path = out / "index.html", out / "report.md"
    _atomic_write(html_path, render_html(f"forcelab report: {rundir.name}", blocks))
    _atomic_write(md_path, render_markdown(blocks))
    figures_written = [out / b.headers[0] for b in _walk(blocks) if b.kind == "img"]
    return {"html": html_path, "markdown": md_path, "figures": figures_written, "claims": claims}


def _walk(blocks: Iterable[Block]) -> Iterable[Block]:
    for block in blocks:
        yield block
        yield from _walk(block.children)


def main(rundir: str) -> int:
    """``forcelab report RUNDIR``: metrics.parquet, the report, a summary. 0; 1 when trials of the
    index have no complete log (missing, partial or damaged: the report covers them as such); 2 with
    one line on stderr when RUNDIR is missing or not a run directory (or cannot be written)."""
    started = time.perf_counter()
    try:
        metrics = compute_metrics(rundir)
        written = write_report(rundir, metrics)
    except RunDirError as error:
        print(f"forcelab report: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        where = f" ({error.filename})" if error.filename else ""
        print(f"forcelab report: cannot write the report: {error.strerror or error}{where}",
              file=sys.stderr)
        return 2
    n = metrics.height
    diverged = metrics.filter(pl.col("status") == "diverged").height
    errored = metrics.filter(pl.col("status") == "error").height
    # an error trial has no log by design; any other trial without a complete log is missing data
    no_log = metrics.filter(pl.col("log") == "missing", pl.col("status") != "error").height
    incomplete = metrics.filter(pl.col("log").is_in(["partial", "damaged", "unreadable"])).height
    complete = metrics.filter(pl.col("log") == "complete").height
    verdicts = written["claims"]["verdict"].value_counts().sort("verdict")
    tally = ", ".join(f"{r['count']} {r['verdict']}" for r in verdicts.iter_rows(named=True))
    print(f"forcelab report: {n} trials analysed ({complete} complete logs, {incomplete} incomplete, "
          f"{no_log} missing; {diverged} diverged, {errored} error) in "
          f"{time.perf_counter() - started:.1f} s")
    print(f"  claims: {tally}")
    print(f"  wrote {Path(rundir) / 'metrics.parquet'}")
    print(f"  wrote {written['html']} and {written['markdown'].name} "
          f"({len(written['figures'])} figures)")
    if no_log or incomplete:
        print(f"forcelab report: {no_log + incomplete} trials have no complete log; run forcelab run again "
              "to finish them", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]) if len(sys.argv) == 2 else 2)
