"""Actuator layout study: patch grids, masses against the trapezoid by hand, the study's
constraints, ranking and reuse of the DLM influence matrices, the command's errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tail_buffet_ros.cli.main import main
from tail_buffet_ros.control_design import layout as study
from tail_buffet_ros.control_design.layout import Layout, added_mass, fin_mass, pareto_front
from tail_buffet_ros.config.tail import load_config

from conftest import coarse_aero_config

AUTO_K = {"k_min": 0.001, "k_max": "auto", "n": 12, "spacing": "log"}


def test_a_layout_tiles_its_rectangle_root_row_first():
    cfg = load_config()
    lay = Layout(2, 3, (0.1, 0.9), (0.0, 0.5), "both", chord_gap=0.05, span_gap=0.02)
    p = lay.patches(cfg)
    assert [q.name for q in p] == [f"P{i}" for i in range(1, 7)]
    width = (0.8 - 2 * 0.05) / 3
    np.testing.assert_allclose(
        [q.chord_start for q in p[:3]], [0.1, 0.1 + width + 0.05, 0.9 - width], atol=1e-6
    )
    np.testing.assert_allclose([q.chord_end - q.chord_start for q in p], width, atol=2e-6)
    span = cfg.geometry.span
    assert p[0].y_start == 0 and p[3].y_end == pytest.approx(0.5 * span, abs=1e-6)
    assert p[3].y_start - p[0].y_end == pytest.approx(0.02 * span, abs=2e-6)
    assert {q.face for q in p} == {"both"}
    with pytest.raises(ValueError, match="do not fit"):
        Layout(1, 10, (0.0, 0.1), (0.0, 0.5), chord_gap=0.02).patches(cfg)


def test_masses_are_the_trapezoid_areas_by_hand():
    """A chord-fraction strip [xi0, xi1] x [y0, y1] of a trapezoid with chord c(y) = c_r -
    (c_r - c_t) y / b has the area (xi1 - xi0) (c_r (y1 - y0) - (c_r - c_t) (y1^2 - y0^2) / 2b)."""
    base = load_config()
    g, pz = base.geometry, base.piezo
    lay = Layout(2, 2, (0.1, 0.9), (0.1, 0.7), "both", chord_gap=0.1, span_gap=0.1)
    cfg = dataclasses.replace(base, patches=lay.patches(base))
    cr, ct, b = g.root_chord, g.tip_chord, g.span
    area = 0.0
    for q in cfg.patches:
        y0, y1 = q.y_start, q.y_end
        area += (q.chord_end - q.chord_start) * (
            cr * (y1 - y0) - (cr - ct) * (y1**2 - y0**2) / (2 * b)
        )
    assert added_mass(cfg) == pytest.approx(2 * area * pz.thickness * pz.rho, rel=1e-9)
    assert fin_mass(cfg) == pytest.approx(base.material.rho * g.thickness * 0.5 * (cr + ct) * b)
    assert added_mass(dataclasses.replace(cfg, patches=())) == 0.0


def test_pareto_front_by_hand():
    pts = [(0.1, 0.3), (0.2, 0.2), (0.2, 0.5), (0.3, 0.45), (0.4, 0.6), (0.05, 0.1)]
    assert pareto_front(pts) == [5, 0, 2, 4]


@pytest.fixture(scope="module")
def coarse(default_raw):
    """Coarse grids, k_max auto; sof on a short weight grid and a looser fit tolerance, so
    that the verification (a 12-mode fit for the spillover plant) takes seconds."""
    rfa = dict(default_raw["aero"]["rfa"], tolerance=0.05)
    cfg = coarse_aero_config(default_raw, reduced_frequencies=AUTO_K, rfa=rfa)
    control = dataclasses.replace(
        cfg.control, controller="sof", rho_grid=dataclasses.replace(cfg.control.rho_grid, n=8)
    )
    return dataclasses.replace(cfg, control=control)


def test_study_refuses_ranks_and_verifies(coarse):
    """Root patches over most of the chord beat a narrow strip of the same rows (the root
    carries the bending strain); a layout over the mass budget, one with too many patches and
    one off the planform's rules are refused before any model is built."""
    wide = Layout(2, 2, (0.05, 0.95), (0.0, 0.4))
    narrow = Layout(2, 2, (0.4, 0.6), (0.0, 0.4))
    heavy = Layout(2, 2, (0.05, 0.95), (0.0, 0.9), "both")
    many = Layout(4, 4, (0.05, 0.95), (0.0, 0.4))
    result = study.run_study(
        coarse,
        [narrow, wide, heavy, many],
        max_added_mass=0.25,
        max_patches=12,
        mesh=None,
        n_verify=1,
    )
    reasons = {lay: why for lay, why in result.refused}
    assert "added mass" in reasons[heavy] and "> 25 %" in reasons[heavy]
    assert "16 patches > 12" in reasons[many]
    bounds = {s.layout: s.bound for s in result.screened}
    assert set(bounds) == {narrow, wide}
    assert bounds[wide] > bounds[narrow] + 0.05
    assert [v.layout for v in result.verified] == [wide]
    best = result.best
    assert best is not None and best.layout == wide and best.spillover_stable
    assert 0 < best.reduction <= best.bound + 1e-9  # an output controller under the LQR bound
    assert best.max_3sigma_voltage <= coarse.control.voltage_limit * (1 + 1e-9)


