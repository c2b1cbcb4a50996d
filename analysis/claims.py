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
rule needs is in the run; *not applicable*: every comparison the rule could make is one the
mechanism cannot decide (two laws that never touch compared on a contact force, a switch that
meets no contact and no desired force). A single comparison of that kind is shown as not
applicable and left out of the fraction. Headline counts (``tally``) count the tests only.

Every threshold is a named constant with its reason beside it (``WHY_...``), and the rule text the
report shows names both.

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

from contract.vocabulary import (CALIBRATED, ENGINES, JR3_RANGE, NOT_APPLICABLE, NOT_REPRODUCED, NOT_TESTED,
                                 PARTLY, REPRODUCED, VERDICTS)

from .metrics import ALIGNED_DEG
from .selection import label_axes, nominal, varying
from .studies import median_interval

__all__ = ["VERDICTS", "REPRODUCED", "PARTLY", "NOT_REPRODUCED", "CALIBRATED", "NOT_TESTED",
           "NOT_APPLICABLE", "TESTS", "CLAIMS", "claims_table", "claims_by_group", "tally"]

TESTS = (REPRODUCED, PARTLY, NOT_REPRODUCED)  # the verdicts that are evidence

# --- the rules' constants, each with its reason (shown in the report's rule column) ---------------
LARGER = 1.1
WHY_LARGER = ("a convention for 'larger' in words, beyond the seeds' interval: no physical scale "
              "decides it, so it is one margin for every law")
PERCENT_LARGER = f"{(LARGER - 1) * 100:.0f} %"
EXCESSIVE = 1.5
WHY_EXCESSIVE = "a convention for 'excessive' in words: half as much again"
SIMILAR = (0.8, 1.25)
WHY_SIMILAR = ("+-20 % on a log scale, the bracket the runs vary the believed model's masses over "
               "(model_mass_scale 0.8, 1.2): a value within it is as near its target as the model "
               "the law believes")
ABOUT_REPRODUCED, ABOUT_PARTLY = 0.10, 0.25
WHY_ABOUT = "a convention for 'about' in words (the paper reads its values off plots)"
FREE_SPACE_RMSE_M = 1.0e-3
WHY_FREE_SPACE = ("1 mm, the clearance of Table 2's second bore: a free-space error below it does "
                  "not decide whether the peg enters, so X_r = X_d holds to the task's scale")
SENSOR_SHEAR_N = JR3_RANGE[1]
WHY_SENSOR_SHEAR = "the sensor's range across the tool axis (Table 1), the smaller of its force ranges"
WHY_ALIGNED = ("the tilt whose moment at the impedance laws' rotational stiffness (3 N m/rad) is one "
               "standard deviation of the sensor's moment noise (0.3 N x 1/30 m = 0.01 N m): the law "
               "cannot tell a smaller tilt from noise")
GROWTH_LIMIT = 2.5
WHY_GROWTH = ("for a stationary oscillation driven by noise (damping ratio >= 0.05, 9.5-19 Hz) the "
              "ratio of the peak-to-peak in two 1 s windows 3 s apart stays below 1.9-2.3 in 99 % of "
              "cases (2000 simulated holds each): above 2.5 the envelope grows")
NOISE_ENVELOPE_SIGMAS = 6.0
WHY_NOISE_ENVELOPE = ("+-3 standard deviations of the sensor's force noise (sensor_noise_n): an "
                      "oscillation no larger than the noise the law is fed is the noise, not a mode")
LIFTOFF_MARGIN = 2.0
WHY_LIFTOFF = ("the force's oscillation (a sinusoid's amplitude is sqrt 2 x its RMS) kept below half "
               "of F_d, where it would lift the tool off: RMS < |F_d| / (2 sqrt 2), 3.5 N at 10 N")
WHY_LOSSES = ("the claim is that contact is kept: one loss (a gap >= 5 ms; shorter ones are the "
              "contact solver's chatter) is a loss")
WHY_HOLD = ("the rules read the oscillation's envelope over a hold of >= 4 s after the desired path "
            "ends (after insertion, or while the plate is held on the wall)")

# the laws the paper ran on its cell (Figs. 1-5): implicit, impedance with the new reference
# X_r (eqs. 11-12), hybrid impedance
PAPER_IMPEDANCE = "impedance_inner"
PAPER_LAWS = ("implicit", PAPER_IMPEDANCE, "hybrid_impedance")

ENVIRONMENT_AXIS = "env_stiffness_n_per_m"
GAINS_AXIS = "gain_set"
ENGINE_AXIS = "engine"

