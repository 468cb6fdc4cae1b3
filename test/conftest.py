"""Shared fixtures: configs built from the packaged default, an isolated cache per test session."""

from __future__ import annotations

import contextlib
import copy
import os
import warnings
from pathlib import Path

# One BLAS thread, as the CLI runs (cli.main.one_blas_thread), for the tests and the nodes they
# start: the matrices are small, and the ROS tests' busy loops beside a second BLAS thread made
# unrelated tests several times slower.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest  # noqa: E402
import yaml  # noqa: E402

from tail_buffet_ros.config.tail import TailConfig, default_config_path, parse_config
from tail_buffet_ros.io.yaml_reader import Loader
from tail_buffet_ros.quality import ResultWarning

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def default_raw() -> dict:
    """The packaged default config as a plain mapping."""
    return yaml.load(default_config_path().read_text(), Loader=Loader)


def raw_with(raw: dict, **sections) -> dict:
    """A deep copy of ``raw`` with whole sections replaced."""
    out = copy.deepcopy(raw)
    out.update(copy.deepcopy(sections))
    return out


def plate_config(
    raw: dict,
    *,
    chord: float,
    span: float,
    thickness: float,
    n_chord: int,
    n_span: int,
    E: float = 70e9,
    nu: float = 0.3,
    rho: float = 2700.0,
    patches: list | None = None,
) -> TailConfig:
    """A rectangular, unswept plate clamped at y = 0, derived from the default config."""
    cfg = raw_with(
        raw,
        geometry={
            "root_chord": chord,
            "tip_chord": chord,
            "span": span,
            "sweep_le_deg": 0.0,
            "thickness": thickness,
        },
        material={"E": E, "nu": nu, "rho": rho},
        mesh={"n_chord": n_chord, "n_span": n_span},
        patches=patches or [],
        sensors=[{"name": "s1", "x": chord / 2, "y": span / 2}],
        monitor={"name": "A", "x": chord, "y": span},
        modal={"n_modes": 5, "n_modes_computed": 6},
    )
    return parse_config(cfg)


@contextlib.contextmanager
def no_result_warnings():
    """Inside, any ResultWarning (a poor fit, a failed cross-check) fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResultWarning)
        yield


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Every test session gets its own model cache (nothing read from or left in ~/.cache)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("TAIL_BUFFET_CACHE", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def default_models():
    """The default tail's config, its models and tuned controller built once into the
    session's cache, where the node processes of a test find them (else each would build them:
    a minute)."""
    from tail_buffet_ros.config.tail import load_config
    from tail_buffet_ros.simulation.sampled_tail import sampled_controller, sampled_plant

    cfg = load_config(None)
    problem, _ = sampled_plant(cfg)
    sampled_controller(cfg, problem=problem)
    return cfg


_LOOP_RATE = []
_AT_LOOP_RATE: list[str] = []  # the tests that ran at it


@pytest.fixture
def loop_rate(request, tmp_path_factory):
    """The loop rate the realtime ROS tests run at (:func:`ros_helpers.sustained_rate`),
    calibrated once per session."""
    from ros_helpers import sustained_rate

    if not _LOOP_RATE:
        _LOOP_RATE.append(sustained_rate(tmp_path_factory.mktemp("loop_rate")))
    rate = _LOOP_RATE[0]
    if not rate.healthy:
        # A loop that misses its ticks even at 100 Hz cannot show what a fault does to it, and
        # a suite whose fault tests skip would be green without exercising them: fail.
        pytest.fail(rate.describe())
    _AT_LOOP_RATE.append(request.node.name)
    return rate


def pytest_terminal_summary(terminalreporter):
    """State the rate of the realtime tests (and why) and which tests ran at it, last."""
    for rate in _LOOP_RATE:
        names = ", ".join(_AT_LOOP_RATE)
        terminalreporter.write_line(f"{rate.describe()}; {len(_AT_LOOP_RATE)} tests: {names}")


def coarse_aero_yaml(path: Path, raw: dict, k_max: float = 4.0) -> Path:
    """The default tail on coarse grids (12 reduced frequencies up to ``k_max``) as a YAML file."""
    out = raw_with(raw, mesh={"n_chord": 10, "n_span": 10})
    out["aero"] = dict(
        raw["aero"],
        panels={"n_chord": 8, "n_span": 6},
        reduced_frequencies={"k_min": 0.001, "k_max": k_max, "n": 12, "spacing": "log"},
    )
    path.write_text(yaml.safe_dump(out))
    return path


def coarse_control_yaml(path: Path, raw: dict) -> Path:
    """:func:`coarse_aero_yaml` with a coarse weight grid and one weight for all patches (the
    command line's tests: the budgets are test_tuning's, a third of the tuning time)."""
    coarse_aero_yaml(path, raw)
    out = yaml.safe_load(path.read_text())
    out["control"] = dict(
        raw["control"], rho_grid={"min": 1e-13, "max": 1e-6, "n": 12}, voltage_budgets="shared"
    )
    path.write_text(yaml.safe_dump(out))
    return path


def coarse_aero_config(raw: dict, sweep_le_deg: float | None = None, **aero) -> TailConfig:
    """The default tail on coarse structural and aerodynamic grids (seconds to build)."""
    geometry = dict(raw["geometry"])
    if sweep_le_deg is not None:
        geometry["sweep_le_deg"] = sweep_le_deg
    a = copy.deepcopy(raw["aero"])
    a.update(
        {
            "panels": {"n_chord": 8, "n_span": 6},
            "reduced_frequencies": {"k_min": 0.001, "k_max": 4.0, "n": 12, "spacing": "log"},
        }
    )
    a.update(aero)
    out = raw_with(raw, geometry=geometry, mesh={"n_chord": 10, "n_span": 10}, aero=a)
    if sweep_le_deg is not None:  # keep the points on the re-swept planform
        out["sensors"] = [
            {"name": "s1", "x": 0.1, "y": 0.25},
            {"name": "s2", "x": 0.25, "y": 0.25},
        ]
        out["monitor"] = {"name": "A", "x": 0.0 if sweep_le_deg < 0 else 0.5, "y": 0.5}
    return parse_config(out)


@pytest.fixture(scope="session")
def coarse_problem(default_raw):
    """The control problem (Eqs. 54-58) of :func:`coarse_aero_config`, built once a session."""
    from tail_buffet_ros.control_design.tail_design import control_problem

    return control_problem(coarse_aero_config(default_raw))
