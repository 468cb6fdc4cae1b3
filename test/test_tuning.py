"""Weight tuning: the voltage limit from simulated runs, per-patch budgets, designs judged on the
sampled loop, the tuned design's cache."""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.control_design.performance import close_loop, statistics
from tail_buffet_ros.control_design.synthesis import design
from tail_buffet_ros.control_design.tuning import tune
from tail_buffet_ros.control_design.discretize import noise_covariance, noise_factor
from tail_buffet_ros.simulation.integrate import simulate, white_noise
from tail_buffet_ros.control_design.sampled_loop import discretize_controller, discretize_plant

from conftest import coarse_aero_config
from control_helpers import rms_and_error


@pytest.fixture(scope="module")
def problem(coarse_problem):
    return coarse_problem


def test_tuning_meets_the_voltage_limit(problem):
    """The tuned LQR's voltages in a 500 s run of the continuous closed loop, not the tuner's
    Lyapunov figures: exact samples every 5 ms (x_k+1 = e^{A_cl dt} x_k + w_k, Van Loan's
    covariance, A_cl = A - B_u F written out here). Its 3 sigma stay within the limit and its
    rms per patch match the tuner's, both to four standard errors of the run's estimate
    (batch means, about 0.5 %); a voltage figure off by the noise intensity (a factor of 2
    in the Lyapunov or the white-noise scaling) fails."""
    p = problem.plant
    tuned = tune(p, "lqr", 600.0, np.geomspace(1e-13, 1e-6, 15), 1e-8, problem.rms_open)
    assert tuned.feasible
    assert 3 * tuned.stats.max_rms_V > 0.97 * 600.0  # pushed to the limit by the bisection
    gain = tuned.controller.Dc  # V = Dc x
    Phi, Qd = noise_covariance(p.A + p.B_u @ gain, p.B_w, 5e-3)
    L = noise_factor(Qd)
    xi = white_noise(6, 100_000, L.shape[1])
    x, V = np.zeros(len(Phi)), np.empty((len(xi), gain.shape[0]))
    for k in range(len(xi)):
        V[k] = gain @ x
        x = Phi @ x + L @ xi[k]
    rms_V, se = rms_and_error(V[1000:])
    assert np.all(3 * (rms_V - 4 * se) <= 600.0)
    assert np.all(np.abs(rms_V - tuned.stats.rms_V) <= 4 * se)
    heavier = [pt for pt in tuned.curve if pt.stable and 3 * pt.max_rms_V > 600.0]
    assert heavier and all(pt.reduction > tuned.reduction for pt in heavier)


def test_tuned_design_is_cached(default_raw, problem, monkeypatch):
    from tail_buffet_ros.control_design import tail_design

    cfg = coarse_aero_config(default_raw)
    first = tail_design.tuned_controller(cfg, problem, "sof")

    def no_tuning(*_, **__):
        raise AssertionError("the cached design was not reused")

    monkeypatch.setattr(tail_design, "tune_to", no_tuning)
    again = tail_design.tuned_controller(cfg, problem, "sof")
    np.testing.assert_array_equal(again.controller.K, first.controller.K)
    assert again.reduction == first.reduction and len(again.curve) == len(first.curve)
    assert again.stats.rms_A == first.stats.rms_A


def test_per_patch_budgets_reach_the_lqr_optimum_under_per_patch_limits(problem):
    """Least rms at A with 3 sigma of every patch voltage <= 600 V is a convex problem for full
    state feedback, and diag(R) are its multipliers: the budgets' design must beat the shared
    weight, spend every patch's budget (all constraints active) and not be beaten by other
    weightings put on the same voltage boundary (random directions, an independent search)."""
    from tail_buffet_ros.control_design.budgets import _voltage_boundary, spend_budgets

    p, rms_open = problem.plant, problem.rms_open
    shared = tune(p, "lqr", 600.0, np.geomspace(1e-12, 1e-8, 9), 1e-7, rms_open)
    budgets = spend_budgets(p, shared, 600.0, 1e-7, rms_open)
    assert budgets.shared_reduction == shared.reduction
    assert budgets.reduction > shared.reduction + 0.02
    np.testing.assert_allclose(3 * budgets.stats.rms_V, 600.0, rtol=0.01)
    rng = np.random.default_rng(3)
    for _ in range(3):
        scale = budgets.controller.r_scale * np.exp(rng.normal(0, 0.3, p.B_u.shape[1]))
        _, st, red = _voltage_boundary(p, "lqr", budgets.controller.rho, scale, 600.0, rms_open)
        assert red <= budgets.reduction + 1e-3  # (st within the limit: _voltage_boundary)


