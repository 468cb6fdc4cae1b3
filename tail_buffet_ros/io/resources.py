"""The machine's memory, checked before a large allocation: what is available now and one
refusal for a model that would not fit (the estimates are their models' own:
``structure.memory``, ``aero.memory``).
"""

from __future__ import annotations

import os

from ..exceptions import ConfigError

#: Fixed allowance for the interpreter and libraries already loaded (bytes).
BASE_BYTES = 50e6


def available_memory() -> float | None:
    """Bytes available to a new allocation now (``MemAvailable``), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(what: str, estimate: float, hint: str, available: float | None = None) -> None:
    """Refuse (ConfigError naming ``what``) a build whose estimated peak ``estimate`` (bytes),
    with :data:`BASE_BYTES`, exceeds the memory available now (``available``: given)."""
    available = available_memory() if available is None else available
    if available is None or estimate + BASE_BYTES <= available:
        return
    raise ConfigError(
        f"config: {what} needs about {(estimate + BASE_BYTES) / 1e9:.3g} GB of memory, more "
        f"than the {available / 1e9:.3g} GB available; allowed: {hint}"
    )