VERDICT_RULES = {
    "comparison": "reproduced if the claimed relation holds in every comparison (one per matched "
                  "condition and metric) the mechanism can decide, partly if in at least half, not "
                  "reproduced otherwise; not applicable if the mechanism can decide none of them; not "
                  "tested without a comparison",
    "about": f"median of the tested trials within {ABOUT_REPRODUCED:.0%} of the paper's value: "
             f"reproduced; within {ABOUT_PARTLY:.0%}: partly; beyond: not reproduced; not tested "
             f"without a trial ({WHY_ABOUT})",
    "calibrated": "the result follows from a parameter chosen to produce it: its measurement is "
                  "shown, and it is not counted as evidence",
    "not applicable": "a comparison the mechanism cannot decide (two laws that never touch compared "
                      "on what contact makes; a switch that meets no contact and no desired force; an "
                      "impedance fitted where contact never lasts): shown, never counted",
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


@dataclass(frozen=True)
class Counted:
    """A rule's comparisons: how many hold of those the mechanism decides (``total``), how many it
    cannot decide (``not_applicable``: shown, not counted), and each one in words."""

    holds: int = 0
    total: int = 0
    details: tuple[str, ...] = ()
    not_applicable: int = 0

    def __add__(self, other: Counted) -> Counted:
        return Counted(self.holds + other.holds, self.total + other.total,
                       self.details + other.details, self.not_applicable + other.not_applicable)

    @property
    def verdict(self) -> str:
        if self.total == 0:
            return NOT_APPLICABLE if self.not_applicable else NOT_TESTED
        return fraction_verdict(self.holds, self.total)

    def fraction(self) -> str:
        """``holds/total``, and how many were not applicable where any were."""
        na = f"; {self.not_applicable} not applicable" if self.not_applicable else ""
        return f"{self.holds}/{self.total}{na}"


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


def _verdict_word(ok: bool | None) -> str:
    return "not applicable" if ok is None else "holds" if ok else "does not hold"


#: What a comparison needs for the mechanism to decide it, as a boolean column: a contact in the
#: trial (``touched``) or a switch that meets a contact or a desired force (``switch_engaged``).
APPLIES = {"touched": "neither law touches here", "switch_engaged": "no contact in either law's "
           "switch window and F_d = 0 on the switched axes"}


def with_touched(frame: pl.DataFrame) -> pl.DataFrame:
    """The frame with ``touched``: whether the trial ever made contact (contact_onset_s not null)."""
    if "contact_onset_s" not in frame.columns:
        return frame
    return frame.with_columns(pl.col("contact_onset_s").is_not_null().alias("touched"))


def compare(frame: pl.DataFrame, a: str, b: str, metrics: tuple[str, ...], relation: str,
            scenes: tuple[str, ...] = ("peg", "plate"), extra: tuple[str, ...] = (),
            applies: str | None = None) -> Counted:
    """Comparisons of controller a against b at matched conditions (and ``extra`` values). With
    ``applies`` (a key of ``APPLIES``), a condition where that column is false in every trial of
    both laws is one the mechanism cannot decide: not applicable."""
    decided: dict[tuple, bool] = {}
    if applies is not None:
        if applies not in frame.columns:
            return Counted()
        flag = frame.with_columns(pl.col(applies).cast(pl.Float64).alias("_applies"))
        va, vb = (per_condition(flag, c, "_applies", scenes, extra) for c in (a, b))
        decided = {key: max(va[key].hi, vb[key].hi) > 0 for key in set(va) & set(vb)}
    comparisons = []
    for metric in metrics:
        va = per_condition(frame, a, metric, scenes, extra)
        vb = per_condition(frame, b, metric, scenes, extra)
        for key in sorted(set(va) & set(vb), key=_order):
            text = (f"{_key_text(key, extra)}: {metric} {a} {va[key].text(metric)} vs {b} "
                    f"{vb[key].text(metric)}")
            if applies is not None and not decided.get(key, False):
                comparisons.append((None, f"{text} ({APPLIES[applies]})"))
            else:
                comparisons.append((relation_holds(relation, va[key], vb[key]), text))
    return _judged(comparisons)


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


def _tally(parts: list[Counted]) -> Counted:
    return sum(parts, Counted())


def _judged(comparisons: list[tuple[bool | None, str]]) -> Counted:
    """The Counted of (holds? or None where the mechanism cannot decide, what was compared) pairs."""
    decided = [ok for ok, _ in comparisons if ok is not None]
    return Counted(sum(decided), len(decided),
                   tuple(f"{text} -> {_verdict_word(ok)}" for ok, text in comparisons),
                   len(comparisons) - len(decided))


def _each_trial(frame: pl.DataFrame, controllers: tuple[str, ...], scenes: tuple[str, ...],
                metric: str, holds: Callable[[dict], bool | None], shown: Callable[[dict], str],
                extra: tuple[str, ...] = ()) -> Counted:
    """One comparison per trial of ``controllers`` in ``scenes`` with ``metric`` not null;
    ``holds`` gives None where the mechanism cannot decide it."""
    if metric not in frame.columns or any(k not in frame.columns for k in extra):
        return Counted()
    rows = frame.filter(pl.col("controller").is_in(list(controllers)),
                        pl.col("scene").is_in(list(scenes)), pl.col(metric).is_not_null())
    comparisons = []
    for row in rows.sort("controller", "scene", "clearance_mm", "tilt_deg", "seed").iter_rows(named=True):
        variation = "".join(f", {k} {row[k]}" for k in extra)
        comparisons.append((holds(row), f"{_condition(row)}, {row['controller']}, seed {row['seed']}"
                                        f"{variation}: {shown(row)}"))
    return _judged(comparisons)


# --- the tests ---------------------------------------------------------------------------------------

def _counted_result(counted: Counted, what: str, missing: str, after: str = "") -> Result:
    """A rule's Result from its comparisons ("``what`` in h/n comparisons ``after``"): ``missing``
    when it has none at all."""
    if counted.total == 0 and counted.not_applicable == 0:
        return Result(missing, NOT_TESTED, [])
    return Result(f"{what} in {counted.fraction()} comparisons{after}", counted.verdict, list(counted.details))


def _comparison_result(frame, a, bs, metrics, relation, scenes, what, extra=(), applies=None) -> Result:
    counted = _tally([compare(frame, a, b, metrics, relation, scenes, extra, applies) for b in bs])
    medians = "; ".join(f"{m}: {_medians(frame, (a, *bs), m, scenes)}" for m in metrics)
    return _counted_result(counted, what, _missing(frame, (a, *bs), scenes),
                           f" (medians over conditions: {medians})")


IMPLICIT_METRICS = ("peak_contact_force_n", "steady_force_error_n", "peak_contact_torque_nm")


def check_implicit_vs_impedance(m: pl.DataFrame) -> Result:
    return _comparison_result(with_touched(nominal(m)), "implicit", (PAPER_IMPEDANCE,), IMPLICIT_METRICS,
                              "larger", ("peg", "plate"), f"implicit larger by > {PERCENT_LARGER}",
                              applies="touched")


def _depth(row: dict) -> str:
    depth = row.get("insertion_depth_m")
    return "" if depth is None else f", depth {_fmt(depth, 'insertion_depth_m')}"


def check_impedance_performs(m: pl.DataFrame) -> Result:
    def inserted(row: dict) -> bool:
        peak = row["peak_contact_force_n"]
        return bool(row["success"]) and peak is not None and peak < SENSOR_SHEAR_N

    def shown(row: dict) -> str:
        peak = row["peak_contact_force_n"]
        return (f"success {row['success']}{_depth(row)}, peak "
                f"{'null' if peak is None else _fmt(peak, 'peak_contact_force_n')}")

    counted = _each_trial(nominal(m), (PAPER_IMPEDANCE,), ("peg",), "success", inserted, shown)
    return _counted_result(counted, f"inserted with peak force < {SENSOR_SHEAR_N:g} N",
                           _missing(m, (PAPER_IMPEDANCE,), ("peg",)))


def check_free_space(m: pl.DataFrame) -> Result:
    f = nominal(m)
    counted = _each_trial(
        f, (PAPER_IMPEDANCE,), ("peg", "plate"), "tracking_rmse_m",
        lambda r: r["tracking_rmse_m"] < FREE_SPACE_RMSE_M,
        lambda r: f"RMSE {_fmt(r['tracking_rmse_m'], 'tracking_rmse_m')}")
    if counted.total == 0:
        return Result(_missing(f, (PAPER_IMPEDANCE,), ("peg", "plate")), NOT_TESTED, [])
    values = f.filter(pl.col("controller") == PAPER_IMPEDANCE,
                      pl.col("tracking_rmse_m").is_not_null())["tracking_rmse_m"].to_numpy()
    return Result(f"RMSE < {_fmt(FREE_SPACE_RMSE_M, 'tracking_rmse_m')} in {counted.fraction()} trials "
                  f"(median {_fmt(float(np.median(values)), 'tracking_rmse_m')}, max "
                  f"{_fmt(float(values.max()), 'tracking_rmse_m')})", counted.verdict, list(counted.details))


#: realised over target, per part of the in-contact impedance: (ratio column, realised, target, name)
IMPEDANCE_PARTS = (("stiffness_ratio", "realised_stiffness_n_per_m", "target_stiffness_n_per_m", "K"),
                   ("damping_ratio", "realised_damping_ns_per_m", "target_damping_ns_per_m", "B"),
                   ("mass_ratio", "realised_mass_kg", "target_mass_kg", "M"))


def _with_ratios(frame: pl.DataFrame) -> pl.DataFrame:
    """Realised over target impedance, where both are in the table."""
    columns = [(pl.col(r) / pl.col(t)).alias(name) for name, r, t, _ in IMPEDANCE_PARTS
               if r in frame.columns and t in frame.columns]
    return frame.with_columns(columns) if columns else frame


def _realised_impedance(frame: pl.DataFrame, controllers: tuple[str, ...], parts: str = "KB",
                        extra: tuple[str, ...] = ()) -> Counted:
    """Per trial in contact, per part of ``parts`` (K, B, M): realised within SIMILAR of the
    target. A trial whose contact never lasts long enough to fit is one the mechanism cannot
    decide (not applicable): whether contact holds is another rule's."""
    f = _with_ratios(frame)
    if "stiffness_ratio" not in f.columns:
        return Counted()
    f = f.filter(pl.col("contact_onset_s").is_not_null(), pl.col("target_stiffness_n_per_m").is_not_null())
    counted = []
    for ratio, _, _, what in IMPEDANCE_PARTS:
        if what not in parts or ratio not in f.columns:
            continue
        shown = f.with_columns(pl.col(ratio).fill_null(math.nan))
        counted.append(_each_trial(
            shown, controllers, ("peg", "plate"), ratio,
            lambda r, ratio=ratio: (SIMILAR[0] <= r[ratio] <= SIMILAR[1]) if math.isfinite(r[ratio]) else None,
            lambda r, ratio=ratio, what=what: (f"realised {what} / target {r[ratio]:.3g}" if math.isfinite(r[ratio])
                                               else f"{what}: no sustained contact to identify it"),
            extra))
    return _tally(counted)


def check_mass_spring_damper(m: pl.DataFrame) -> Result:
    counted = _realised_impedance(nominal(m), (PAPER_IMPEDANCE,), "KBM")
    return _counted_result(counted, f"realised K, B and M within {SIMILAR[0]:g}-{SIMILAR[1]:g} x Kd, Bd, Md",
                           "no impedance_inner trial in contact with a target impedance")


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
    comparisons: list[tuple[bool | None, str]] = []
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
            comparisons.append((ok, f"{key[0]}: {name} hybrid_impedance {sx} vs {PAPER_IMPEDANCE} {sy}"))
    return _counted_result(_judged(comparisons), f"similar (success equal; peak force, insertion time, "
                           f"reference shift within a ratio of {SIMILAR[0]:g}-{SIMILAR[1]:g})",
                           _missing(f, ("hybrid_impedance", PAPER_IMPEDANCE), ("peg",)))


def check_abrupt_switch(m: pl.DataFrame) -> Result:
    f = varying(m, ("switch_margin_mm",))
    extra = ("switch_margin_mm",) if "switch_margin_mm" in f.columns else ()
    return _comparison_result(f, "hybrid_pf_abrupt", ("hybrid_pf",),
                              ("switch_torque_jump_nm", "switch_transient_n"), "excessive",
                              ("peg", "plate"), f"abrupt > {EXCESSIVE:g} x interpolated", extra,
                              applies="switch_engaged")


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
    comparisons: list[tuple[bool | None, str]] = []
    for metric in ("torque_ripple_nm", "force_ripple_n"):
        values = per_condition(f, "hybrid_pf", metric, extra=("sensor_noise_n", "kdf"))
        for key in sorted(values, key=_order):
            condition, noise, kdf = key
            base = values.get((condition, noise, "0"))
            if kdf == "0" or base is None or not noise:
                continue
            comparisons.append((relation_holds("larger", values[key], base),
                                f"{condition}, noise {noise:g} N: {metric} at Kdf {kdf} "
                                f"{values[key].text(metric)} vs Kdf 0 {base.text(metric)}"))
    return _counted_result(_judged(comparisons), f"the force derivative raises ripple by > {PERCENT_LARGER}",
                           "no hybrid_pf trials with a sensor-noise and Kdf sweep (Kdf 0 among them)")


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
                          relation: str) -> Counted:
    pairs = _friction_pairs(m, controller, metric)
    return _judged([(relation_holds(relation, on, off), f"{key[0]}: {controller} {what} with friction "
                     f"{on.text(metric)} vs without {off.text(metric)}")
                    for key, (on, off) in sorted(pairs.items(), key=lambda kv: _order(kv[0]))])


