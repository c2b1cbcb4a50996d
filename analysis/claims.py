"""The paper's claims, each tested against the metrics table by a rule that tests its mechanism.

(Longer than most modules: one test function per claim beside its rule and the claims table, so
that what the report says of the paper can be read, and checked, in one place.)

``claims_table(metrics)`` returns one row per claim of ``CLAIMS``: the claim in words, where the
paper makes it, the metric(s) that test it, the paper's value (where it gives one), the measured
value, the verdict and the rule that produced it, a note, and the individual comparisons behind
the verdict. Verdicts are computed from the metrics, never typed.

The verdicts (``VERDICTS``): *reproduced*, *partly*, *not reproduced*: the outcomes of a test;
*calibrated*: the result follows from a parameter chosen to produce it (the claim's
``calibrated_by``), so its measurement is shown but it is not evidence; *not tested*: no trial the
rule needs is in the run. Headline counts (``tally``) count the tests only.

Which trials count: the nominal ones (``label`` empty: no grid axis beyond scene, clearance, tilt,
controller and seed), except where a claim's rule names the axes it varies (friction, sensor
noise, the switch margin, the believed model, the gains). A *condition* is (scene, clearance_mm)
on the peg and (scene, tilt_deg) on the plate. Values that are null (the metric does not apply,
or could not be computed) take no part.

Seeds: a condition's value is the median over its seeds, shown with its order-statistics
confidence interval (``studies.median_interval``: 95 % where the seeds allow it, else [min, max],
whose coverage is 1 - 2^(1-n): 94 % at 5 seeds; no distribution assumed). A "larger" relation must
hold between the medians *and* between the intervals (the larger's low end beyond the smaller's
high end times the margin), so a difference inside the seeds' spread is not evidence; "similar"
is judged on the medians.

Environments and gains (``claims_by_group``): the same claims, evaluated on each environment
stiffness (``env_stiffness_n_per_m``) and each gain set (``gain_set``) of the run, as if that were
nominal; the report's claims x stiffness and claims x gains tables come from here.

Imports polars, numpy, the standard library and its own package.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import polars as pl

from contract.vocabulary import JR3_RANGE

from .selection import label_axes, nominal, varying
from .studies import median_interval

REPRODUCED, PARTLY, NOT_REPRODUCED = "reproduced", "partly", "not reproduced"
CALIBRATED, NOT_TESTED = "calibrated", "not tested"
VERDICTS = (REPRODUCED, PARTLY, NOT_REPRODUCED, CALIBRATED, NOT_TESTED)
TESTS = (REPRODUCED, PARTLY, NOT_REPRODUCED)  # the verdicts that are evidence

LARGER = 1.1
EXCESSIVE = 1.5
SIMILAR = (0.8, 1.25)
ABOUT_REPRODUCED, ABOUT_PARTLY = 0.10, 0.25
FREE_SPACE_RMSE_M = 1.0e-3
ALIGNED_DEG = 0.2
STABLE_CONTACT_FRACTION = 0.99
STABLE_RIPPLE_N = 1.0  # a tenth of the plate's F_d (10 N)
SENSOR_SHEAR_N = JR3_RANGE[1]  # the sensor's smaller force range: across the tool axis

# the laws the paper ran on its cell (Figs. 1-5): implicit, impedance with the new reference
# X_r (eqs. 11-12), hybrid impedance
PAPER_IMPEDANCE = "impedance_inner"
PAPER_LAWS = ("implicit", PAPER_IMPEDANCE, "hybrid_impedance")

ENVIRONMENT_AXIS = "env_stiffness_n_per_m"
GAINS_AXIS = "gain_set"

VERDICT_RULES = {
    "comparison": "reproduced if the claimed relation holds in every comparison (one per matched "
                  "condition and metric), partly if in at least half, not reproduced otherwise; "
                  "not tested without a comparison",
    "about": "median of the tested trials within 10 % of the paper's value: reproduced; within "
             "25 %: partly; beyond: not reproduced; not tested without a trial",
    "calibrated": "the result follows from a parameter chosen to produce it: its measurement is "
                  "shown, and it is not counted as evidence",
    "seeds": "a condition's value is the median over its seeds, shown with the order-statistics "
             "confidence interval of the median (95 % where the seeds allow, else the range: 94 % "
             "at 5 seeds); a 'larger' relation must hold between the medians and between the "
             "intervals",
}


@dataclass(frozen=True)
class Result:
    measured: str
    verdict: str
    details: list[str]


@dataclass(frozen=True)
class Claim:
    key: str
    section: str
    claim: str
    metrics: tuple[str, ...]
    paper_value: str
    rule: str
    note: str
    test: Callable[[pl.DataFrame], Result]
    calibrated_by: str = ""  # the chosen parameter(s) the result follows from; "" = a test


@dataclass(frozen=True)
class Spread:
    """One condition's value over its seeds: median and range."""

    median: float
    lo: float
    hi: float
    n: int

    @classmethod
    def of(cls, values: list[float]) -> Spread:
        median, lo, hi, _ = median_interval(values)
        return cls(median, lo, hi, len(values))

    def text(self, metric: str) -> str:
        if self.n == 1:
            return _fmt(self.median, metric)
        return f"{_fmt(self.median, metric)} [{_fmt(self.lo, metric)}, {_fmt(self.hi, metric)}; {self.n} seeds]"


# --- selecting and matching trials -----------------------------------------------------------------

