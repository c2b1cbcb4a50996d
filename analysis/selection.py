"""How tables and figures pick and order trials of a metrics table: the shared choices."""

from __future__ import annotations

import re

import polars as pl

from contract.vocabulary import CONTROLLER_IDS

# the clearance a study's sensitivity curves hold, nearest the paper's example (section 3.2.2)
REPRESENTATIVE_CLEARANCE_MM = 0.5


def ordered(controllers: list[str]) -> list[str]:
    """Controllers in the contract's order, unknown ones after, alphabetically."""
    known = [c for c in CONTROLLER_IDS if c in controllers]
    return known + sorted(set(controllers) - set(CONTROLLER_IDS))


def nominal(frame: pl.DataFrame) -> pl.DataFrame:
    """The trials at the paper's nominal parameters: those no grid axis beyond scene, clearance,
    tilt, controller and seed labels (label '')."""
    return frame.filter(pl.col("label").fill_null("") == "")


_FRAGMENT = re.compile(r"-(?=[a-z])")  # a label joins axis+value fragments; a value may be negative


def label_axes(label: str | None) -> list[str]:
    """The label's fragments (an axis name followed by its value), e.g. ``frictionfalse``."""
    return [f for f in _FRAGMENT.split(label or "") if f]


def varying(frame: pl.DataFrame, axes: tuple[str, ...]) -> pl.DataFrame:
    """The trials whose label names no grid axis beyond ``axes``."""
    keep = [all(any(f.startswith(a) for a in axes) for f in label_axes(label))
            for label in frame["label"].to_list()]
    return frame.filter(pl.Series(keep, dtype=pl.Boolean))


def figure_trials(frame: pl.DataFrame, paper_laws: dict[str, tuple[str, ...]]) -> pl.DataFrame:
    """The trials the report draws a figure of: per scene, of the paper's laws (``paper_laws``:
    scene -> the laws of its figures) and of every law run with joint friction off, the trials at
    the nominal parameters and those with friction off; of each scene, condition, controller and
    label the lowest seed, so that the figures grow with a run's conditions, not its seeds."""
    off = frame.filter(pl.col("friction") == False)  # noqa: E712 - a column, not a singleton
    pairs = {f"{scene}/{law}" for scene, laws in paper_laws.items() for law in laws}
    pairs |= {f"{scene}/{law}" for scene, law in off.select("scene", "controller").iter_rows()}
    drawn = frame.filter(pl.concat_str("scene", pl.lit("/"), "controller").is_in(sorted(pairs)),
                         (pl.col("label").fill_null("") == "") | (pl.col("friction") == False))  # noqa: E712
    return (drawn.sort("seed", nulls_last=True)
            .unique(subset=["scene", "clearance_mm", "tilt_deg", "controller", "label"], keep="first",
                    maintain_order=True))