def _with_impedance_error(frame: pl.DataFrame) -> pl.DataFrame:
    f = _with_ratios(frame)
    if "stiffness_ratio" not in f.columns:
        return f
    return f.with_columns((pl.col("stiffness_ratio") - 1.0).abs().alias("stiffness_error"))


def check_friction_degrades(m: pl.DataFrame) -> Result:
    f = _with_impedance_error(m)
    counted = _tally([
        _friction_comparisons(f, "impedance", "tracking_rmse_m", "free-space RMSE", "larger"),
        _friction_comparisons(f, "impedance", "stiffness_error", "|realised K / Kd - 1|", "larger")])
    return _counted_result(counted, f"friction worsens eq. 10's impedance by > {PERCENT_LARGER} (free-space "
                           "RMSE; realised stiffness error in contact)",
                           "no impedance trials with friction off and on at matched conditions")


def check_inner_loop_free_space(m: pl.DataFrame) -> Result:
    with_friction = nominal(m).filter(pl.col("friction").fill_null(True))
    parts = [compare(with_friction, "impedance", PAPER_IMPEDANCE, ("tracking_rmse_m",), "larger")]
    plain = _friction_pairs(m, "impedance", "tracking_rmse_m")
    inner = _friction_pairs(m, PAPER_IMPEDANCE, "tracking_rmse_m")
    rises = []
    for key in sorted(set(plain) & set(inner), key=_order):
        rise_plain = plain[key][0].median - plain[key][1].median
        rise_inner = inner[key][0].median - inner[key][1].median
        text = (f"{key[0]}: friction's RMSE increase {PAPER_IMPEDANCE} {_fmt(rise_inner, 'tracking_rmse_m')} "
                f"vs impedance {_fmt(rise_plain, 'tracking_rmse_m')} (must be < {PERCENT_LARGER} of it)")
        if rise_plain <= 0:  # friction does not spoil eq. 10 here: nothing for the inner loop to remove
            rises.append((None, text + "; friction raises impedance's RMSE not at all"))
        else:
            rises.append((rise_inner < (LARGER - 1.0) * rise_plain, text))
    parts.append(_judged(rises))
    return _counted_result(_tally(parts), "holds (free-space RMSE with friction: "
                           f"{_medians(with_friction, ('impedance', PAPER_IMPEDANCE), 'tracking_rmse_m', ('peg', 'plate'))})",
                           _missing(with_friction, ("impedance", PAPER_IMPEDANCE), ("peg", "plate")))


