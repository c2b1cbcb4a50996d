"""The report's study sections: what a run beyond the paper's single path shows (seeds,
sweeps, gain sets), from ``analysis.studies``' aggregates and figures."""

from __future__ import annotations

from pathlib import Path

import polars as pl

from . import naming, studies, study_figures
from .document import Block, Cell, details, fmt, h, img, p, table
from .selection import REPRESENTATIVE_CLEARANCE_MM


def _interval(row: dict, name: str) -> str:
    median = row[f"{name}_median"]
    if median is None:
        return "—"
    coverage = row[f"{name}_coverage"]
    mark = "" if coverage is None or coverage >= studies.LEVEL else f" ({coverage:.0%})"
    return (f"{fmt(name, median)} [{fmt(name, row[f'{name}_lo'])}, {fmt(name, row[f'{name}_hi'])}]"
            f"{mark} n={row[f'{name}_n']}")


def _condition_label(row: dict, columns: list[str]) -> str:
    return ", ".join(naming.setting(c, row[c]) for c in columns if row.get(c) is not None)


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
