"""How the report names a trial in words: its condition (``condition``), the parameters it varies
beyond the paper's (``variation``, from its grid label) and both with the law and seed
(``describe``). Every figure, caption and table that names a trial goes through these, so a raw
label such as ``frictionfalse`` never reaches a reader.

A grid label joins ``<field><value>`` for each axis beyond scene, clearance, tilt, controller and
seed with "-" (``trials/spec.py``): floats as ``%g``, booleans and strings lower-case. A field's
value is taken from the trial's row where the row has it (typed), else read back from the label.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

#: Trial fields with words of their own: field -> (words, unit). Other fields read as their name,
#: the unit taken from its suffix (``_SUFFIX_UNITS``).
FIELD_WORDS = {
    "friction": ("friction", ""),
    "sensor_noise_n": ("sensor noise", "N"),
    "env_stiffness_n_per_m": ("stiffness", "N/m"),
    "misalignment_mm": ("misalignment", "mm"),
    "model_mass_scale": ("model masses x", ""),
    "gain_set": ("gains:", ""),
    "clearance_mm": ("clearance", "mm"),
    "tilt_deg": ("initial tilt", "deg"),
}
SCENE_WORDS = {"peg": "peg-in-hole", "plate": "tilted plate"}
_SUFFIX_UNITS = (("_n_per_m", "N/m"), ("_mps", "m/s"), ("_mm", "mm"), ("_deg", "deg"), ("_hz", "Hz"),
                 ("_kg", "kg"), ("_nm", "N m"), ("_n", "N"), ("_s", "s"), ("_m", "m"))
_FIELD = re.compile(r"[a-z][a-z_]*[a-z]")
_SEGMENT = re.compile(r"-(?=[a-z])")  # a label's parts: a field name starts with a letter


def number(value: float) -> str:
    """A parameter value: %g, but 1e5 rather than 100000 (and 2e4, 1e-5)."""
    if value != 0 and not 1e-3 <= abs(value) < 1e4:
        mantissa, exponent = f"{value:.3g}".split("e")
        return f"{mantissa}e{int(exponent)}"
    return f"{value:g}"


def setting(field: str, value: Any) -> str:
    """One parameter in words: "friction off", "stiffness 1e5 N/m", "gains: tuned"."""
    if field in FIELD_WORDS:
        words, unit = FIELD_WORDS[field]
    else:
        suffix, unit = next(((s, u) for s, u in _SUFFIX_UNITS if field.endswith(s)), ("", ""))
        words = field[: len(field) - len(suffix)].replace("_", " ")
    if field == "env_stiffness_n_per_m" and value == 0:
        return "rigid environment"
    if field == "scene":
        return SCENE_WORDS.get(value, str(value))
    if isinstance(value, bool):
        text = "on" if value else "off"
    elif isinstance(value, (int, float)):
        text = number(float(value))
    else:
        text = str(value)
    return " ".join(part for part in (words, text, unit) if part)


def _parsed(text: str) -> Any:
    if text in ("true", "false"):
        return text == "true"
    try:
        return float(text)
    except ValueError:
        return text


def _split(segment: str, known: list[str]) -> tuple[str, str]:
    """(field, value text) of one ``<field><value>`` part of a label: the longest known field
    that starts it, else the longest letters-and-underscores head."""
    for field in known:
        if segment.startswith(field) and len(segment) > len(field):
            return field, segment[len(field):]
    head = _FIELD.match(segment)
    if head is None or head.end() == len(segment):
        return segment, ""
    return head.group(0), segment[head.end():]


def variation(row: Mapping[str, Any]) -> str:
    """The trial's parameters beyond the paper's, in words ('' for a nominal trial): its label's
    fields, e.g. "friction off" or "sensor noise 1 N, stiffness 2e4 N/m"."""
    label = row.get("label") or ""
    if not label:
        return ""
    known = sorted({*FIELD_WORDS, *(k for k in row if isinstance(k, str))}, key=len, reverse=True)
    pairs: list[list[str]] = []
    for segment in _SEGMENT.split(label):
        field, text = _split(segment, known)
        if not text and pairs:  # a string value's own "-" (gain set "paper-soft")
            pairs[-1][1] += "-" + segment
        else:
            pairs.append([field, text])
    parts = []
    for field, text in pairs:
        value = row.get(field)
        if not text:
            parts.append(field.replace("_", " "))
        else:
            parts.append(setting(field, _parsed(text) if value is None else value))
    return ", ".join(parts)


def condition(row: Mapping[str, Any]) -> str:
    """The scene's condition: "clearance 0.5 mm" (peg), "initial tilt 3 deg" (plate)."""
    field = "clearance_mm" if row.get("scene") == "peg" else "tilt_deg"
    value = row.get(field)
    return setting(field, value) if value is not None else ""


def describe(row: Mapping[str, Any]) -> str:
    """Scene, condition, law, seed and variation: "peg, clearance 0.5 mm, impedance, seed 0,
    friction off" ("nominal parameters" when nothing is varied)."""
    seed = row.get("seed")
    parts = [setting("scene", row.get("scene")), condition(row), str(row.get("controller")),
             "" if seed is None else f"seed {seed}", variation(row) or "nominal parameters"]
    return ", ".join(p for p in parts if p)
