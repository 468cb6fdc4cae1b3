"""Controller designs: Riccati and Levine-Athans conditions, cost ordering, balanced truncation,
anti-windup, the discrete designs' optimality."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
import scipy.linalg

from tail_buffet_ros.control_design.performance import close_loop, statistics
from tail_buffet_ros.control_design.synthesis import (
    balanced_projection,
    design,
    lq_cost,
    lqr_gain,
    suboptimal_gain,
)
from tail_buffet_ros.control_design.controller import weights
from tail_buffet_ros.simulation.integrate import (
    ControllerStepper,
    PlantStepper,
    VoltageLimiter,
    white_noise,
)
from tail_buffet_ros.control_design.sampled_loop import discretize_controller, discretize_plant

from control_helpers import RHO


@pytest.fixture(scope="module")
def problem(coarse_problem):
    return coarse_problem


def test_riccati_residual_and_eq60_projection(problem):
    p = problem.plant
    F, P = lqr_gain(p, RHO)
    Q, R = weights(p, RHO)
    residual = p.A.T @ P + P @ p.A - P @ p.B_u @ np.linalg.solve(R, p.B_u.T @ P) + Q
    assert np.abs(residual).max() < 1e-8 * np.abs(Q).max()
    np.testing.assert_allclose(F, np.linalg.solve(R, p.B_u.T @ P), rtol=1e-8, atol=1e-12)  # Eq. 61
    # Eq. 60 projects F onto the outputs: K C is the least-squares fit of F (Frobenius), so no
    # perturbation of K fits it better (a missing (C C^T)^-1 or the wrong output rows would).
    K, C = suboptimal_gain(p, RHO), p.C_y
    misfit = np.linalg.norm(K @ C - F) ** 2
    rng = np.random.default_rng(1)
    for _ in range(3):
        dK = 1e-2 * np.abs(K).max() * rng.standard_normal(K.shape)
        for sign in (1, -1):
            assert np.linalg.norm((K + sign * dK) @ C - F) ** 2 > misfit


def test_levine_athans_stationary_and_cost_ordering(problem):
    p = problem.plant
    sub, sof = design(p, "suboptimal", RHO), design(p, "sof", RHO)
    J_sub, J_sof = lq_cost(p, sub.K, RHO), lq_cost(p, sof.K, RHO)
    J_lqr = lq_cost(p, lqr_gain(p, RHO)[0], RHO, C=np.eye(p.n_states))
    assert J_lqr <= J_sof <= J_sub
    # Gradient dJ/dK = 2 (R K C L C^T - B^T P L C^T) vanishes at the optimum.
    Q, R = weights(p, RHO)
    C = p.C_y
    Ac = p.A - p.B_u @ sof.K @ C
    P = scipy.linalg.solve_continuous_lyapunov(Ac.T, -(Q + C.T @ sof.K.T @ R @ sof.K @ C))
    L = scipy.linalg.solve_continuous_lyapunov(Ac, -p.B_w @ p.B_w.T)
    grad = 2 * (R @ sof.K @ C @ L @ C.T - p.B_u.T @ P @ L @ C.T)
    scale = 2 * np.abs(R @ sof.K @ C @ L @ C.T).max()
    assert np.abs(grad).max() < 1e-3 * scale


def test_lqg_between_open_loop_and_lqr(problem):
    """Cost ordering; and the Lyapunov statistics of close_loop against the H2 norms that
    python-control (slycot) computes from the plant and the LQR gain directly (unit-intensity
    white noise: rms = H2 norm), open and closed loop: a wrong interconnection or Lyapunov
    equation (transposed, B_w not padded) differs."""
    p = problem.plant
    designs = {name: design(p, name, RHO) for name in ("off", "lqg", "lqr")}
    rms = {name: statistics(close_loop(p, c)).rms_A for name, c in designs.items()}
    assert rms["lqr"] < rms["lqg"] < rms["off"]
    open_h2 = control.norm(control.ss(p.A, p.B_w, p.C_A, 0), 2)
    F = -designs["lqr"].Dc  # V = -F x
    lqr_h2 = control.norm(control.ss(p.A - p.B_u @ F, p.B_w, p.C_A, 0), 2)
    assert rms["off"] == pytest.approx(open_h2, rel=1e-8)
    assert rms["lqr"] == pytest.approx(lqr_h2, rel=1e-8)


def test_balanced_projection_is_slycots_balanced_truncation(problem):
    """The square-root projection (written out for the anti-windup input) against slycot's own
    balanced truncation (``control.balred``, AB09AD): the same reduced transfer function."""
    p = problem.plant
    full = design(p, "lqg", RHO)
    order = 12
    W, V = balanced_projection(full.Ac, full.Bc, full.Cc, order)
    np.testing.assert_allclose(W.T @ V, np.eye(order), atol=1e-9)
    Ar, Br, Cr = W.T @ full.Ac @ V, W.T @ full.Bc, full.Cc @ V
    ref = control.balred(control.ss(full.Ac, full.Bc, full.Cc, full.Dc), order, method="truncate")
    for w in (1.0, 60.0, 400.0, 3000.0):
        ours = Cr @ np.linalg.solve(1j * w * np.eye(order) - Ar, Br)
        theirs = ref.C @ np.linalg.solve(1j * w * np.eye(order) - ref.A, ref.B)
        assert np.abs(ours - theirs).max() <= 1e-6 * np.abs(theirs).max()


def test_anti_windup_keeps_the_estimate_independent_of_saturation(problem):
    """The LQG controller's state is the plant state estimate; fed the voltage actually applied
    (observer form), its error does not depend on the input (separation principle), so heavy
    clipping leaves it as it is unclipped, while without anti-windup it grows. A slow Kalman
    filter (sensor noise 1e-3) makes the estimator rely on its input model."""
    p = problem.plant
    ctrl = design(p, "lqg", RHO, sensor_noise=1e-3)
    dt = 1e-3
    dp, dc = discretize_plant(p, ctrl, dt), discretize_controller(ctrl, dt)
    xi = white_noise(3, 12000, dp.L.shape[1])

    def estimate_error(dctrl, limit):
        plant = PlantStepper(dp)
        stepper = ControllerStepper(dctrl, VoltageLimiter(limit, np.inf, dt))
        err, limited = np.empty(len(xi)), 0
        for k in range(len(xi)):
            y, _ = plant.outputs()
            err[k] = dp.C_A[0] @ (plant.x - stepper.xc)  # the estimate of z_A
            V, clipped = stepper.command(y)
            limited += clipped
            plant.advance(V, xi[k])
        return np.sqrt(np.mean(err[2000:] ** 2)), limited / len(xi)

    free, _ = estimate_error(dc, np.inf)
    with_aw, fraction = estimate_error(dc, 30.0)
    without, _ = estimate_error(dataclasses.replace(dc, Hd=np.zeros_like(dc.Hd)), 30.0)
    assert fraction > 0.9  # clipped nearly all the time
    assert with_aw == pytest.approx(free, rel=0.01)
    assert without > 1.08 * free


def test_lqg_balanced_truncation_keeps_the_performance(problem):
    p = problem.plant
    full = design(p, "lqg", RHO)
    reduced = design(p, "lqg", RHO, hsv_tolerance=1e-4)
    assert reduced.Ac.shape[0] < full.Ac.shape[0]
    s_full, s_red = (statistics(close_loop(p, c)) for c in (full, reduced))
    assert s_red.stable and s_red.rms_A == pytest.approx(s_full.rms_A, rel=5e-3)
    np.testing.assert_allclose(s_red.rms_V, s_full.rms_V, rtol=2e-2)


def _sampled_cost(evaluate, plant, ctrl, rho):
    """J = E[z_A^2] + rho E[|V|^2] of the sampled loop (the discrete LQ cost)."""
    st = evaluate(plant, ctrl)
    return st.rms_A**2 + rho * float(np.sum(st.rms_V**2)) if st.stable else np.inf


@pytest.mark.parametrize("name, delay", [("dlqg", 1), ("dlqg", 0), ("lqr", 1)])
def test_discrete_designs_are_optimal_for_their_sampled_loop(problem, name, delay):
    """The discrete LQG is the best linear controller of any order for the sampled loop with
    its delay and sensor noise (and the discrete LQR with the held voltage the best full-state
    one), so no perturbation of its matrices may lower the loop's LQ cost, computed by the
    discrete Lyapunov equation of the assembled loop (not by the Riccati equations of the
    design): a filter of the wrong timing (predictor for filter, the delay ignored) fails."""
    from tail_buffet_ros.control_design.controller import Sampling
    from tail_buffet_ros.control_design.sampled_loop import SampledEvaluation

    p, dt, noise, rho = problem.plant, 1 / 500, 1e-7, 3e-11
    evaluate = SampledEvaluation(dt, delay, noise)
    ctrl = design(p, name, rho, noise, sampling=Sampling(dt, delay))
    assert ctrl.dt == dt
    J0 = _sampled_cost(evaluate, p, ctrl, rho)
    assert np.isfinite(J0)
    rng = np.random.default_rng(2)
    for _ in range(4):
        step = {
            f: 1e-3 * rng.standard_normal(getattr(ctrl, f).shape) * np.abs(getattr(ctrl, f)).max()
            for f in ("Ac", "Bc", "Cc", "Dc")
        }
        for sign in (1, -1):
            moved = dataclasses.replace(
                ctrl, **{f: getattr(ctrl, f) + sign * d for f, d in step.items()}
            )
            assert _sampled_cost(evaluate, p, moved, rho) >= J0 * (1 - 1e-9)
    # And it beats the continuous designs run on the same loop.
    for other in ("lqg", "sof") if name == "dlqg" else ("lqr",):
        assert J0 < _sampled_cost(evaluate, p, design(p, other, rho, noise), rho)


def test_covariance_from_one_schur_form_matches_scipy_and_refuses_unstable():
    """The Lyapunov solve that shares its Schur form with the stability test, against scipy's
    own solver (its residual too), and None for a matrix with one eigenvalue at +1e-3."""
    from tail_buffet_ros.control_design.synthesis import _stable_covariance

    rng = np.random.default_rng(4)
    n = 30
    V = rng.normal(size=(n, n))
    pairs = [np.array([[-s, w], [-w, -s]]) for s, w in zip(rng.uniform(0.05, 5, 8), [40] * 8)]
    D = scipy.linalg.block_diag(*pairs, np.diag(-rng.uniform(0.1, 50.0, n - 16)))
    A = V @ D @ np.linalg.inv(V)  # 8 lightly damped pairs (2x2 Schur blocks), 14 real poles
    B = rng.normal(size=(n, 3))
    Q = B @ B.T
    assert np.all(np.linalg.eigvals(A).real < 0)
    X = _stable_covariance(A, Q)
    ref = scipy.linalg.solve_continuous_lyapunov(A, -Q)
    np.testing.assert_allclose(X, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
    assert np.abs(A @ X + X @ A.T + Q).max() <= 1e-8 * np.abs(Q).max()
    unstable = A + (1e-3 - np.max(np.linalg.eigvals(A).real)) * np.eye(n)
    assert _stable_covariance(unstable, Q) is None


def test_a_filter_solved_once_per_plant_is_that_plants(problem):
    """The Kalman gain is kept per plant (it has no rho in it): a plant that shares the first
    one's A but has other sensors gets its own filter, equal to one designed from scratch."""
    from tail_buffet_ros.control_design import controller

    p = problem.plant
    fewer = dataclasses.replace(p, C_y=p.C_y[:2].copy())
    first = design(p, "lqg", RHO, sensor_noise=1e-7)
    other = design(fewer, "lqg", RHO, sensor_noise=1e-7)
    controller._FILTER_GAINS.clear()
    fresh = design(fewer, "lqg", RHO, sensor_noise=1e-7)
    np.testing.assert_array_equal(other.Bc, fresh.Bc)
    assert first.Bc.shape[1] == p.C_y.shape[0] and other.Bc.shape[1] == 2