def _condition(row: dict) -> str:
    if row["scene"] == "peg":
        return f"peg c={row['clearance_mm']:g} mm"
    return f"plate tilt={row['tilt_deg']:g} deg"


def _order(key: tuple) -> tuple:
    """Sort key of a per_condition key: scene, then the condition's number."""
    scene, _, rest = str(key[0]).partition(" ")
    number = rest.split("=")[-1].split(" ")[0]
    try:
        value = float(number)
    except ValueError:
        value = math.inf
    return (scene, value, *(str(k) for k in key[1:]))


def per_condition(frame: pl.DataFrame, controller: str, metric: str,
                  scenes: tuple[str, ...] = ("peg", "plate"),
                  extra: tuple[str, ...] = ()) -> dict[tuple, Spread]:
    """{(condition, *extra values): the seeds' Spread of ``metric``} for one controller."""
    if metric not in frame.columns or any(k not in frame.columns for k in extra):
        return {}
    rows = frame.filter(pl.col("controller") == controller, pl.col("scene").is_in(list(scenes)),
                        pl.col(metric).is_not_null())
    groups: dict[tuple, list[float]] = {}
    for row in rows.iter_rows(named=True):
        key = (_condition(row), *(row.get(k) for k in extra))
        groups.setdefault(key, []).append(float(row[metric]))
    return {key: Spread.of(values) for key, values in groups.items()}


def fraction_verdict(holds: int, total: int) -> str:
    if total == 0:
        return NOT_TESTED
    if holds == total:
        return REPRODUCED
    return PARTLY if holds * 2 >= total else NOT_REPRODUCED


def about_verdict(measured: float | None, paper: float) -> str:
    if measured is None or not math.isfinite(measured):
        return NOT_TESTED
    error = abs(measured - paper) / abs(paper)
    if error <= ABOUT_REPRODUCED:
        return REPRODUCED
    return PARTLY if error <= ABOUT_PARTLY else NOT_REPRODUCED


def _fmt(value: float, metric: str) -> str:
    if metric.endswith("_m"):
        return f"{value * 1000:.3g} mm"
    if metric.endswith("_nm"):
        return f"{value:.3g} N m"
    if metric.endswith("_n"):
        return f"{value:.3g} N"
    if metric.endswith("_s"):
        return f"{value:.3g} s"
    if metric.endswith("_deg"):
        return f"{value:.3g} deg"
    return f"{value:.3g}"


def relation_holds(relation: str, a: Spread, b: Spread) -> bool:
    """``larger`` (a > 1.1 b), ``excessive`` (a > 1.5 b), ``smaller`` (b > 1.1 a): on the medians and
    on the seeds' ranges; ``similar`` (ratio of the medians within [0.8, 1.25])."""
    if relation in ("larger", "excessive"):
        margin = LARGER if relation == "larger" else EXCESSIVE
        return a.median > margin * b.median and a.lo > margin * b.hi
    if relation == "smaller":
        return relation_holds("larger", b, a)
    if relation == "similar":
        x, y = a.median, b.median
        if abs(x) < 1e-12 and abs(y) < 1e-12:
            return True
        if y == 0 or x / y <= 0:
            return False
        return SIMILAR[0] <= x / y <= SIMILAR[1]
    raise ValueError(f"unknown relation {relation!r}")


def _verdict_word(ok: bool) -> str:
    return "holds" if ok else "does not hold"


def compare(frame: pl.DataFrame, a: str, b: str, metrics: tuple[str, ...], relation: str,
            scenes: tuple[str, ...] = ("peg", "plate"),
            extra: tuple[str, ...] = ()) -> tuple[int, int, list[str]]:
    """Comparisons of controller a against b at matched conditions (and ``extra`` values)."""
    holds = total = 0
    details = []
    for metric in metrics:
        va = per_condition(frame, a, metric, scenes, extra)
        vb = per_condition(frame, b, metric, scenes, extra)
        for key in sorted(set(va) & set(vb), key=_order):
            ok = relation_holds(relation, va[key], vb[key])
            holds, total = holds + ok, total + 1
            details.append(f"{_key_text(key, extra)}: {metric} {a} {va[key].text(metric)} vs {b} "
                           f"{vb[key].text(metric)} -> {_verdict_word(ok)}")
    return holds, total, details


def _key_text(key: tuple, extra: tuple[str, ...]) -> str:
    return ", ".join([str(key[0]), *(f"{name} {value:g}" if isinstance(value, float) else
                                     f"{name} {value}" for name, value in zip(extra, key[1:]))])


def _medians(frame: pl.DataFrame, controllers: tuple[str, ...], metric: str,
             scenes: tuple[str, ...]) -> str:
    parts = []
    for c in controllers:
        values = [s.median for s in per_condition(frame, c, metric, scenes).values()]
        if values:
            parts.append(f"{c} {_fmt(float(np.median(values)), metric)}")
    return ", ".join(parts) if parts else "no data"


def _missing(frame: pl.DataFrame, controllers: tuple[str, ...], scenes: tuple[str, ...]) -> str:
    present = set(frame.filter(pl.col("scene").is_in(list(scenes)))["controller"].to_list())
    absent = [c for c in controllers if c not in present]
    return f"no {'/'.join(scenes)} trials of {', '.join(absent)}" if absent else "no matched data"


