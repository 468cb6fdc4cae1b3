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
) -> Figure:
    raw = lookup(s, key)
    number = isinstance(raw, (int, float)) and not isinstance(raw, bool)
    scaled = raw * scale if number and scale != 1.0 else raw  # a count stays whole
    value = shown(scaled, digits) + (f" {unit}" if unit and raw is not None else "")
    return Figure(label, value, reference, met, key, raw)


def at_most(a: Any, b: Any) -> bool | None:
    return None if a is None or b is None else bool(a <= b)


def at_least(a: Any, b: Any) -> bool | None:
    return None if a is None or b is None else bool(a >= b)