MODEL_AXES = ("friction", "model_mass_scale")


def check_inner_loop_realised_impedance(m: pl.DataFrame) -> Result:
    extra = tuple(a for a in MODEL_AXES if a in m.columns)
    counted = _realised_impedance(varying(m, MODEL_AXES), (PAPER_IMPEDANCE,), "KB", extra)
    return _counted_result(counted, f"realised K and B within {SIMILAR[0]:g}-{SIMILAR[1]:g} x Kd, Bd with "
                           "friction on and off and with a wrong believed mass",
                           "no impedance_inner trial in contact with a target impedance")


def contact_stable(r: dict) -> bool | None:
    """The stability rule for one trial: contact, once made, is never lost (contact_losses 0); the
    oscillation's envelope does not grow over the hold (force_envelope_growth <= GROWTH_LIMIT, or
    the envelope within NOISE_ENVELOPE_SIGMAS of the sensor's noise); and where the task asks for a
    force (F_d != 0), the force ripple stays below lift-off's margin. None without an envelope (a
    hold too short)."""
    envelope, growth = r.get("force_envelope_n"), r.get("force_envelope_growth")
    if envelope is None:
        return None
    noise = r.get("sensor_noise_n") or 0.0
    growing = envelope > NOISE_ENVELOPE_SIGMAS * noise and (growth is None or growth > GROWTH_LIMIT)
    losses = r.get("contact_losses")
    kept = losses is None or losses == 0  # None: never in contact, nothing to lose
    f_d = abs(r.get("target_force_n") or 0.0)
    ripple = r.get("force_ripple_n")
    steady = f_d == 0.0 or (ripple is not None and ripple < f_d / (LIFTOFF_MARGIN * math.sqrt(2.0)))
    return bool(kept and steady and not growing)


