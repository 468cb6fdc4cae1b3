"""Controller checks on the packaged default tail (slow, run in CI): what the design stage
guarantees, and the targets of the flagship issue: the robust discrete LQG keeps 6 dB / 45 deg
of margin (common-mode, simultaneous and loop-at-a-time disk margins at the plant input) and a
spectral radius <= 0.999 at every corner of the uncertainty set with 6 and 12 modes, with
>= 58 % rms reduction at A and >= 90 % of the first-mode PSD peak, 3 sigma of every patch
voltage <= 600 V on the sampled loop; without the requirements, the designs at the voltage
limit keep the ordering the sampled loop's optimality implies."""

from __future__ import annotations

import dataclasses
import json

import pytest

from tail_buffet_ros.cli.main import main
from tail_buffet_ros.control_design.tail_design import (
    control_problem,
    requirement_check,
    spillover_check,
    tuned_controller,
)
from tail_buffet_ros.config.tail import load_config
from tail_buffet_ros.quality import ResultWarning

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def designs():
    """The default tail's designs, held to its requirements."""
    cfg = load_config()
    problem = control_problem(cfg)
    return (
        cfg,
        problem,
        {n: tuned_controller(cfg, problem, n) for n in ("suboptimal", "sof", "dlqg", "rdlqg")},
    )


@pytest.fixture(scope="module")
def voltage_limited(designs):
    """The same designs at the voltage limit alone (requirements reported, not enforced)."""
    cfg, problem, _ = designs
    c = cfg.control
    free = dataclasses.replace(
        cfg,
        control=dataclasses.replace(
            c, requirements=dataclasses.replace(c.requirements, enforce=False)
        ),
    )
    names = ("suboptimal", "sof", "lqg", "dlqg", "lqr")
    return free, problem, {n: tuned_controller(free, problem, n) for n in names}


def test_voltage_limited_designs_meet_the_limit_and_order(voltage_limited):
    cfg, _, t = voltage_limited
    # Feasible: the tuner found designs within the limit (their 3 sigma <= the limit holds by
    # construction; test_simulated_default_loop measures it on a run).
    assert all(tuned.feasible for tuned in t.values())
    assert all(tuned.bound in ("voltage", "stability") for tuned in t.values())
    # The discrete LQR and LQG are optimal for the sampled loop the others are judged on too.
    assert t["lqr"].reduction >= t["dlqg"].reduction >= max(t["lqg"].reduction, t["sof"].reduction)
    assert t["sof"].reduction >= t["suboptimal"].reduction - 1e-3
    assert t["dlqg"].reduction >= 0.9 * t["lqr"].reduction and t["dlqg"].reduction >= 0.60
    assert t["dlqg"].shared_reduction < t["dlqg"].reduction  # the budgets' gain is reported
    assert t["suboptimal"].stats.stable and t["suboptimal"].reduction >= 0.20


def test_the_flagship_keeps_the_margins_and_clears_the_corners(designs):
    """The issue's targets on the default tail, each checked on its own figure."""
    cfg, problem, t = designs
    r = t["rdlqg"]
    assert cfg.control.controller == "rdlqg" and cfg.control.voltage_budgets == "per_patch"
    # (its 3 sigma voltages within the limit hold by construction: the simulated loop's are
    # measured by test_simulated_default_loop)
    assert r.feasible and r.reduction >= 0.58
    report = requirement_check(cfg, problem).report(r.controller)
    assert report["met"], report["failed"]
    assert report["gain_margin_db"] >= 6.0
    assert report["lower_gain_margin_db"] is None or report["lower_gain_margin_db"] <= -6.0
    disk = report["disk_margins"]
    assert disk["input_simultaneous"]["gain_db"] >= 6.0
    assert disk["input_simultaneous"]["phase_deg"] >= 36.8
    assert disk["input_loop_at_a_time"]["gain_db"] >= 6.0
    assert disk["input_loop_at_a_time"]["phase_deg"] >= 45.0
    # The margins hold with twice the modes too (the roll-off keeps the loop off them).
    spill = report["spillover_margins"]
    assert spill["n_modes"] == 12 and spill["gain_margin_db"] >= 6.0
    assert spill["disk_margins"]["input_simultaneous"]["gain_db"] >= 6.0
    modes = [x["n_modes"] for x in report["robust_stability"]]
    assert modes == [6, 12]
    assert all(x["worst_spectral_radius"] <= 0.999 for x in report["robust_stability"])


def test_the_flagship_beats_the_dlqg_held_to_the_same_requirements(designs):
    """Held to 6 dB by its weight alone the dlqg falls to about 40 %; the robust design keeps
    the requirements at about 60 %."""
    _, _, t = designs
    assert t["dlqg"].bound == "requirements"
    assert t["rdlqg"].reduction >= t["dlqg"].reduction + 0.15


def test_output_designs_stay_stable_on_the_spillover_plant(designs):
    cfg, _, t = designs
    for name in ("suboptimal", "sof", "dlqg", "rdlqg"):
        check = spillover_check(cfg, t[name])
        assert check["evaluated"] and check["stable"], name
        assert check["reduction_pct"] > 0.9 * 100 * t[name].reduction


def test_a_spillover_instability_is_said_loudly(voltage_limited):
    """The continuous LQG with its per-patch budgets spent to the voltage limit without the
    gain margin the tuner keeps (0.2 dB: near its stability edge), sampled with the one-sample
    delay, drives the modes it leaves out unstable on this tail's sampled loop (measured): the
    check must say so, not pass it. The tuned one (6 dB) passes it."""
    from tail_buffet_ros.control_design.tail_design import design_evaluation, design_sampling
    from tail_buffet_ros.control_design.budgets import spend_budgets

    cfg, problem, t = voltage_limited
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
    assert s["controller"] == "rdlqg" and s["first_mode_psd_peak_reduction_pct"] >= 90.0
    assert s["reduction_pct"] >= 57.0 and s["gain_margin_db"] >= 6.0
    assert s["disk_margins"]["input_simultaneous"]["gain_db"] >= 6.0
    assert s["rms_closed"] == pytest.approx(s["lyapunov_rms_closed"], rel=0.08)
    assert s["rms_open"] == pytest.approx(s["lyapunov_rms_open"], rel=0.08)
    assert s["delay_margin_s"] is None  # delay designed in (max |V| <= 600: clipped)
    # Tuned on this sampled loop (rate, delay, sensor noise): its 3 sigma voltages are within the
    # limit where it runs, up to the 30 s estimate's scatter.
    assert 3 * max(s["rms_voltage"]) <= 600.0 * 1.05