def _tally(parts: list[tuple[int, int, list[str]]]) -> tuple[int, int, list[str]]:
    return (sum(p[0] for p in parts), sum(p[1] for p in parts), [d for p in parts for d in p[2]])


def _judged(comparisons: list[tuple[bool, str]]) -> tuple[int, int, list[str]]:
    """(holds, total, details) of (holds?, what was compared) pairs."""
    return (sum(ok for ok, _ in comparisons), len(comparisons),
            [f"{text} -> {_verdict_word(ok)}" for ok, text in comparisons])


def _each_trial(frame: pl.DataFrame, controllers: tuple[str, ...], scenes: tuple[str, ...],
                metric: str, holds: Callable[[dict], bool], shown: Callable[[dict], str],
                extra: tuple[str, ...] = ()) -> tuple[int, int, list[str]]:
    """One comparison per trial of ``controllers`` in ``scenes`` with ``metric`` not null."""
    if metric not in frame.columns or any(k not in frame.columns for k in extra):
        return 0, 0, []
    rows = frame.filter(pl.col("controller").is_in(list(controllers)),
                        pl.col("scene").is_in(list(scenes)), pl.col(metric).is_not_null())
    details, ok_count = [], 0
    for row in rows.sort("controller", "scene", "clearance_mm", "tilt_deg", "seed").iter_rows(named=True):
        ok = holds(row)
        ok_count += ok
        variation = "".join(f", {k} {row[k]}" for k in extra)
        details.append(f"{_condition(row)}, {row['controller']}, seed {row['seed']}{variation}: "
                       f"{shown(row)} -> {_verdict_word(ok)}")
    return ok_count, len(details), details


# --- the tests ---------------------------------------------------------------------------------------

def _comparison_result(frame, a, bs, metrics, relation, scenes, what, extra=()) -> Result:
    holds, total, details = _tally([compare(frame, a, b, metrics, relation, scenes, extra) for b in bs])
    if total == 0:
        return Result(_missing(frame, (a, *bs), scenes), NOT_TESTED, [])
    medians = "; ".join(f"{m}: {_medians(frame, (a, *bs), m, scenes)}" for m in metrics)
    return Result(f"{what} in {holds}/{total} comparisons (medians over conditions: {medians})",
                  fraction_verdict(holds, total), details)


def check_implicit_vs_impedance(m: pl.DataFrame) -> Result:
    return _comparison_result(nominal(m), "implicit", (PAPER_IMPEDANCE,),
                              ("peak_contact_force_n", "steady_force_error_n", "peak_torque_nm"),
                              "larger", ("peg", "plate"), "implicit larger by > 10 %")


def check_impedance_performs(m: pl.DataFrame) -> Result:
    def inserted(row: dict) -> bool:
        peak = row["peak_contact_force_n"]
        return bool(row["success"]) and peak is not None and peak < SENSOR_SHEAR_N

    def shown(row: dict) -> str:
        peak = row["peak_contact_force_n"]
        return f"success {row['success']}, peak {'null' if peak is None else _fmt(peak, 'peak_contact_force_n')}"

    holds, total, details = _each_trial(nominal(m), (PAPER_IMPEDANCE,), ("peg",), "success", inserted, shown)
    if total == 0:
        return Result(_missing(m, (PAPER_IMPEDANCE,), ("peg",)), NOT_TESTED, [])
    return Result(f"inserted with peak force < {SENSOR_SHEAR_N:g} N in {holds}/{total} peg trials",
                  fraction_verdict(holds, total), details)


def check_free_space(m: pl.DataFrame) -> Result:
    f = nominal(m)
    holds, total, details = _each_trial(
        f, (PAPER_IMPEDANCE,), ("peg", "plate"), "tracking_rmse_m",
        lambda r: r["tracking_rmse_m"] < FREE_SPACE_RMSE_M,
        lambda r: f"RMSE {_fmt(r['tracking_rmse_m'], 'tracking_rmse_m')}")
    if total == 0:
        return Result(_missing(f, (PAPER_IMPEDANCE,), ("peg", "plate")), NOT_TESTED, [])
    values = f.filter(pl.col("controller") == PAPER_IMPEDANCE,
                      pl.col("tracking_rmse_m").is_not_null())["tracking_rmse_m"].to_numpy()
    return Result(f"RMSE < 1 mm in {holds}/{total} trials (median "
                  f"{_fmt(float(np.median(values)), 'tracking_rmse_m')}, max "
                  f"{_fmt(float(values.max()), 'tracking_rmse_m')})",
                  fraction_verdict(holds, total), details)


def _with_ratios(frame: pl.DataFrame) -> pl.DataFrame:
    """Realised over target impedance, where both are in the table."""
    pairs = {"stiffness_ratio": ("realised_stiffness_n_per_m", "target_stiffness_n_per_m"),
             "damping_ratio": ("realised_damping_ns_per_m", "target_damping_ns_per_m")}
    columns = [(pl.col(r) / pl.col(t)).alias(name) for name, (r, t) in pairs.items()
               if r in frame.columns and t in frame.columns]
    return frame.with_columns(columns) if columns else frame