def _stability_shown(r: dict) -> str:
    growth = r.get("force_envelope_growth")
    ripple = r.get("force_ripple_n")
    return (f"envelope {r['force_envelope_n']:.3g} N, growth "
            f"{'null' if growth is None else f'{growth:.3g}'} over the hold, {r.get('contact_losses')} "
            f"contact losses, ripple {'null' if ripple is None else f'{ripple:.3g} N'} at F_d "
            f"{r.get('target_force_n')} N, in contact {r.get('in_contact_fraction')}")


def _stability(frame: pl.DataFrame, controllers: tuple[str, ...], scenes: tuple[str, ...]) -> Counted:
    """contact_stable per trial with an envelope (a hold >= 4 s)."""
    if "force_envelope_n" not in frame.columns:
        return Counted()
    return _each_trial(frame, controllers, scenes, "force_envelope_n",
                       lambda r: bool(contact_stable(r)), _stability_shown)


STABILITY_RULE = (f"stable: the contact force's oscillation (peak-to-peak along the force direction) "
                  f"grows by no more than {GROWTH_LIMIT:g} x from the hold's first to its last second "
                  f"({WHY_GROWTH}), or stays within {NOISE_ENVELOPE_SIGMAS:g} sigma of the sensor noise "
                  f"({WHY_NOISE_ENVELOPE}); no contact loss once in contact ({WHY_LOSSES}); where "
                  f"F_d != 0, force ripple < |F_d| / ({LIFTOFF_MARGIN:g} sqrt 2) ({WHY_LIFTOFF}); {WHY_HOLD}")


