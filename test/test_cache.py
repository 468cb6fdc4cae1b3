"""The derived-model cache: one switch, one cached() helper, stale entries rebuilt."""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.io import cache


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("TAIL_BUFFET_CACHE", str(tmp_path))
    return tmp_path


def _counting_build(calls: list):
    def build():
        calls.append(1)
        return np.arange(3.0)

    return build


def _to(x):
    return {"x": x}


def _from(a):
    return a["x"]


def test_cached_builds_once_then_loads(folder):
    calls = []
    first = cache.cached("kind", "k1", _counting_build(calls), _to, _from)
    again = cache.cached("kind", "k1", _counting_build(calls), _to, _from)
    assert len(calls) == 1 and (folder / "kind" / "k1.npz").is_file()
    np.testing.assert_array_equal(first, again)


def test_disabled_neither_reads_nor_writes(folder):
    """Inside ``disabled`` (the CLI's --no-cache) every call builds, nothing is written, and an
    entry written before is not read; after it, caching is back."""
    calls = []
    cache.cached("kind", "k2", _counting_build(calls), _to, _from)
    with cache.disabled():
        assert cache.cache_dir() is None
        cache.cached("kind", "k2", _counting_build(calls), _to, _from)
        cache.cached("kind", "k3", _counting_build(calls), _to, _from)
    assert len(calls) == 3 and not (folder / "kind" / "k3.npz").exists()
    cache.cached("kind", "k2", _counting_build(calls), _to, _from)
    assert len(calls) == 3


def test_an_entry_of_another_layout_is_rebuilt(folder):
    cache.save("kind", "k4", {"old_name": np.zeros(2)})
    calls = []
    out = cache.cached("kind", "k4", _counting_build(calls), _to, _from)
    assert len(calls) == 1 and out.shape == (3,)
    assert set(cache.load("kind", "k4")) == {"x"}  # overwritten with the new layout


def test_environment_switch_off(monkeypatch):
    monkeypatch.setenv("TAIL_BUFFET_CACHE", "off")
    calls = []
    cache.cached("kind", "k5", _counting_build(calls), _to, _from)
    cache.cached("kind", "k5", _counting_build(calls), _to, _from)
    assert len(calls) == 2


# The entries of the aerodynamic stage: each must be rebuilt when an input that defines it
# changes (a key missing that input would return the first entry and fail the comparison).


