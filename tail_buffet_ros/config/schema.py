"""Schema machinery: build frozen dataclasses from parsed YAML with errors that name the key.

Each dataclass field may carry a range in its metadata (see :func:`spec`). :func:`build` walks a
mapping, rejects unknown and missing keys, checks types and ranges, and raises
:class:`~tail_buffet_ros.exceptions.ConfigError` with the dotted key path, the offending value and
the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, Mapping

from ..exceptions import ConfigError
from ..io.bounded_load import shown

#: Longest string value (characters) and longest list (items) a field takes unless it says.
MAX_STRING = 4096
MAX_ITEMS = 10000
#: Longest cross-field message passed on from a ``__post_init__`` (characters).
MAX_MESSAGE = 300


def spec(
    default: Any = dataclasses.MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple | None = None,
    unit: str = "",
    max_len: int | None = None,
    auto: bool = False,
) -> Any:
    """A validated dataclass field: optional default, numeric range or set of choices.

    ``max_len`` bounds a string's characters or a variable-length list's items (defaults
    :data:`MAX_STRING`, :data:`MAX_ITEMS`). ``auto``: an optional field that also takes the
    word ``auto`` (the same as null: the stage derives the value).
    """
    meta = {
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "unit": unit,
        "max_len": max_len,
        "auto": auto,
    }
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults are not allowed in a frozen config")
    return dataclasses.field(default=default, metadata=meta)


def describe_range(meta: Mapping[str, Any]) -> str:
    """Human-readable allowed range of a field, e.g. ``0 < value <= 1 (m)``."""
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    parts = []
    if lo is not None:
        parts.append(f"{lo:g} {'<' if meta['lo_open'] else '<='} ")
    parts.append("value")
    if hi is not None:
        parts.append(f" {'<' if meta['hi_open'] else '<='} {hi:g}")
    text = "".join(parts) if (lo is not None or hi is not None) else "any finite value"
    text += f" ({meta['unit']})" if meta.get("unit") else ""
    return text + (", or auto" if meta.get("auto") else "")


def fail(path: str, value: Any, allowed: str) -> typing.NoReturn:
    """Raise the one error format used for every config problem (the value cut to 80 chars)."""
    raise ConfigError(f"config: {path} = {shown(value)} is invalid; allowed: {allowed}")


def _check_range(path: str, value: float, meta: Mapping[str, Any], given: Any) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = (lo is not None and (value < lo or (meta["lo_open"] and value == lo))) or (
        hi is not None and (value > hi or (meta["hi_open"] and value == hi))
    )
    if bad:
        fail(path, given, describe_range(meta))


def _convert(path: str, value: Any, hint: Any, meta: Mapping[str, Any]) -> Any:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [h for h in typing.get_args(hint) if h is not type(None)]
        if value is None or (meta.get("auto") and value == "auto"):
            return None
        return _convert(path, value, options[0], meta)
    if dataclasses.is_dataclass(hint):
        return build(hint, value, path)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            fail(path, value, "a list")
        if len(args) == 2 and args[1] is Ellipsis:
            most = meta.get("max_len") or MAX_ITEMS
            if len(value) > most:
                fail(path, value, f"a list of at most {most} items")
            return tuple(_convert(f"{path}[{i}]", v, args[0], meta) for i, v in enumerate(value))
        if len(value) != len(args):
            fail(path, value, f"a list of {len(args)} values")
        return tuple(
            _convert(f"{path}[{i}]", v, a, meta) for i, (v, a) in enumerate(zip(value, args))
        )
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail(path, value, "a number" + (f", {describe_range(meta)}" if meta else ""))
        try:
            number = float(value)
        except OverflowError:  # an int beyond the float range
            fail(path, value, "a finite number")
        if not math.isfinite(number):
            fail(path, value, "a finite number")
        _check_range(path, number, meta, value)
        return number
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(path, value, "an integer" + (f", {describe_range(meta)}" if meta else ""))
        _check_range(path, value, meta, value)
        return value
    if hint is bool:
        if not isinstance(value, bool):
            fail(path, value, "true or false")
        return value
    if hint is str:
        if not isinstance(value, str) or not value:
            fail(
                path,
                value,
                "a non-empty string"
                + (f", {describe_range(meta)}" if meta.get("choices") else ""),
            )
        if meta.get("choices") and value not in meta["choices"]:
            fail(path, value, describe_range(meta))
        most = meta.get("max_len") or MAX_STRING
        if len(value) > most:
            fail(path, value, f"a string of at most {most} characters")
        if "\x00" in value:
            fail(path, value, "a string without NUL characters")
        return value
    raise TypeError(f"schema type {hint!r} at {path} is not supported")


def _required(hint: Any, fld: dataclasses.Field) -> str:
    """What a missing required key takes: a section's keys, a list, or the value's range."""
    if dataclasses.is_dataclass(hint):
        return "a mapping with keys " + ", ".join(f.name for f in dataclasses.fields(hint))
    if typing.get_origin(hint) is tuple:
        return "a list"
    return describe_range(fld.metadata) if fld.metadata else "required"


def build(cls: type, raw: Any, path: str) -> Any:
    """Build dataclass ``cls`` from mapping ``raw``; ``path`` is the dotted key used in errors."""
    if not isinstance(raw, Mapping):
        fail(
            path, raw, f"a mapping with keys {', '.join(f.name for f in dataclasses.fields(cls))}"
        )
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(known), key=repr)  # keys may be of mixed types
    if unknown:
        key = unknown[0] if isinstance(unknown[0], str) else shown(unknown[0])
        key = key if len(key) <= 80 else shown(key)
        raise ConfigError(
            f"config: unknown key {path}.{key}; allowed keys in {path}: {', '.join(known)}"
        )
    kwargs = {}
    for name, fld in known.items():
        key = f"{path}.{name}"
        if name not in raw:
            if fld.default is dataclasses.MISSING:
                raise ConfigError(
                    f"config: missing key {key}; allowed: {_required(hints[name], fld)}"
                )
            continue
        kwargs[name] = _convert(key, raw[name], hints[name], fld.metadata)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (
        ValueError
    ) as err:  # cross-field checks in __post_init__ raise ValueError with a message
        text = " ".join(str(err).split())
        if len(text) > MAX_MESSAGE:
            text = text[: MAX_MESSAGE - 3] + "..."
        raise ConfigError(f"config: {path}: {text}") from err