def test_screening_on_the_study_engine_equals_the_serial_map(coarse):
    """The layout study's evaluations through a 2-worker Dask cluster (``cluster_map``, what
    ``layout --workers 2`` runs) give the serial map's screening, in its order, to the
    screening's own accuracy: its bound is found to 0.05 % (``SCREEN_TOLERANCE``), and each
    process's FE eigensolver starts from its own random vector, so the root-finder may stop a
    step apart (1e-6 measured)."""
    from tail_buffet_ros.study.cluster import cluster_map, study_client

    layouts = [Layout(2, 2, (0.05, 0.95), (0.0, 0.4)), Layout(2, 2, (0.4, 0.6), (0.0, 0.4))]
    kw = dict(max_added_mass=0.25, max_patches=12, mesh=None, n_verify=0)
    serial = study.run_study(coarse, layouts, **kw)
    with study_client("local", 2) as client:
        engine = study.run_study(coarse, layouts, mapper=cluster_map(client), **kw)
    assert [s.layout for s in engine.screened] == [s.layout for s in serial.screened] == layouts
    for got, want in zip(engine.screened, serial.screened):
        assert got.bound is not None and got.bound == pytest.approx(want.bound, rel=5e-4)
        assert got.added_mass_fraction == want.added_mass_fraction


def test_screening_reuses_the_dlm_influence_matrices(coarse, monkeypatch):
    """The study fixes the reduced frequencies, so a layout whose modes differ still finds the
    influence matrices of the first one in the cache: computing them again fails the test."""
    from tail_buffet_ros.aero import dlm

    base = study.study_base(coarse)
    first = study.screen(base, Layout(3, 3, (0.08, 0.81), (0.0, 0.38)), None)
    assert first.bound is not None

    def no_dlm(*_, **__):
        raise AssertionError("the DLM influence matrices were computed again")

    monkeypatch.setattr(dlm, "_oscillatory_chunk", no_dlm)
    other = study.screen(base, Layout(2, 3, (0.03, 0.97), (0.0, 0.5), "both"), None)
    assert other.bound is not None and other.bound != first.bound, other.note


@pytest.mark.parametrize(
    "args, message",
    [
        (["--span-ends", "1.5"], "--span-ends [1.5]; allowed: 0 to 1"),
        (["--max-added-mass", "-1"], "--max-added-mass -1.0; allowed: 0 to 2"),
        (["--screen-mesh", "2"], "--screen-mesh 2; allowed: 0 or 4 to 400"),
        (["--chord-starts", "0.9", "--chord-ends", "0.5"], "no candidate layout"),
    ],
)
def test_layout_command_refuses_bad_options(args, message, capsys):
    assert main(["layout", *args]) == 2
    assert message in capsys.readouterr().err
