"""The metric registry: ``@metric(name, unit, dtype)`` registers a function as a
``metrics.parquet`` column in ``METRICS`` (name -> ``Metric``: the function, its unit and its
definition text, the function's docstring, which the report prints). A metric function takes a
``Trial`` and returns the value, or raises

- ``NotApplicable(reason)``: the metric has no meaning here (insertion time on the plate, a
  switch time for a law without a selection switch): null;
- ``Unavailable(reason)``: it would apply, but a topic, field or metadata key it needs is
  missing, or the log ends too early: null.

Both reasons are kept in the row (columns ``unavailable`` and ``not_applicable``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


class Null(Exception):
    """The metric's value is null; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class NotApplicable(Null):
    """The metric does not apply to this trial (a scene or a law it is not defined for)."""


class Unavailable(Null):
    """The metric applies but cannot be computed: missing topic, field, metadata or log time."""


@dataclass(frozen=True)
class Metric:
    name: str
    unit: str
    dtype: Any
    function: Callable[..., Any]  # (Trial) -> value

    @property
    def definition(self) -> str:
        """The function's docstring, reflowed (a line break kept before ``peg:`` / ``plate:``
        only): what the report prints."""
        text = inspect.cleandoc(self.function.__doc__ or "").replace("``", "`")
        lines = []
        for line in text.splitlines():
            if lines and not line.startswith(("peg:", "plate:")):
                lines[-1] += " " + line.strip()
            else:
                lines.append(line.strip())
        return "\n".join(lines)


METRICS: dict[str, Metric] = {}


def metric(name: str, unit: str, dtype: Any) -> Callable[[Callable], Callable]:
    """Register a metric function under ``name`` (a metrics.parquet column)."""

    def register(function: Callable) -> Callable:
        if name in METRICS:
            raise ValueError(f"metric {name!r} defined twice")
        METRICS[name] = Metric(name, unit, dtype, function)
        return function

    return register