def test_gaf_table_is_rebuilt_when_an_input_changes(folder, default_raw):
    from conftest import coarse_aero_config
    from tail_buffet_ros.aero.gaf import gaf_table
    from tail_buffet_ros.structure.modal import Structure

    cfg = coarse_aero_config(default_raw)
    structure = Structure.from_config(cfg)
    first = gaf_table(cfg, structure, 4)
    assert len(list((folder / "gaf").iterdir())) == 1
    again = gaf_table(cfg, structure, 4)
    assert len(list((folder / "gaf").iterdir())) == 1
    for name in ("k", "Q", "Q0"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    assert again.b_ref == first.b_ref
    faster = coarse_aero_config(default_raw, mach=0.3)
    fewer = (cfg, 3)
    for config, n in ((faster, 4), fewer):
        got = gaf_table(config, structure, n)
        with cache.disabled():
            fresh = gaf_table(config, structure, n)
        np.testing.assert_array_equal(got.Q, fresh.Q)
        np.testing.assert_array_equal(got.Q0, fresh.Q0)
    assert not np.allclose(gaf_table(faster, structure, 4).Q, first.Q)
    assert len(list((folder / "gaf").iterdir())) == 3


def _two_modes(zeta: float):
    from tail_buffet_ros.structure.modal import ModalModel

    omega = 2 * np.pi * np.array([10.0, 25.0])
    return ModalModel(
        omega=omega,
        M=np.eye(2),
        C=np.diag(2 * zeta * omega),
        K=np.diag(omega**2),
        B_piezo=np.zeros((2, 0)),
        C_sensor=np.zeros((0, 2)),
        C_monitor=np.zeros((1, 2)),
        rayleigh=(0.0, 0.0),
        patch_names=(),
        sensor_names=(),
        monitor_name="A",
    )


#: Negative aerodynamic damping on the second mode: both methods find flutter below 200 m/s.
_D = np.array([[-1.0, 1.0], [1.0, 0.2]])


def _counted(monkeypatch, module, name: str) -> list:
    """The computations ``module.name`` does (a cached call that loads is none)."""
    calls, solve = [], getattr(module, name)

    def counted(*a, **kw):
        if not kw.get("cached"):
            calls.append(1)
        return solve(*a, **kw)

    monkeypatch.setattr(module, name, counted)
    return calls


def test_pk_solution_is_rebuilt_when_an_input_changes(folder, monkeypatch):
    from tail_buffet_ros.aero import aeroelastic
    from tail_buffet_ros.aero.gaf import GAFTable

    k = np.geomspace(1e-3, 10.0, 30)
    table = GAFTable(k=k, Q=1j * k[:, None, None] * _D, Q0=np.zeros((2, 2)), b_ref=0.2)
    base = dict(modal=_two_modes(0.01), table=table, air_density=1.2, speeds=np.arange(5.0, 200))
    changes = {
        "damping": {"modal": _two_modes(0.02)},
        "GAFs": {"table": GAFTable(k=k, Q=1.1 * table.Q, Q0=table.Q0, b_ref=0.2)},
        "reference length": {"table": GAFTable(k=k, Q=table.Q, Q0=table.Q0, b_ref=0.25)},
        "air density": {"air_density": 1.0},
        "speeds": {"speeds": np.arange(5.0, 200, 2.0)},
    }
    calls = _counted(monkeypatch, aeroelastic, "pk_solution")
    first = aeroelastic.pk_solution(**base, cached=True)
    again = aeroelastic.pk_solution(**base, cached=True)
    assert len(calls) == 1 and again.flutter_speed == first.flutter_speed is not None
    np.testing.assert_array_equal(again.p, first.p)
    assert again.flutter_mode == first.flutter_mode == 1
    for what, change in changes.items():
        args = {**base, **change}
        got = aeroelastic.pk_solution(**args, cached=True)
        fresh = aeroelastic.pk_solution(**args)
        assert got.flutter_speed == fresh.flutter_speed != first.flutter_speed, what
        np.testing.assert_array_equal(got.p, fresh.p)
    assert len(calls) == 1 + 2 * len(changes)


def test_stability_sweep_is_rebuilt_when_an_input_changes(folder, monkeypatch):
    from tail_buffet_ros.aero import aeroelastic
    from tail_buffet_ros.aero.rfa import RationalApproximation

    def fit(scale: float) -> RationalApproximation:
        return RationalApproximation(
            method="roger",
            A0=np.zeros((2, 2)),
            A1=scale * _D,
            A2=np.zeros((2, 2)),
            D=np.array([[0.1], [0.0]]),
            E=np.array([[1.0, 0.0]]),
            R=np.array([-0.3]),
            n_lag=1,
            rel_error=0.0,
        )

    base = dict(
        modal=_two_modes(0.01),
        rfa=fit(1.0),
        air_density=1.2,
        b_ref=0.2,
        speeds=np.arange(5.0, 200),
    )
    changes = {
        "damping": {"modal": _two_modes(0.02)},
        "fit": {"rfa": fit(1.1)},
        "air density": {"air_density": 1.0},
        "reference length": {"b_ref": 0.25},
    }
    calls = _counted(monkeypatch, aeroelastic, "stability_sweep")
    first = aeroelastic.stability_sweep(**base, cached=True)
    again = aeroelastic.stability_sweep(**base, cached=True)
    assert len(calls) == 1 and again.flutter_speed == first.flutter_speed is not None
    np.testing.assert_array_equal(again.eigenvalues, first.eigenvalues)
    assert again.divergence_speed is first.divergence_speed is None
    for what, change in changes.items():
        args = {**base, **change}
        got = aeroelastic.stability_sweep(**args, cached=True)
        fresh = aeroelastic.stability_sweep(**args)
        assert got.flutter_speed == fresh.flutter_speed != first.flutter_speed, what
        np.testing.assert_array_equal(got.eigenvalues, fresh.eigenvalues)
    assert len(calls) == 1 + 2 * len(changes)


def test_a_fit_is_keyed_by_its_table_and_settings_only(folder, monkeypatch):
    """The fit depends on its GAF table and settings alone: the same table (a study's other
    airspeed: k and Q do not change with it) loads the first fit; a table of other values (a
    scaled stiffness moves an automatic k_max) or other settings is fitted again, as fresh."""
    import dataclasses

    from tail_buffet_ros.aero import model
    from tail_buffet_ros.aero.gaf import GAFTable

    k = np.geomspace(0.01, 1.0, 12)
    s = 1j * k[:, None, None]
    base = np.array([[2.0, 0.3], [0.1, 1.5]])
    table = GAFTable(k=k, Q=base + s * base.T + s / (s + 0.2), Q0=base + 0.0, b_ref=0.5)
    calls = _counted(monkeypatch, model, "fit_rfa")
    first = model.cached_fit(table, "roger", 2, True)
    same = model.cached_fit(dataclasses.replace(table, Q=table.Q.copy()), "roger", 2, True)
    assert len(calls) == 1
    np.testing.assert_array_equal(same.A1, first.A1)
    others = {
        "k": (dataclasses.replace(table, k=1.3 * k), "roger", 2, True),
        "b_ref": (dataclasses.replace(table, b_ref=0.6), "roger", 2, True),
        "lags": (table, "roger", 3, True),
        "k0": (table, "roger", 2, False),
        "method": (table, "minimum_state", 2, True),
    }
    for what, args in others.items():
        got = model.cached_fit(*args)
        fresh = model.fit_rfa(*args)
        np.testing.assert_array_equal(got.A1, fresh.A1, err_msg=what)
        assert got.n_lag == args[2] and got.method == args[1], what
    assert len(calls) == 1 + 2 * len(others)


def test_pod_is_cached_and_rebuilt_for_another_spectrum_or_fraction(folder, monkeypatch):
    """The POD modes come from the cache for the same spectrum and energy fraction, equal to a
    fresh decomposition; another spectrum or fraction is decomposed again."""
    from tail_buffet_ros.buffet import pod as pod_module
    from tail_buffet_ros.buffet.spectra import CrossSpectrum

    rng = np.random.default_rng(1)
    omega = np.linspace(1.0, 100.0, 40)
    X = rng.normal(size=(40, 5, 5)) + 1j * rng.normal(size=(40, 5, 5))
    S = np.einsum("kij,klj->kil", X, X.conj())  # Hermitian positive
    spectrum = CrossSpectrum(omega=omega, S=S, points=np.zeros((5, 3)))
    calls = _counted(monkeypatch, pod_module, "pod")
    first = pod_module.cached_pod(spectrum, 0.9)
    again = pod_module.cached_pod(spectrum, 0.9)
    assert len(calls) == 1
    fresh = pod_module.pod(spectrum, 0.9)
    for got in (first, again):
        np.testing.assert_array_equal(got.vectors, fresh.vectors)
        np.testing.assert_array_equal(got.eigenvalues, fresh.eigenvalues)
    other = CrossSpectrum(omega=omega, S=2.0 * S, points=spectrum.points)
    np.testing.assert_allclose(
        pod_module.cached_pod(other, 0.9).eigenvalues, 2 * fresh.eigenvalues
    )
    assert pod_module.cached_pod(spectrum, 0.99).n_modes >= first.n_modes
    assert len(calls) == 1 + 1 + 2  # the fresh one above, then two rebuilds


# -- one key recipe: a new version of a kind changes every key below it ----------------------
#: What each computed stage is computed from, read off the pipeline (not off cache.KINDS): the
#: design from the FE solution, the DLM, the mode shapes at the panels, the GAF table, its fit,
#: the POD and its filters; a study point from all of it and the flutter solutions.
DESIGN_UPSTREAM = {"structure", "points", "aic", "aic-steady", "gaf", "rfa", "pod", "buffet"}


def _stage_keys(cfg, problem) -> dict[str, str]:
    """The keys the real key functions give for ``problem`` of ``cfg``."""
    from tail_buffet_ros.buffet.model import buffet_cache_key
    from tail_buffet_ros.buffet.pod import pod_key
    from tail_buffet_ros.control_design.tail_design import design_key
    from tail_buffet_ros.structure.fe_model import fe_cache_key

    b, spectrum = cfg.buffet, problem.buffet.spectrum
    return {
        "structure": fe_cache_key(cfg),
        "pod": pod_key(spectrum, b.energy_fraction),
        "buffet": buffet_cache_key(spectrum, b.energy_fraction, b.filter_order),
        "design": design_key(cfg, problem, "dlqg"),
    }


@pytest.mark.parametrize("bumped", sorted(cache.KINDS))
def test_a_new_version_of_a_stage_changes_the_keys_computed_from_it(
    bumped, coarse_problem, monkeypatch
):
    """A new version of any kind changes its own key and the key of every stage computed from
    it, and no other: the design's key held a hand-kept list of four schemas, and the buffet
    filters' key none of the POD's (a new POD reused the old filters)."""
    cfg = coarse_problem.aero.config
    before = _stage_keys(cfg, coarse_problem)
    k = cache.KINDS[bumped]
    monkeypatch.setitem(cache.KINDS, bumped, cache.Kind(k.version + "-new", k.upstream))
    after = _stage_keys(cfg, coarse_problem)
    expected = {
        "structure": {"structure"},
        "pod": {"pod"},
        "buffet": {"pod", "buffet"},
        "design": DESIGN_UPSTREAM | {"design"},
    }
    changed = {stage for stage in before if before[stage] != after[stage]}
    assert changed == {stage for stage, up in expected.items() if bumped in up}


def test_a_new_pod_refits_the_buffet_filters(folder, default_raw, monkeypatch):
    """End to end: the filters are fitted again after a new POD version (before, their key held
    neither the POD's version nor the package's, and the stale filters were loaded)."""
    from tail_buffet_ros.buffet import model
    from tail_buffet_ros.config.tail import parse_config

    cfg = parse_config(default_raw)
    calls = _counted(monkeypatch, model, "fit_filters")
    model.build_buffet_model(cfg)
    model.build_buffet_model(cfg)
    assert len(calls) == 1  # cached
    k = cache.KINDS["pod"]
    monkeypatch.setitem(cache.KINDS, "pod", cache.Kind(k.version + "-new", k.upstream))
    model.build_buffet_model(cfg)
    assert len(calls) == 2
