"""Derived-model cache: ``.npz`` files keyed by a SHA-256 of the inputs that define them.

Location: ``$TAIL_BUFFET_CACHE`` if set, else ``$XDG_CACHE_HOME/tail_buffet_ros`` (default
``~/.cache/tail_buffet_ros``). One switch turns it off: ``TAIL_BUFFET_CACHE=off``, the CLI's
``--no-cache`` (:func:`set_enabled`) or :func:`disabled` around a build. Writes are atomic (temp
file and rename), so an interrupted build never leaves a half-written entry.

The builders say what they cache with :func:`cached`; the objects convert themselves
(``to_arrays`` / ``from_arrays``), so the physics knows nothing of files.

Every key is made one way, :func:`key`: the entry's kind with its version and the versions of
every kind it is derived from (:data:`KINDS`, declared once), the package's version, and the
inputs that define it. A new version of any kind (how an FE model or a buffet fit is computed)
so changes the key of everything below it, and no list of upstream schemas is kept anywhere
else.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Mapping, TYPE_CHECKING, TypeVar

if TYPE_CHECKING:
    import numpy as np


log = logging.getLogger(__name__)
T = TypeVar("T")
_enabled = True  # this process's switch (the CLI's --no-cache)


def set_enabled(on: bool) -> None:
    """Switch caching on or off for this process."""
    global _enabled
    _enabled = bool(on)


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """No cache reads or writes inside (a fresh build, e.g. a benchmark's or a test's)."""
    before = _enabled
    set_enabled(False)
    try:
        yield
    finally:
        set_enabled(before)


def cache_dir() -> Path | None:
    """The cache folder, or None when caching is switched off."""
    env = os.environ.get("TAIL_BUFFET_CACHE")
    if env == "off" or not _enabled:
        return None
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "tail_buffet_ros"


def cache_path(kind: str, key: str) -> Path | None:
    """Where the entry ``kind``/``key`` lives (None when caching is off)."""
    root = cache_dir()
    return None if root is None else root / kind / f"{key}.npz"


def stored(kind: str, key: str) -> bool:
    """Whether the entry ``kind``/``key`` is in the cache (False when caching is off)."""
    path = cache_path(kind, key)
    return path is not None and path.is_file()


def load(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """Arrays of a cached entry, or None if absent or unreadable (then it is rebuilt)."""
    import numpy as np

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
    import numpy as np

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


@dataclass(frozen=True)
class Kind:
    """A kind of cache entry: ``version`` says how it is computed (a new one when that changes),
    ``upstream`` the kinds it is computed from."""

    version: str
    upstream: tuple[str, ...] = ()


#: Every kind of entry, its version and what it is computed from (the folder names).
KINDS: dict[str, Kind] = {
    "structure": Kind("fe-2"),  # the FE solution (structure.fe_model)
    "points": Kind("points-1", ("structure",)),  # mode shapes at planform points
    "aic": Kind("aic-2"),  # DLM influence matrices Q_jj(k); 2: computed on the unit grid
    "aic-steady": Kind("aic-2"),  # Q_jj at k = 0
    "gaf": Kind("gaf-1", ("aic", "aic-steady", "points")),  # the GAF table, Eq. (20)
    "rfa": Kind("rfa-1", ("gaf",)),  # its rational fit, Eqs. (21)-(26)
    "sweep": Kind("flutter-1", ("rfa",)),  # the state-space stability sweep
    "pk": Kind("flutter-1", ("gaf",)),  # the p-k solution
    "pod": Kind("pod-1"),  # POD of the buffet cross-spectrum, Eqs. (31)-(40)
    # the colorizing filters of Eqs. (41)-(53), fitted to the POD modes; 2: the analytic
    # Jacobian (another local optimum); 3: no pole below the band
    "buffet": Kind("buffet-filter-3", ("pod",)),
    # 3: anti-windup input Hc; 4: per-patch budgets; 5: sampled loop; 6: the root-finding
    # tuner; 7: a gain margin where stability bounds the control; 8-9: held to
    # control.requirements over the uncertainty set, what bounds it (Tuned.bound)
    "design": Kind("design-9", ("structure", "rfa", "buffet")),
    "study-point": Kind("study-point-1", ("design", "sweep", "pk")),  # one study point's row
}


def lineage(kind: str) -> tuple[str, ...]:
    """``kind`` and every kind upstream of it, each as ``name=version``, sorted."""
    seen: dict[str, str] = {}
    todo = [kind]
    while todo:
        k = todo.pop()
        if k not in seen:
            seen[k] = KINDS[k].version
            todo.extend(KINDS[k].upstream)
    return tuple(f"{k}={v}" for k, v in sorted(seen.items()))


def key(kind: str, *inputs: str | float | np.ndarray) -> str:
    """The key of an entry of ``kind`` defined by ``inputs`` (text, numbers, arrays; config
    sections as ``config.tail.sections_text``): with its lineage (:func:`lineage`) and the
    package's version."""
    from .. import __version__

    return digest(*lineage(kind), f"tail_buffet_ros {__version__}", *inputs)


def digest(*parts: str | float | np.ndarray) -> str:
    """SHA-256 of text and numbers (arrays by dtype, shape and bytes), each part framed by its
    length (what :func:`key` hashes)."""
    import numpy as np

    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, str):
            text = part.encode()
            h.update(f"s{len(text)}:".encode() + text)
        else:
            a = np.ascontiguousarray(part)
            h.update(f"a{a.dtype.str}{a.shape}:".encode() + a.tobytes())
    return h.hexdigest()


def cached(
    kind: str,
    key: str,
    build: Callable[[], T],
    to_arrays: Callable[[T], Mapping[str, np.ndarray]],
    from_arrays: Callable[[dict[str, np.ndarray]], T],
) -> T:
    """The entry ``kind``/``key`` if cached (and readable as ``from_arrays``), else ``build()``,
    stored as ``to_arrays``."""
    arrays = load(kind, key)
    if arrays is not None:
        try:
            out = from_arrays(arrays)
        except (KeyError, ValueError, IndexError) as err:  # an entry of an older layout
            log.warning("cache entry %s/%s does not fit (%s); rebuilding", kind, key[:12], err)
        else:
            log.info("%s: loaded from cache %s", kind, key[:12])
            return out
    out = build()
    path = save(kind, key, to_arrays(out))
    if path is not None:
        log.info("%s: cached as %s", kind, path)
    return out
