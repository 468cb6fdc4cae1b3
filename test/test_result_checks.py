"""Results that cannot go silently wrong: the k range covers the retained modes, the fit takes
lags until it is within tolerance, the flutter and divergence methods are compared, and every
command lists what it warned about (``--strict`` exits 3)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tail_buffet_ros.io import cache
from tail_buffet_ros.aero import checks
from tail_buffet_ros.aero.aeroelastic import divergence_speed, pk_solution, stability_sweep
from tail_buffet_ros.aero.gaf import gaf_table
from tail_buffet_ros.aero.model import build_aero_model, configured_fit
from tail_buffet_ros.aero.rfa import fit_minimum_state
from tail_buffet_ros.cli.main import EXIT_WARNINGS, main
from tail_buffet_ros.quality import ResultWarning
from tail_buffet_ros.structure.modal import Structure

from conftest import coarse_aero_config, coarse_aero_yaml, no_result_warnings


def _coarse(default_raw, **aero):
    return coarse_aero_config(default_raw, **aero)


def _quiet(fn, *args, **kwargs):
    """Call ``fn`` and fail on any ResultWarning."""
    with no_result_warnings():
        return fn(*args, **kwargs)


@pytest.fixture(scope="module")
def coarse_model(default_raw):
    return build_aero_model(_coarse(default_raw))


def test_lags_are_raised_until_the_weighted_error_is_within_tolerance(coarse_model):
    cfg = coarse_model.config
    rfa = dataclasses.replace(cfg.aero.rfa, n_lag=1, tolerance=0.015, max_lag=12)
    cfg = dataclasses.replace(cfg, aero=dataclasses.replace(cfg.aero, rfa=rfa))
    table = coarse_model.table
    with cache.disabled():
        fit = _quiet(configured_fit, cfg, table)
    # The error recomputed from what the fit evaluates to, not the number it carries.
    peak = np.abs(table.Q).max(axis=0)
    W = 1.0 / np.maximum(peak, 0.01 * peak.max())
    error = np.linalg.norm(W * (fit.evaluate(table.k) - table.Q)) / np.linalg.norm(W * table.Q)
    assert error == pytest.approx(fit.rel_error, rel=1e-9)
    assert error <= 0.015 and fit.n_lag > 1
    assert fit_minimum_state(table, fit.n_lag - 1).rel_error > 0.015  # the fewest that do


def test_a_fit_that_stays_above_its_tolerance_is_a_warning(coarse_model):
    cfg = coarse_model.config
    rfa = dataclasses.replace(cfg.aero.rfa, n_lag=1, tolerance=0.001, max_lag=2)
    cfg = dataclasses.replace(cfg, aero=dataclasses.replace(cfg.aero, rfa=rfa))
    with pytest.warns(ResultWarning, match=r"above aero\.rfa\.tolerance = 0\.1 %"):
        model = build_aero_model(cfg)
    assert model.rfa.n_lag in (1, 2) and model.rfa.rel_error > 0.001


def test_auto_k_max_covers_every_retained_mode_at_the_lowest_speed_of_interest(default_raw):
    cfg = _coarse(default_raw, reduced_frequencies={"k_min": 0.001, "k_max": "auto", "n": 12})
    for speed_min in (None, 20.0):
        rf = dataclasses.replace(cfg.aero.reduced_frequencies, speed_min=speed_min)
        c = dataclasses.replace(cfg, aero=dataclasses.replace(cfg.aero, reduced_frequencies=rf))
        structure = Structure.from_config(c)
        table = _quiet(gaf_table, c, structure, c.modal.n_modes)
        v = speed_min or c.aero.airspeed
        k_modes = 2 * np.pi * structure.fe.freq_hz[: c.modal.n_modes] * table.b_ref / v
        assert np.all(k_modes < table.k.max()) and table.k.max() < 2 * k_modes.max()


def test_a_fixed_k_max_that_leaves_a_mode_out_is_a_warning(default_raw):
    cfg = _coarse(default_raw, reduced_frequencies={"k_min": 0.001, "k_max": 1.0, "n": 12})
    with pytest.warns(ResultWarning, match=r"highest retained mode .* above the table's k_max"):
        build_aero_model(cfg)


def _sweep_and_pk(model, rfa=None):
    a = model.config.aero
    speeds = np.linspace(a.sweep.v_min, a.sweep.v_max, a.sweep.n)
    sweep = stability_sweep(
        model.modal, rfa or model.rfa, a.air_density, model.table.b_ref, speeds
    )
    return sweep, pk_solution(model.modal, model.table, a.air_density, speeds)


def test_flutter_methods_that_disagree_are_reported_with_both_speeds(coarse_model):
    m = coarse_model
    static = divergence_speed(m.modal, m.table.Q0, m.config.aero.air_density)
    sweep, pk = _sweep_and_pk(m)
    agreed = _quiet(checks.flutter_agreement, m.config, m.table, sweep, pk, static)
    assert agreed["speed_difference"] < checks.AGREEMENT
    # A fit whose aerodynamic damping is halved (a plausible fit defect): the state space
    # flutters elsewhere while p-k, on the table, does not move.
    bad = dataclasses.replace(m.rfa, A1=0.5 * m.rfa.A1)
    bad_sweep, _ = _sweep_and_pk(m, bad)
    apart = abs(bad_sweep.flutter_speed - pk.flutter_speed) / pk.flutter_speed
    assert apart > checks.AGREEMENT
    with pytest.warns(ResultWarning, match=rf"{pk.flutter_speed:.1f} m/s \(.* apart"):
        checks.flutter_agreement(m.config, m.table, bad_sweep, pk, static)


def test_divergence_methods_that_disagree_are_reported(default_raw):
    cfg = _coarse(default_raw, sweep_le_deg=-25.0, sweep={"v_min": 2.0, "v_max": 400.0, "n": 100})
    m = build_aero_model(cfg)
    static = divergence_speed(m.modal, m.table.Q0, cfg.aero.air_density)
    sweep, pk = _sweep_and_pk(m)
    out = _quiet(checks.flutter_agreement, cfg, m.table, sweep, pk, static)
    assert out["divergence_difference"] < 1e-2
    with pytest.warns(ResultWarning, match="static divergence of K - q A0"):
        checks.flutter_agreement(cfg, m.table, sweep, pk, 1.1 * static)


def test_every_command_lists_its_warnings_and_strict_exits_non_zero(tmp_path, default_raw, capsys):
    path = coarse_aero_yaml(tmp_path / "narrow_k.yaml", default_raw, k_max=1.0)
    assert main(["aero", "--config", str(path), "--json", "-q"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert any("highest retained mode" in w for w in summary["warnings"])
    assert "tail-buffet: WARNING: aero: the highest retained mode" in captured.err
    assert main(["aero", "--config", str(path), "--json", "-q", "--strict"]) == EXIT_WARNINGS
    assert json.loads(capsys.readouterr().out)["warnings"] == summary["warnings"]
    # A clean result: an empty list, and --strict exits 0.
    assert main(["model", "--config", str(path), "--json", "-q", "--strict"]) == 0
    assert json.loads(capsys.readouterr().out)["warnings"] == []


def test_a_node_logs_the_warnings_of_the_models_it_loads():
    from tail_buffet_ros.nodes import runtime
    from tail_buffet_ros.quality import warn

    class Node:  # the logger of an rclpy node, recorded
        logged: list[str] = []

        def get_logger(self):
            return self

        def warning(self, message):
            self.logged.append(message)

    def load(x):
        warn(f"aero: fit {x} % above tolerance")
        return x

    node = Node()
    assert runtime.load_models(node, load, 7) == 7
    assert node.logged == node.model_warnings == ["aero: fit 7 % above tolerance"]


@pytest.mark.slow
def test_a_design_unstable_on_the_spillover_plant_is_a_warning(default_raw):
    from tail_buffet_ros.control_design.tail_design import spillover_check
    from tail_buffet_ros.control_design.controller import static_controller
    from tail_buffet_ros.control_design.tuning import Tuned

    cfg = _coarse(default_raw)
    n_patch, n_sensor = len(cfg.patches), len(cfg.sensors)

    def tuned(K):
        ctrl = static_controller("suboptimal", K)
        return Tuned(ctrl, None, 0.0)  # the statistics are not read by the check

    off = _quiet(spillover_check, cfg, tuned(np.zeros((n_patch, n_sensor))))
    assert off["evaluated"] and off["stable"]
    # Strong positive velocity feedback (V = +g y): negative damping on every mode it sees.
    with pytest.warns(ResultWarning, match=r"unstable on the sampled loop with 12 modes"):
        out = spillover_check(cfg, tuned(-1e6 * np.ones((n_patch, n_sensor))))
    assert out["stable"] is False
