"""Derived-model cache: ``.npz`` files keyed by a SHA-256 of the inputs that define them.

Location: ``$TAIL_BUFFET_CACHE`` if set, else ``$XDG_CACHE_HOME/tail_buffet_ros`` (default
``~/.cache/tail_buffet_ros``). Set ``TAIL_BUFFET_CACHE=off`` to disable. Writes are atomic (temp
file
and rename), so an interrupted build never leaves a half-written entry.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path
from typing import Mapping

import numpy as np

log = logging.getLogger(__name__)


def cache_dir() -> Path | None:
    """The cache folder, or None when caching is switched off."""
    env = os.environ.get("TAIL_BUFFET_CACHE")
    if env == "off":
        return None
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "tail_buffet_ros"


def cache_path(kind: str, key: str) -> Path | None:
    """Where the entry ``kind``/``key`` lives (None when caching is off)."""
    root = cache_dir()
    return None if root is None else root / kind / f"{key}.npz"


def load(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """Arrays of a cached entry, or None if absent or unreadable (then it is rebuilt)."""
    path = cache_path(kind, key)
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError) as err:
        log.warning("cache entry %s is unreadable (%s); rebuilding", path, err)
        return None


def save(kind: str, key: str, arrays: Mapping[str, np.ndarray]) -> Path | None:
    """Store arrays atomically; returns the path (None when caching is off)."""
    path = cache_path(kind, key)
    if path is None:
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **arrays)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    return path