def check_inner_loop_contact_frictionless(m: pl.DataFrame) -> Result:
    off = varying(m, ("friction",))
    if "friction" not in off.columns:
        return Result("no trials with friction off", NOT_TESTED, [])
    off = off.filter(pl.col("friction") == False)  # noqa: E712 - a polars expression
    return _counted_result(_stability(off, (PAPER_IMPEDANCE,), ("peg", "plate")),
                           "stable in contact with friction off",
                           "no impedance_inner trial with friction off and a hold of >= 4 s")


PLATE_LAWS = (PAPER_IMPEDANCE, "hybrid_impedance")  # the paper's Figs. 4 and 5


def check_plate_aligns(m: pl.DataFrame) -> Result:
    counted = _each_trial(
        nominal(m), PLATE_LAWS, ("plate",), "tilt_envelope_deg",
        lambda r: r["tilt_envelope_deg"] < ALIGNED_DEG,
        lambda r: f"max |tilt| over the last 1 s {r['tilt_envelope_deg']:.3g} deg (mean "
                  f"{r.get('final_tilt_deg')})")
    return _counted_result(counted, f"max |tilt| over the last second < {ALIGNED_DEG:.2g} deg",
                           _missing(m, PLATE_LAWS, ("plate",)))


def check_plate_contact_stable(m: pl.DataFrame) -> Result:
    return _counted_result(_stability(nominal(m), PLATE_LAWS, ("plate",)), "stable contact",
                           _missing(m, PLATE_LAWS, ("plate",)) + " with a hold of >= 4 s")


def check_force_vs_position(m: pl.DataFrame) -> Result:
    f = with_touched(nominal(m)).with_columns(pl.col("success").cast(pl.Float64).alias("success_rate"))
    parts = [compare(f, "joint_pd", law, ("peak_contact_force_n",), "larger", applies="touched")
             for law in PAPER_LAWS]
    position = per_condition(f, "joint_pd", "success_rate")
    for law in PAPER_LAWS:
        force = per_condition(f, law, "success_rate")
        keys = sorted(set(position) & set(force), key=_order)
        parts.append(_judged([(force[key].median >= position[key].median,
                               f"{key[0]}: success rate {law} {force[key].median:.3g} vs joint_pd "
                               f"{position[key].median:.3g}") for key in keys]))
    return _counted_result(_tally(parts), f"holds (position control's peak force larger by > {PERCENT_LARGER}, "
                           "and the force law succeeds at least as often; peak force: "
                           f"{_medians(f, ('joint_pd', *PAPER_LAWS), 'peak_contact_force_n', ('peg', 'plate'))})",
                           _missing(f, ("joint_pd", *PAPER_LAWS), ("peg", "plate")))


