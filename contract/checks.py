"""The one check every room's descriptions use for their numbers, so that a bad value reads the same
wherever it is refused: ``<label> must be a finite number > 0, got -1.0``."""

from __future__ import annotations

import math
import numbers


def check_number(label: str, value: object, lower: float = -math.inf, strict: bool = False) -> None:
    """ValueError unless ``value`` is a real number (not a bool), finite, and above ``lower``
    (``strict``) or at least ``lower``."""
    ok = (
        isinstance(value, numbers.Real)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (value > lower if strict else value >= lower)
    )
    if not ok:
        bound = "" if lower == -math.inf else f" {'>' if strict else '>='} {lower:g}"
        raise ValueError(f"{label} must be a finite number{bound}, got {value!r}")
