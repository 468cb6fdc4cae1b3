"""Shared fixtures: configs built from the packaged default, an isolated cache per test session."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from tail_buffet_ros.io.config import TailConfig, _Loader, default_config_path, parse_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def default_raw() -> dict:
    """The packaged default config as a plain mapping."""
    return yaml.load(default_config_path().read_text(), Loader=_Loader)


def raw_with(raw: dict, **sections) -> dict:
    """A deep copy of ``raw`` with whole sections replaced."""
    out = copy.deepcopy(raw)
    out.update(copy.deepcopy(sections))
    return out


def plate_config(raw: dict, *, chord: float, span: float, thickness: float, n_chord: int,
                 n_span: int, E: float = 70e9, nu: float = 0.3, rho: float = 2700.0,
                 patches: list | None = None) -> TailConfig:
    """A rectangular, unswept plate clamped at y = 0, derived from the default config."""
    cfg = raw_with(raw,
                   geometry={"root_chord": chord, "tip_chord": chord, "span": span,
                             "sweep_le_deg": 0.0, "thickness": thickness},
                   material={"E": E, "nu": nu, "rho": rho},
                   mesh={"n_chord": n_chord, "n_span": n_span},
                   patches=patches or [],
                   sensors=[{"name": "s1", "x": chord / 2, "y": span / 2}],
                   monitor={"name": "A", "x": chord, "y": span},
                   modal={"n_modes": 5, "n_modes_computed": 6})
    return parse_config(cfg)


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Every test session gets its own model cache (nothing read from or left in ~/.cache)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("TAIL_BUFFET_CACHE", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()