def _realised_impedance(frame: pl.DataFrame, controllers: tuple[str, ...],
                        extra: tuple[str, ...] = ()) -> tuple[int, int, list[str]]:
    """Per trial in contact: realised stiffness and damping within a ratio of 0.8-1.25 of the
    target. A trial that touched but held no contact long enough to fit does not hold."""
    f = _with_ratios(frame)
    if "stiffness_ratio" not in f.columns:
        return 0, 0, []
    f = f.filter(pl.col("contact_onset_s").is_not_null(), pl.col("target_stiffness_n_per_m").is_not_null())
    parts = []
    for ratio, what in (("stiffness_ratio", "K"), ("damping_ratio", "B")):
        shown = f.with_columns(pl.col(ratio).fill_null(math.nan))
        parts.append(_each_trial(
            shown, controllers, ("peg", "plate"), ratio,
            lambda r, ratio=ratio: SIMILAR[0] <= r[ratio] <= SIMILAR[1],
            lambda r, ratio=ratio, what=what: (f"realised {what} / target {r[ratio]:.3g}" if math.isfinite(r[ratio])
                                               else f"{what}: no sustained contact to identify it"),
            extra))
    return _tally(parts)


def check_mass_spring_damper(m: pl.DataFrame) -> Result:
    holds, total, details = _realised_impedance(nominal(m), (PAPER_IMPEDANCE,))
    if total == 0:
        return Result("no impedance_inner trial with an identified in-contact impedance", NOT_TESTED, [])
    return Result(f"realised K and B within 0.8-1.25 x Kd, Bd in {holds}/{total} comparisons",
                  fraction_verdict(holds, total), details)


def _about(m: pl.DataFrame, metric: str, paper: float, scale: float, unit: str) -> Result:
    f = nominal(m).filter(pl.col("controller") == PAPER_IMPEDANCE, pl.col("scene") == "peg",
                          pl.col(metric).is_not_null()).sort("clearance_mm")
    if f.height == 0:
        return Result(_missing(f, (PAPER_IMPEDANCE,), ("peg",)), NOT_TESTED, [])
    values = f[metric].to_numpy()
    median = float(np.median(values))
    details = [f"{_condition(r)}, seed {r['seed']}: {r[metric] * scale:.3g} {unit}" for r in f.iter_rows(named=True)]
    return Result(f"median {median * scale:.3g} {unit} (range {values.min() * scale:.3g}-"
                  f"{values.max() * scale:.3g} {unit}, {len(values)} trials)",
                  about_verdict(median, paper), details)


def check_contact_onset(m: pl.DataFrame) -> Result:
    return _about(m, "contact_onset_s", 2.0, 1.0, "s")


def check_reference_shift(m: pl.DataFrame) -> Result:
    return _about(m, "reference_shift_z_m", 0.014, 100.0, "cm")


def check_hybrid_like_impedance(m: pl.DataFrame) -> Result:
    f = nominal(m).with_columns(pl.col("success").cast(pl.Float64).alias("success_value"))
    holds = total = 0
    details: list[str] = []
    for metric in ("success_value", "peak_contact_force_n", "insertion_time_s",
                   "reference_shift_z_m"):
        va = per_condition(f, "hybrid_impedance", metric, ("peg",))
        vb = per_condition(f, PAPER_IMPEDANCE, metric, ("peg",))
        for key in sorted(set(va) & set(vb), key=_order):
            x, y = va[key], vb[key]
            if metric == "success_value":
                ok, name = x.median == y.median, "success rate"
                sx, sy = f"{x.median:.3g}", f"{y.median:.3g}"
            else:
                ok, name = relation_holds("similar", x, y), metric
                sx, sy = x.text(metric), y.text(metric)
            holds, total = holds + ok, total + 1
            details.append(f"{key[0]}: {name} hybrid_impedance {sx} vs {PAPER_IMPEDANCE} {sy} -> "
                           f"{_verdict_word(ok)}")
    if total == 0:
        return Result(_missing(f, ("hybrid_impedance", PAPER_IMPEDANCE), ("peg",)), NOT_TESTED, [])
    return Result(f"similar in {holds}/{total} comparisons (success equal; peak force, insertion "
                  "time, reference shift within a ratio of 0.8-1.25)",
                  fraction_verdict(holds, total), details)


def check_abrupt_switch(m: pl.DataFrame) -> Result:
    f = varying(m, ("switch_margin_mm",))
    extra = ("switch_margin_mm",) if "switch_margin_mm" in f.columns else ()
    return _comparison_result(f, "hybrid_pf_abrupt", ("hybrid_pf",),
                              ("switch_torque_jump_nm", "switch_transient_n"), "excessive",
                              ("peg", "plate"), "abrupt > 1.5 x interpolated", extra)


def _kdf(gains: str | None) -> str:
    """The Kdf a trial ran with, as the spec's override (``nominal`` without one)."""
    value = json.loads(gains or "{}").get("kdf")
    return "nominal" if value is None else f"{float(value):g}"


def check_force_derivative(m: pl.DataFrame) -> Result:
    f = varying(m, ("sensor_noise_n", GAINS_AXIS))
    if "gains" not in f.columns or "sensor_noise_n" not in f.columns:
        return Result("no hybrid_pf trials with a sensor-noise and Kdf sweep", NOT_TESTED, [])
    f = f.filter(pl.col("controller") == "hybrid_pf").with_columns(
        pl.col("gains").map_elements(_kdf, return_dtype=pl.Utf8).alias("kdf"))
    holds = total = 0
    details: list[str] = []
    for metric in ("torque_ripple_nm", "force_ripple_n"):
        values = per_condition(f, "hybrid_pf", metric, extra=("sensor_noise_n", "kdf"))
        for key in sorted(values, key=_order):
            condition, noise, kdf = key
            base = values.get((condition, noise, "0"))
            if kdf == "0" or base is None or not noise:
                continue
            ok = relation_holds("larger", values[key], base)
            holds, total = holds + ok, total + 1
            details.append(f"{condition}, noise {noise:g} N: {metric} at Kdf {kdf} "
                           f"{values[key].text(metric)} vs Kdf 0 {base.text(metric)} -> {_verdict_word(ok)}")
    if total == 0:
        return Result("no hybrid_pf trials with a sensor-noise and Kdf sweep (Kdf 0 among them)",
                      NOT_TESTED, [])
    return Result(f"the force derivative raises ripple by > 10 % in {holds}/{total} comparisons",
                  fraction_verdict(holds, total), details)


