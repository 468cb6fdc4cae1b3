"""How ``tail-buffet report`` shows a figure (:mod:`.report`): a row of value, reference or
target and verdict, read from a stage's summary by its key."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Figure:
    """One row of a stage's table: what, the value shown, its reference or target, whether it
    meets it (None: no target), and the summary key it comes from (the browser test compares
    the two)."""

    label: str
    value: str
    reference: str = ""
    met: bool | None = None
    key: str = ""
    raw: Any = None


def lookup(s: dict, key: str) -> Any:
    """``s[a][b]...`` for the key ``a.b...`` (a number: a list index); None where absent."""
    value: Any = s
    for part in key.split("."):
        if isinstance(value, dict):
            value = value.get(part)
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            return None
    return value


def shown(x: Any, digits: int = 4) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)  # counts are shown whole
    if isinstance(x, float):
        return f"{x:.{digits}g}" if math.isfinite(x) else str(x)
    return str(x)


def percent(fraction: Any) -> str:
    return shown(None if fraction is None else 100 * fraction)


def row(
    s: dict,
    label: str,
    key: str,
    unit: str = "",
    scale: float = 1.0,
    digits: int = 4,
    reference: str = "",
    met: bool | None = None,
    *,
    at_most: Any = None,
    at_least: Any = None,
) -> Figure:
    """The figure ``key`` of the summary ``s``, shown times ``scale`` to ``digits``; its
    verdict ``met``, or the row's own value against a bound ``at_most`` / ``at_least`` (no
    verdict where the value or the bound is missing)."""
    raw = lookup(s, key)
    if at_most is not None:
        met = _compared(raw, at_most, lambda a, b: a <= b)
    elif at_least is not None:
        met = _compared(raw, at_least, lambda a, b: a >= b)
    number = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    scaled = raw * scale if number and scale != 1.0 else raw  # a count stays whole
    value = shown(scaled, digits) + (f" {unit}" if unit and raw is not None else "")
    return Figure(label, value, reference, met, key, raw)


def _compared(value: Any, bound: Any, holds) -> bool | None:
    return None if value is None or bound is None else bool(holds(value, bound))


def at_most(a: Any, b: Any) -> bool | None:
    """``a <= b`` for a figure not read by :func:`row` (None when either is missing)."""
    return _compared(a, b, lambda x, y: x <= y)


def at_least(a: Any, b: Any) -> bool | None:
    return _compared(a, b, lambda x, y: x >= y)