CLAIMS: tuple[Claim, ...] = (
    Claim("implicit_vs_impedance", "3.2.1",
          "Implicit (stiffness) control gives extremely large contact forces and degenerated "
          "force control, against impedance control.",
          IMPLICIT_METRICS, "qualitative",
          f"comparison: implicit > {LARGER:g} x impedance_inner per condition (both scenes) on peak "
          f"force, steady force error and the peak joint torque contact adds, J^T F ({WHY_LARGER}); "
          "not applicable where neither law touches",
          "The paper's impedance experiments use the new reference X_r (eqs. 11-12): "
          "impedance_inner. On the peg both laws have the same 600 N/m Z stiffness. Both laws "
          "compensate gravity, so the torque compared is the contact's part (peak_torque_nm, "
          "gravity included, is shown in the metrics).",
          check_implicit_vs_impedance),
    Claim("impedance_performs", "3.2.2",
          "Impedance control performs well in transient and steady state: the peg goes in without "
          "excessive force.",
          ("success", "peak_contact_force_n", "insertion_depth_m"), "qualitative",
          f"comparison: per peg trial of impedance_inner, success (full depth: within the path's "
          f"stand-off from the bore's bottom) and peak force < {SENSOR_SHEAR_N:g} N ({WHY_SENSOR_SHEAR}); "
          "the depth is shown", "", check_impedance_performs),
    Claim("free_space_tracking", "3.2.2",
          "Out of contact the end-effector follows the desired trajectory (X_r = X_d).",
          ("tracking_rmse_m",), "qualitative",
          f"comparison: free-space RMSE < {FREE_SPACE_RMSE_M * 1000:g} mm ({WHY_FREE_SPACE}) in each "
          "impedance_inner trial (both scenes)", "", check_free_space),
    Claim("mass_spring_damper", "3.2.2",
          "In contact the manipulator behaves as a mass-spring-damper system with the desired "
          "impedance parameters.",
          ("realised_stiffness_n_per_m", "realised_damping_ns_per_m", "realised_mass_kg"), "qualitative",
          f"comparison: per impedance_inner trial (both scenes), the stiffness, damping and mass "
          f"identified from the log in contact within {SIMILAR[0]:g}-{SIMILAR[1]:g} x the commanded "
          f"Kd, Bd, Md ({WHY_SIMILAR}); not applicable where contact never lasts long enough to fit",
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
          "qualitative", f"comparison: hybrid_impedance vs impedance_inner per clearance (peg): "
          f"success rate equal, other metrics within a ratio of {SIMILAR[0]:g}-{SIMILAR[1]:g} "
          f"({WHY_SIMILAR})", "", check_hybrid_like_impedance),
    Claim("abrupt_switch_transient", "2.4",
          "An abrupt switch of the selection matrix causes excessive torque and a contact-force "
          "transient; interpolating it avoids that.",
          ("switch_torque_jump_nm", "switch_transient_n", "switch_engaged"), "qualitative",
          f"comparison: hybrid_pf_abrupt > {EXCESSIVE:g} x hybrid_pf (the 5-step ramp; {WHY_EXCESSIVE}), "
          "per condition and switch margin (both scenes), on the joint-torque jump over the switch "
          "and the peak contact force after it; not applicable where neither law's switch meets a "
          "contact in its window and F_d = 0 on the switched axes (switch_engaged)",
          "Both laws switch at the same distance of the TCP before the contact surface along the "
          "approach (switch_margin_mm), by position alone.", check_abrupt_switch),
    Claim("force_derivative_noise", "2.4",
          "The derivative of the noisy force signal is difficult to use in hybrid position/force "
          "control (hence hybrid impedance, which needs none).",
          ("torque_ripple_nm", "force_ripple_n"), "qualitative",
          f"comparison: hybrid_pf at each sensor noise > 0 and each Kdf > 0 (nominal, 10 x) > "
          f"{LARGER:g} x the same trial at Kdf = 0, on torque ripple and force ripple ({WHY_LARGER})",
          "Needs a sweep of sensor_noise_n and of Kdf (gain sets overriding kdf, 0 among them); "
          "not tested without it.", check_force_derivative),
    Claim("friction_degrades_impedance", "2.3",
          "Joint friction makes the expected impedance hard to achieve with model-based "
          "impedance control (eq. 10).",
          ("tracking_rmse_m", "realised_stiffness_n_per_m"), "qualitative",
          f"comparison: impedance with friction > {LARGER:g} x without, per matched pair, on "
          "free-space RMSE and on the realised stiffness' error |K / Kd - 1| in contact",
          "Needs trials with friction off as well as on; not tested without them.",
          check_friction_degrades),
    Claim("inner_loop_free_space", "2.3",
          "The inner position loop (eqs. 11-12) nullifies the effect of joint friction: in free "
          "space.",
          ("tracking_rmse_m",), "qualitative",
          f"comparison: with friction, impedance > {LARGER:g} x impedance_inner on free-space RMSE; "
          f"and impedance_inner's friction-caused rise < {PERCENT_LARGER} of impedance's (not "
          "applicable where friction does not raise impedance's RMSE)",
          "Needs trials with friction off for the second part.", check_inner_loop_free_space),
    Claim("inner_loop_realised_impedance", "2.3",
          "The inner position loop nullifies the effect of joint friction: in contact the target "
          "impedance is realised with friction, without it, and with a wrong believed model.",
          ("realised_stiffness_n_per_m", "realised_damping_ns_per_m"), "qualitative",
          f"comparison: per impedance_inner trial with friction on or off or a believed mass 20 % "
          f"off, realised K and B within {SIMILAR[0]:g}-{SIMILAR[1]:g} x Kd, Bd ({WHY_SIMILAR}); not "
          "applicable where contact never lasts long enough to fit", "",
          check_inner_loop_realised_impedance),
    Claim("inner_loop_contact_frictionless", "2.3",
          "The inner position loop nullifies the effect of joint friction: without friction to "
          "damp it, contact stays stable.",
          ("force_envelope_growth", "contact_losses", "force_ripple_n"), "qualitative",
          f"comparison: per impedance_inner trial with friction off (both scenes), {STABILITY_RULE}",
          "Needs trials with friction off and a hold of >= 4 s.", check_inner_loop_contact_frictionless),
    Claim("plate_aligns", "3.3",
          "From a small initial tilt the plate turns parallel to the environment.",
          ("tilt_envelope_deg",), "qualitative",
          f"comparison: the largest |tilt| over the last second < {ALIGNED_DEG:.2g} deg "
          f"({WHY_ALIGNED}) in each plate trial of impedance_inner and hybrid_impedance (Figs. 4, 5): "
          "the envelope, so a rocking plate whose mean is near 0 does not pass", "", check_plate_aligns),
    Claim("plate_contact_stable", "3.3",
          "Contact with the environment stays stable while the plate aligns.",
          ("force_envelope_growth", "contact_losses", "force_ripple_n"), "qualitative",
          f"comparison: per plate trial of impedance_inner and hybrid_impedance, {STABILITY_RULE}",
          "The in-contact fraction is shown beside.", check_plate_contact_stable),
    Claim("force_control_lowers_forces", "4",
          "Force control lowers contact forces compared with position control.",
          ("peak_contact_force_n", "success"), "qualitative",
          f"comparison: per condition (both scenes), joint_pd's peak force > {LARGER:g} x that of "
          "each law the paper ran (implicit, impedance_inner, hybrid_impedance), not applicable where "
          "neither touches; and each succeeds at least as often as joint_pd",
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
    """One row per claim (columns ``CLAIM_COLUMNS``), verdicts computed from ``metrics`` as its
    headline reads them (``headline_trials``)."""
    metrics = headline_trials(metrics)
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

def _strip_axis(frame: pl.DataFrame, axis: str, values: set | None = None) -> pl.DataFrame:
    """The frame with ``axis`` taken out of the labels (of the trials at ``values`` of it; None:
    all): they count as nominal in it."""
    labels = ["-".join(f for f in label_axes(label) if not f.startswith(axis))
              if values is None or value in values else label
              for label, value in zip(frame["label"].fill_null("").to_list(), frame[axis].to_list())]
    return frame.with_columns(pl.Series("label", labels, dtype=pl.Utf8))


def headline_trials(metrics: pl.DataFrame) -> pl.DataFrame:
    """The trials as the run's own claims table reads them: a trial labelled by the environment
    stiffness or the engine at the run's headline value of it counts as if that axis were not in
    its label, so that the whole-run table is the headline column of that axis' table (friction
    pairs run on a grid that names the stiffness are matched at the headline stiffness too). The
    headline value is the unlabelled trials'; where every trial names the engine, the default one."""
    if "label" not in metrics.columns:
        return metrics
    for axis in (ENVIRONMENT_AXIS, ENGINE_AXIS):
        if axis not in metrics.columns:
            continue
        values = set(nominal(metrics)[axis].unique().to_list()) or ({ENGINES[0]} if axis == ENGINE_AXIS else set())
        metrics = _strip_axis(metrics, axis, values)
    return metrics


@dataclass(frozen=True)
class Group:
    axis: str  # ENVIRONMENT_AXIS, GAINS_AXIS or ENGINE_AXIS
    value: object
    headline: bool  # the group of the run's unlabelled trials
    trials: int

    @property
    def name(self) -> str:
        if self.axis == ENVIRONMENT_AXIS:
            return "rigid" if self.value == 0 else f"{self.value:.0e} N/m".replace("e+0", "e")
        if self.axis == ENGINE_AXIS:
            return str(self.value)
        return f"gains: {self.value}"


def groups(metrics: pl.DataFrame, axis: str) -> list[tuple[Group, pl.DataFrame]]:
    """The run split along ``axis`` (environment stiffness, gain set or engine): each value's trials, that
    axis stripped from their labels; a value none of whose trials is then nominal is left out.
    Groups are ordered by value (environment: stiffest last, rigid at the end); the headline group
    is that of the run's unlabelled trials."""
    if axis not in metrics.columns or "label" not in metrics.columns or metrics.height == 0:
        return []
    values = [v for v in metrics[axis].unique().to_list() if v is not None]
    headline = set(nominal(metrics)[axis].unique().to_list())
    if axis == ENVIRONMENT_AXIS:
        values.sort(key=lambda v: math.inf if v == 0 else v)
    elif axis == ENGINE_AXIS:
        values.sort(key=lambda v: (ENGINES.index(v) if v in ENGINES else len(ENGINES), v))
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
        own = int((frame[axis] == value).sum())  # the default gains' column also reads the other sets' trials
        out.append((Group(axis, value, value in headline, own), frame))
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


def engine_dependent(tables: list[tuple[Group, pl.DataFrame]]) -> list[str]:
    """The claims whose verdict differs between the engines' columns (``claims_by_group`` on
    ``ENGINE_AXIS``): a verdict the physics engine decides, not the law or the paper alone."""
    return [claim.key for claim in CLAIMS
            if len({t.filter(pl.col("key") == claim.key)["verdict"].item() for _, t in tables}) > 1]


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
            undecided = any(t.filter(pl.col("key") == claim.key)["verdict"].item() == NOT_APPLICABLE
                            for _, t in tables)
            out[claim.key] = NOT_APPLICABLE if undecided else "not tested"
        elif len(where) == len(tested):
            out[claim.key] = f"reproduced at every tested value ({', '.join(where)})"
        elif where:
            out[claim.key] = f"reproduced at {', '.join(where)} of {', '.join(tested)}"
        else:
            out[claim.key] = f"reproduced at none of {', '.join(tested)}"
    return out