def _friction_pairs(m: pl.DataFrame, controller: str, metric: str) -> dict[tuple, tuple[Spread, Spread]]:
    """{condition: (metric with friction, without)}, from nominal and friction-only trials."""
    frame = varying(m, ("friction",))
    if "friction" not in frame.columns:
        return {}
    frame = frame.filter(pl.col("friction").is_not_null())
    on = per_condition(frame.filter(pl.col("friction")), controller, metric)
    off = per_condition(frame.filter(~pl.col("friction")), controller, metric)
    return {key: (on[key], off[key]) for key in set(on) & set(off)}


def _friction_comparisons(m: pl.DataFrame, controller: str, metric: str, what: str,
                          relation: str) -> tuple[int, int, list[str]]:
    holds, details = 0, []
    pairs = _friction_pairs(m, controller, metric)
    for key, (on, off) in sorted(pairs.items(), key=lambda kv: _order(kv[0])):
        ok = relation_holds(relation, on, off)
        holds += ok
        details.append(f"{key[0]}: {controller} {what} with friction {on.text(metric)} vs without "
                       f"{off.text(metric)} -> {_verdict_word(ok)}")
    return holds, len(pairs), details


def _with_impedance_error(frame: pl.DataFrame) -> pl.DataFrame:
    f = _with_ratios(frame)
    if "stiffness_ratio" not in f.columns:
        return f
    return f.with_columns((pl.col("stiffness_ratio") - 1.0).abs().alias("stiffness_error"))


def check_friction_degrades(m: pl.DataFrame) -> Result:
    f = _with_impedance_error(m)
    holds, total, details = _tally([
        _friction_comparisons(f, "impedance", "tracking_rmse_m", "free-space RMSE", "larger"),
        _friction_comparisons(f, "impedance", "stiffness_error", "|realised K / Kd - 1|", "larger")])
    if total == 0:
        return Result("no impedance trials with friction off and on at matched conditions",
                      NOT_TESTED, [])
    return Result(f"friction worsens eq. 10's impedance by > 10 % in {holds}/{total} comparisons "
                  "(free-space RMSE; realised stiffness error in contact)",
                  fraction_verdict(holds, total), details)


def check_inner_loop_nullifies(m: pl.DataFrame) -> Result:
    with_friction = nominal(m).filter(pl.col("friction").fill_null(True))
    parts = [compare(with_friction, "impedance", PAPER_IMPEDANCE, ("tracking_rmse_m",), "larger")]
    plain = _friction_pairs(m, "impedance", "tracking_rmse_m")
    inner = _friction_pairs(m, PAPER_IMPEDANCE, "tracking_rmse_m")
    rises = []
    for key in sorted(set(plain) & set(inner), key=_order):
        rise_plain = plain[key][0].median - plain[key][1].median
        rise_inner = inner[key][0].median - inner[key][1].median
        ok = rise_plain > 0 and rise_inner < (LARGER - 1.0) * rise_plain
        rises.append((ok, f"{key[0]}: friction's RMSE increase {PAPER_IMPEDANCE} "
                          f"{_fmt(rise_inner, 'tracking_rmse_m')} vs impedance "
                          f"{_fmt(rise_plain, 'tracking_rmse_m')} (must be < 10 % of it)"))
    parts.append(_judged(rises))
    # in contact: the commanded impedance with friction on and off, and with a wrong believed model
    model_axes = ("friction", "model_mass_scale")
    parts.append(_realised_impedance(varying(m, model_axes), (PAPER_IMPEDANCE,),
                                     tuple(a for a in model_axes if a in m.columns)))
    # and contact stays stable with friction off
    off = varying(m, ("friction",))
    if "friction" in off.columns and "in_contact_fraction" in off.columns:
        off = off.filter(pl.col("friction") == False)  # noqa: E712 - a polars expression
        parts.append(_each_trial(off, (PAPER_IMPEDANCE,), ("peg", "plate"), "in_contact_fraction",
                                 lambda r: r["in_contact_fraction"] >= STABLE_CONTACT_FRACTION,
                                 lambda r: f"friction off, in contact {r['in_contact_fraction']:.3g} of the settled time"))
    holds, total, details = _tally(parts)
    if total == 0:
        return Result(_missing(with_friction, ("impedance", PAPER_IMPEDANCE), ("peg", "plate")), NOT_TESTED, [])
    return Result(f"holds in {holds}/{total} comparisons (free space: RMSE with friction "
                  f"{_medians(with_friction, ('impedance', PAPER_IMPEDANCE), 'tracking_rmse_m', ('peg', 'plate'))}; "
                  "in contact: realised impedance and contact with friction off)",
                  fraction_verdict(holds, total), details)