@pytest.mark.parametrize("name", ["sof", "dlqg"])
def test_designs_are_judged_on_the_sampled_loop_that_runs(problem, name):
    """Tuned at 250 Hz with the one-sample delay and the sensor noise: the voltage limit and the
    reduction hold in a long sample-by-sample run of that loop (the steppers of the nodes),
    an independent route to the discrete Lyapunov figures the tuning used."""
    from tail_buffet_ros.control_design.controller import Sampling
    from tail_buffet_ros.control_design.sampled_loop import SampledEvaluation

    p, dt, noise = problem.plant, 1 / 250, 1e-7
    evaluate = SampledEvaluation(dt, 1, noise)
    rms_open = evaluate(p, design(p, "off", 1.0)).rms_A
    assert rms_open == pytest.approx(problem.rms_open, rel=1e-6)  # sampling keeps the variance
    grid = np.geomspace(1e-12, 1e-9, 7)
    tuned = tune(
        p, name, 600.0, grid, noise, rms_open, evaluate=evaluate, sampling=Sampling(dt, 1)
    )
    assert tuned.feasible
    dp = discretize_plant(p, tuned.controller, dt, noise)
    dc = discretize_controller(tuned.controller, dt)
    run = simulate(dp, dc, white_noise(9, 60_000, dp.L.shape[1]), delay_samples=1)
    settled = slice(2500, None)
    (rms_A,), (se_A,) = rms_and_error(run.z_A[settled, None])
    rms_V, se_V = rms_and_error(run.V[settled])
    # Four standard errors of the 230 s run's estimates (batch means).
    assert np.all(3 * (rms_V - 4 * se_V) <= 600.0)  # the 3 sigma limit where it runs
    assert abs(rms_A - tuned.stats.rms_A) <= 4 * se_A
    assert np.all(np.abs(rms_V - tuned.stats.rms_V) <= 4 * se_V)
    if name == "sof":  # the continuous loop's figure for it differs from what runs at 250 Hz
        cont = statistics(close_loop(p, tuned.controller))
        assert abs(cont.max_rms_V / tuned.stats.max_rms_V - 1) > 0.01


@pytest.mark.parametrize("name", ["lqr", "lqg"])  # (sof's optimum depends on its start)
def test_few_designs_find_the_boundary_a_plain_search_finds(problem, name):
    """The tuner makes a dozen or so designs (it skips the weights far from the limit and finds
    the voltage boundary by regula falsi). A plain search, 16 weights over a factor of 30
    around its result and then 20 bisections next to the heaviest feasible one, each design
    judged in turn, finds no feasible design better than it by 0.1 % of its reduction, and
    the tuner's is within 0.1 % of that search's best: a root-finder that keeps only designs
    1 % under the limit, or one cut to a single step, fails (both tried)."""
    from tail_buffet_ros.metrics import reduction

    p, limit, noise = problem.plant, 600.0, 1e-8
    tuned = tune(p, name, limit, np.geomspace(1e-13, 1e-6, 22), noise, problem.rms_open)
    assert tuned.feasible and len(tuned.curve) <= 16

    def judged(rho):  # (feasible, reduction)
        try:
            ctrl = design(p, name, float(rho), sensor_noise=noise)
        except (ValueError, np.linalg.LinAlgError):
            return False, 0.0
        st = statistics(close_loop(p, ctrl))
        return st.stable and st.max_3sigma_V <= limit, reduction(problem.rms_open, st.rms_A)

    weights = np.geomspace(5 * tuned.controller.rho, tuned.controller.rho / 6, 16)
    best, lo, hi = 0.0, None, None
    for rho in weights:  # light to heavy
        ok, red = judged(rho)
        if ok and red > best:
            best, lo = red, rho
        elif lo is not None and hi is None:
            hi = rho
    assert lo is not None and hi is not None  # the boundary lies inside the weights
    for _ in range(20):
        mid = np.sqrt(lo * hi)
        ok, red = judged(mid)
        if ok and red >= best:
            best, lo = red, mid
        else:
            hi = mid
    assert abs(tuned.reduction - best) <= 1e-3 * best


def test_a_riccati_failure_at_a_heavy_weight_bounds_the_sweep(problem, monkeypatch):
    """slycot raises SlycotArithmeticError ("Hamiltonian has less than n stable eigenvalues")
    where a weight puts the Hamiltonian's eigenvalues at the imaginary axis; the sweep treats
    that weight as not designable, as it does an unstable one, instead of failing (a study
    point's redesign ended with that error). Made to fail below a weight here: the tuned
    design is the heaviest one above it, within the limit."""
    from slycot.exceptions import SlycotArithmeticError

    import tail_buffet_ros.control_design.tuning as tuning

    p, real = problem.plant, tuning.design
    free = tune(p, "lqr", 600.0, np.geomspace(1e-13, 1e-6, 15), 1e-8, problem.rms_open)
    floor = 3 * free.controller.rho  # heavier control than the free optimum: not designable

    def failing(plant, name, rho, **kw):
        if rho < floor:
            raise SlycotArithmeticError("The Hamiltonian has less than n stable eigenvalues", 2)
        return real(plant, name, rho, **kw)

    monkeypatch.setattr(tuning, "design", failing)
    tuned = tune(p, "lqr", 600.0, np.geomspace(1e-13, 1e-6, 15), 1e-8, problem.rms_open)
    assert tuned.feasible and floor <= tuned.controller.rho < 1.05 * floor
    assert 0 < tuned.reduction < free.reduction
