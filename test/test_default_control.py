"""Controller checks on the packaged default tail (slow, run in CI): what the design stage
guarantees, and the targets of the actuator-authority issue (design >= 60 % rms reduction at A
and >= 90 % of the first-mode PSD peak with 3 sigma of every patch voltage <= 600 V on the
sampled loop, stable on the spillover plant; the paper's controller stable)."""

from __future__ import annotations

import json

import pytest

from tail_buffet_ros.cli.main import main
from tail_buffet_ros.control_design.tail_design import (
    control_problem,
    spillover_check,
    tuned_controller,
)
from tail_buffet_ros.config.tail import load_config
from tail_buffet_ros.quality import ResultWarning

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def designs():
    cfg = load_config()
    problem = control_problem(cfg)
    return (
        cfg,
        problem,
        {
            n: tuned_controller(cfg, problem, n)
            for n in ("suboptimal", "sof", "lqg", "dlqg", "lqr")
        },
    )


def test_all_designs_meet_the_voltage_limit_and_order(designs):
    cfg, _, t = designs
    # Feasible: the tuner found designs within the limit (their 3 sigma <= the limit holds by
    # construction; test_simulated_default_loop measures it on a run).
    assert all(tuned.feasible for tuned in t.values())
    # The discrete LQR and LQG are optimal for the sampled loop the others are judged on too.
    assert t["lqr"].reduction >= t["dlqg"].reduction >= max(t["lqg"].reduction, t["sof"].reduction)
    assert t["sof"].reduction >= t["suboptimal"].reduction - 1e-3


def test_best_output_controller_within_10_percent_of_the_lqr_bound_and_at_60(designs):
    cfg, _, t = designs
    assert cfg.control.controller == "dlqg" and cfg.control.voltage_budgets == "per_patch"
    assert t["dlqg"].reduction >= 0.9 * t["lqr"].reduction
    assert t["dlqg"].reduction >= 0.60
    assert t["dlqg"].shared_reduction < t["dlqg"].reduction  # the budgets' gain is reported


def test_paper_controller_is_stable_with_20_percent(designs):
    _, _, t = designs
    assert t["suboptimal"].stats.stable and t["suboptimal"].reduction >= 0.20


def test_output_designs_stay_stable_on_the_spillover_plant(designs):
    cfg, _, t = designs
    for name in ("suboptimal", "sof", "dlqg"):
        check = spillover_check(cfg, t[name])
        assert check["evaluated"] and check["stable"], name
        assert check["reduction_pct"] > 0.9 * 100 * t[name].reduction


def test_a_spillover_instability_is_said_loudly(designs):
    """The continuous LQG with its per-patch budgets spent to the voltage limit without the
    gain margin the tuner keeps (0.2 dB: near its stability edge), sampled with the one-sample
    delay, drives the modes it leaves out unstable on this tail's sampled loop (measured): the
    check must say so, not pass it. The tuned one (6 dB) passes it."""
    from tail_buffet_ros.control_design.tail_design import design_evaluation, design_sampling
    from tail_buffet_ros.control_design.tuning import spend_budgets

    cfg, problem, t = designs
    c = cfg.control
    edge = spend_budgets(
        problem.plant,
        t["lqg"],
        c.voltage_limit,
        c.sensor_noise,
        t["lqg"].rms_open,
        hsv_tolerance=c.lqg_hsv_tolerance,
        evaluate=design_evaluation(cfg),
        sampling=design_sampling(cfg),
    )
    assert edge.stats.stable and edge.stats.max_3sigma_V <= c.voltage_limit
    with pytest.warns(ResultWarning, match="unstable on the sampled loop with 12 modes"):
        check = spillover_check(cfg, edge)
    assert check["evaluated"] and not check["stable"] and check["reduction_pct"] is None
    assert spillover_check(cfg, t["lqg"])["stable"]


def test_simulated_default_loop(capsys):
    assert main(["simulate", "--json", "--duration", "30"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["closed_loop_stable"] and s["sampled_loop_stable"] and s["spillover"]["stable"]
    assert s["controller"] == "dlqg" and s["first_mode_psd_peak_reduction_pct"] >= 90.0
    assert s["rms_closed"] == pytest.approx(s["lyapunov_rms_closed"], rel=0.08)
    assert s["rms_open"] == pytest.approx(s["lyapunov_rms_open"], rel=0.08)
    assert s["delay_margin_s"] is None  # delay designed in (max |V| <= 600: clipped)
    # Tuned on this sampled loop (rate, delay, sensor noise): its 3 sigma voltages are within the
    # limit where it runs, up to the 30 s estimate's scatter.
    assert 3 * max(s["rms_voltage"]) <= 600.0 * 1.05