PLATE_LAWS = (PAPER_IMPEDANCE, "hybrid_impedance")  # the paper's Figs. 4 and 5


def check_plate_aligns(m: pl.DataFrame) -> Result:
    holds, total, details = _each_trial(
        nominal(m), PLATE_LAWS, ("plate",), "final_tilt_deg",
        lambda r: abs(r["final_tilt_deg"]) < ALIGNED_DEG, lambda r: f"final tilt {r['final_tilt_deg']:.3g} deg")
    if total == 0:
        return Result(_missing(m, PLATE_LAWS, ("plate",)), NOT_TESTED, [])
    return Result(f"|final tilt| < {ALIGNED_DEG} deg in {holds}/{total} plate trials",
                  fraction_verdict(holds, total), details)


def check_plate_contact_stable(m: pl.DataFrame) -> Result:
    def stable(r: dict) -> bool:
        return (r["in_contact_fraction"] >= STABLE_CONTACT_FRACTION and r["force_ripple_n"] is not None
                and r["force_ripple_n"] < STABLE_RIPPLE_N)

    def shown(r: dict) -> str:
        ripple = "null" if r["force_ripple_n"] is None else f"{r['force_ripple_n']:.3g} N"
        return (f"in contact {r['in_contact_fraction']:.3g} of the settled time, force ripple {ripple}, "
                f"{r['contact_losses']} contact losses")

    f = nominal(m)
    if "force_ripple_n" not in f.columns:
        return Result("no in-contact fraction and force ripple in the metrics", NOT_TESTED, [])
    holds, total, details = _each_trial(f, PLATE_LAWS, ("plate",), "in_contact_fraction", stable, shown)
    if total == 0:
        return Result(_missing(m, PLATE_LAWS, ("plate",)), NOT_TESTED, [])
    return Result(f"in contact >= {STABLE_CONTACT_FRACTION:g} of the settled time with force ripple "
                  f"< {STABLE_RIPPLE_N:g} N in {holds}/{total} plate trials",
                  fraction_verdict(holds, total), details)


def check_force_vs_position(m: pl.DataFrame) -> Result:
    f = nominal(m).with_columns(pl.col("success").cast(pl.Float64).alias("success_rate"))
    parts = [compare(f, "joint_pd", law, ("peak_contact_force_n",), "larger") for law in PAPER_LAWS]
    position = per_condition(f, "joint_pd", "success_rate")
    for law in PAPER_LAWS:
        force = per_condition(f, law, "success_rate")
        keys = sorted(set(position) & set(force), key=_order)
        parts.append(_judged([(force[key].median >= position[key].median,
                                f"{key[0]}: success rate {law} {force[key].median:.3g} vs joint_pd "
                                f"{position[key].median:.3g}") for key in keys]))
    holds, total, details = _tally(parts)
    if total == 0:
        return Result(_missing(f, ("joint_pd", *PAPER_LAWS), ("peg", "plate")), NOT_TESTED, [])
    return Result(f"holds in {holds}/{total} comparisons (position control's peak force larger by "
                  f"> 10 %, and the force law succeeds at least as often; peak force: "
                  f"{_medians(f, ('joint_pd', *PAPER_LAWS), 'peak_contact_force_n', ('peg', 'plate'))})",
                  fraction_verdict(holds, total), details)


CLAIMS: tuple[Claim, ...] = (
    Claim("implicit_vs_impedance", "3.2.1",
          "Implicit (stiffness) control gives extremely large contact forces and degenerated "
          "force control, against impedance control.",
          ("peak_contact_force_n", "steady_force_error_n", "peak_torque_nm"), "qualitative",
          "comparison: implicit > 1.1 x impedance_inner per condition (both scenes) on peak force, "
          "steady force error and peak joint torque",
          "The paper's impedance experiments use the new reference X_r (eqs. 11-12): "
          "impedance_inner. On the peg both laws have the same 600 N/m Z stiffness.",
          check_implicit_vs_impedance),
    Claim("impedance_performs", "3.2.2",
          "Impedance control performs well in transient and steady state: the peg goes in without "
          "excessive force.",
          ("success", "peak_contact_force_n"), "qualitative",
          "comparison: per peg trial of impedance_inner, success and peak force < 100 N (the "
          "sensor's range across the tool axis)", "", check_impedance_performs),
    Claim("free_space_tracking", "3.2.2",
          "Out of contact the end-effector follows the desired trajectory (X_r = X_d).",
          ("tracking_rmse_m",), "qualitative",
          "comparison: free-space RMSE < 1 mm in each impedance_inner trial (both scenes)", "",
          check_free_space),
    Claim("mass_spring_damper", "3.2.2",
          "In contact the manipulator behaves as a mass-spring-damper system with the desired "
          "impedance parameters.",
          ("realised_stiffness_n_per_m", "realised_damping_ns_per_m"), "qualitative",
          "comparison: per impedance_inner trial (both scenes), the stiffness and damping "
          "identified from the log in contact within 0.8-1.25 x the commanded Kd, Bd",
          "The fit (analysis/metrics.py) regresses the contact force on X - X_d and its rates "
          "along the task's compliant axis.", check_mass_spring_damper),
    Claim("contact_at_2s", "3.2.2", "Contact with the hole is made about 2 s after the start.",
          ("contact_onset_s",), "about 2 s", "about: median contact onset of impedance_inner "
          "(peg) vs 2 s", "", check_contact_onset,
          calibrated_by="the approach (17.5 mm at 10 mm/s with 0.5 s ramps) was chosen to meet the "
                        "entry face 2.0 s after the start"),
    Claim("reference_shift_1p4cm", "3.2.2",
          "In contact the new reference trajectory rises about 1.4 cm above the original one.",
          ("reference_shift_z_m",), "about 1.4 cm", "about: median reference shift of "
          "impedance_inner (peg) vs 1.4 cm", "", check_reference_shift,
          calibrated_by="the desired path runs 14 mm below the bore axis (misalignment_mm = -14) "
                        "with a 15 mm chamfer, so the shift is |misalignment| - clearance / 2 "
                        "(14.0, 13.75, 13.5, 9.0 mm); the paper states neither"),
    Claim("hybrid_like_impedance", "3.2.3",
          "Hybrid impedance control performs like impedance control.",
          ("success", "peak_contact_force_n", "insertion_time_s", "reference_shift_z_m"),
          "qualitative", "comparison: hybrid_impedance vs impedance_inner per clearance (peg): "
          "success rate equal, other metrics within a ratio of 0.8-1.25", "",
          check_hybrid_like_impedance),
    Claim("abrupt_switch_transient", "2.4",
          "An abrupt switch of the selection matrix causes excessive torque and a contact-force "
          "transient; interpolating it avoids that.",
          ("switch_torque_jump_nm", "switch_transient_n"), "qualitative",
          "comparison: hybrid_pf_abrupt > 1.5 x hybrid_pf (the 5-step ramp), per condition and "
          "switch margin (both scenes), on the joint-torque jump over the switch and the peak "
          "contact force after it",
          "Both laws switch at the same distance of the TCP before the contact surface along the "
          "approach (switch_margin_mm), by position alone.", check_abrupt_switch),
    Claim("force_derivative_noise", "2.4",
          "The derivative of the noisy force signal is difficult to use in hybrid position/force "
          "control (hence hybrid impedance, which needs none).",
          ("torque_ripple_nm", "force_ripple_n"), "qualitative",
          "comparison: hybrid_pf at each sensor noise > 0 and each Kdf > 0 (nominal, 10 x) > 1.1 x "
          "the same trial at Kdf = 0, on torque ripple and force ripple",
          "Needs a sweep of sensor_noise_n and of Kdf (gain sets overriding kdf, 0 among them); "
          "not tested without it.", check_force_derivative),
    Claim("friction_degrades_impedance", "2.3",
          "Joint friction makes the expected impedance hard to achieve with model-based "
          "impedance control (eq. 10).",
          ("tracking_rmse_m", "realised_stiffness_n_per_m"), "qualitative",
          "comparison: impedance with friction > 1.1 x without, per matched pair, on free-space "
          "RMSE and on the realised stiffness' error |K / Kd - 1| in contact",
          "Needs trials with friction off as well as on; not tested without them.",
          check_friction_degrades),
    Claim("inner_loop_nullifies_friction", "2.3",
          "The inner position loop (eqs. 11-12) nullifies the effect of joint friction.",
          ("tracking_rmse_m", "realised_stiffness_n_per_m", "in_contact_fraction"), "qualitative",
          "comparison: in free space, impedance > 1.1 x impedance_inner (RMSE, with friction) and "
          "impedance_inner's friction-caused rise < 10 % of impedance's; in contact, "
          "impedance_inner's realised K and B within 0.8-1.25 x Kd, Bd with friction on and off "
          "and with a wrong believed mass, and in contact >= 0.99 of the settled time with "
          "friction off", "", check_inner_loop_nullifies),
    Claim("plate_aligns", "3.3",
          "From a small initial tilt the plate turns parallel to the environment.",
          ("final_tilt_deg",), "qualitative",
          "comparison: |final tilt| < 0.2 deg in each plate trial of impedance_inner and "
          "hybrid_impedance (Figs. 4, 5)", "", check_plate_aligns),
    Claim("plate_contact_stable", "3.3",
          "Contact with the environment stays stable while the plate aligns.",
          ("in_contact_fraction", "force_ripple_n", "contact_losses"), "qualitative",
          "comparison: after a 0.5 s settling window, in contact >= 0.99 of the time and force "
          "ripple < 1 N (a tenth of F_d) in each plate trial of impedance_inner and "
          "hybrid_impedance; contact losses are shown beside", "", check_plate_contact_stable),
    Claim("force_control_lowers_forces", "4",
          "Force control lowers contact forces compared with position control.",
          ("peak_contact_force_n", "success"), "qualitative",
          "comparison: per condition (both scenes), joint_pd's peak force > 1.1 x that of each "
          "law the paper ran (implicit, impedance_inner, hybrid_impedance), and each succeeds at "
          "least as often as joint_pd",
          "eq. 10 and hybrid position/force control were not run on the paper's cell.",
          check_force_vs_position),
)

CLAIM_COLUMNS = ("key", "section", "claim", "metrics", "paper_value", "measured", "verdict",
                 "rule", "note", "details")


def evaluate_claim(claim: Claim, metrics: pl.DataFrame) -> Result:
    try:
        result = claim.test(metrics)
    except Exception as error:  # noqa: BLE001 - a broken test must show, not hide the table
        return Result(f"test failed: {type(error).__name__}: {error}", NOT_TESTED, [])
    if result.verdict == NOT_TESTED and metrics.height and nominal(metrics).height == 0:
        return Result(result.measured + " (no trial at the nominal parameters: every trial has a "
                      "label)", result.verdict, result.details)
    if claim.calibrated_by:
        return Result(result.measured, CALIBRATED,
                      [f"the test alone would say: {result.verdict}", *result.details])
    return result


def claims_table(metrics: pl.DataFrame) -> pl.DataFrame:
    """One row per claim (columns ``CLAIM_COLUMNS``), verdicts computed from ``metrics``."""
    rows = []
    for claim in CLAIMS:
        result = evaluate_claim(claim, metrics)
        note = claim.note
        if claim.calibrated_by:
            note = (f"Calibrated: {claim.calibrated_by}. " + note).strip()
        rows.append({"key": claim.key, "section": claim.section, "claim": claim.claim,
                     "metrics": ", ".join(claim.metrics), "paper_value": claim.paper_value,
                     "measured": result.measured, "verdict": result.verdict,
                     "rule": claim.rule, "note": note, "details": result.details})
    return pl.DataFrame(rows, schema={c: (pl.List(pl.Utf8) if c == "details" else pl.Utf8)
                                      for c in CLAIM_COLUMNS})


def tally(claims: pl.DataFrame) -> dict[str, int]:
    """{verdict: count} over ``VERDICTS``; the headline's numbers are those of ``TESTS``."""
    counts = dict(zip(*claims["verdict"].value_counts().to_dict(as_series=False).values()))
    return {v: int(counts.get(v, 0)) for v in VERDICTS}


# --- the same claims per environment and per gain set ----------------------------------------------

def _strip_axis(frame: pl.DataFrame, axis: str) -> pl.DataFrame:
    """The frame with ``axis`` taken out of every label: its trials count as nominal there."""
    labels = ["-".join(f for f in label_axes(label) if not f.startswith(axis))
              for label in frame["label"].fill_null("").to_list()]
    return frame.with_columns(pl.Series("label", labels, dtype=pl.Utf8))


@dataclass(frozen=True)
class Group:
    axis: str  # ENVIRONMENT_AXIS or GAINS_AXIS
    value: object
    headline: bool  # the group of the run's unlabelled trials
    trials: int

    @property
    def name(self) -> str:
        if self.axis == ENVIRONMENT_AXIS:
            return "rigid" if self.value == 0 else f"{self.value:.0e} N/m".replace("e+0", "e")
        return f"gains: {self.value}"


def groups(metrics: pl.DataFrame, axis: str) -> list[tuple[Group, pl.DataFrame]]:
    """The run split along ``axis`` (environment stiffness or gain set): each value's trials, that
    axis stripped from their labels; a value none of whose trials is then nominal is left out.
    Groups are ordered by value (environment: stiffest last, rigid at the end); the headline group
    is that of the run's unlabelled trials."""
    if axis not in metrics.columns or "label" not in metrics.columns or metrics.height == 0:
        return []
    values = [v for v in metrics[axis].unique().to_list() if v is not None]
    headline = set(nominal(metrics)[axis].unique().to_list())
    if axis == ENVIRONMENT_AXIS:
        values.sort(key=lambda v: math.inf if v == 0 else v)
    else:
        values.sort(key=lambda v: (v != "default", v))
    out = []
    for value in values:
        if axis == GAINS_AXIS and value == "default":
            frame = metrics  # as the headline: gain sets that only sweep a gain stay labelled
        else:
            frame = _strip_axis(metrics.filter(pl.col(axis) == value), axis)
        if axis == GAINS_AXIS and value != "default":
            frame = frame.filter(pl.col(ENVIRONMENT_AXIS).is_in(list(headline_values(metrics))))
        if nominal(frame).height == 0:
            continue  # a value that only sweeps beside another axis (a Kdf set with the noise) is no column
        out.append((Group(axis, value, value in headline, frame.height), frame))
    return out


def headline_values(metrics: pl.DataFrame) -> set:
    """The environment stiffness(es) of the run's unlabelled trials."""
    return set(nominal(metrics)[ENVIRONMENT_AXIS].unique().to_list()) if ENVIRONMENT_AXIS in metrics.columns else set()


def claims_by_group(metrics: pl.DataFrame, axis: str) -> list[tuple[Group, pl.DataFrame]]:
    """(group, claims table) per value of ``axis``, for runs that vary it (two values or more)."""
    split = groups(metrics, axis)
    if len(split) < 2:
        return []
    return [(group, claims_table(frame)) for group, frame in split]


def holds_over(tables: list[tuple[Group, pl.DataFrame]]) -> dict[str, str]:
    """{claim key: the groups where the claim is reproduced, in words} across a group axis."""
    out = {}
    for claim in CLAIMS:
        where = [g.name for g, t in tables
                 if t.filter(pl.col("key") == claim.key)["verdict"].item() == REPRODUCED]
        tested = [g.name for g, t in tables
                  if t.filter(pl.col("key") == claim.key)["verdict"].item() in TESTS]
        if claim.calibrated_by:
            out[claim.key] = "calibrated"
        elif not tested:
            out[claim.key] = "not tested"
        elif len(where) == len(tested):
            out[claim.key] = f"reproduced at every tested value ({', '.join(where)})"
        elif where:
            out[claim.key] = f"reproduced at {', '.join(where)} of {', '.join(tested)}"
        else:
            out[claim.key] = f"reproduced at none of {', '.join(tested)}"
    return out
