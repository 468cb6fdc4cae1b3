"""The sampled loop: the simulation against its own recursion and Lyapunov, saturation, the
windowed integrator, noise draws, the slew limiter, sensor noise."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tail_buffet_ros.control_design.synthesis import design
from tail_buffet_ros.control_design.controller import static_controller
from tail_buffet_ros.simulation.integrate import (
    ControllerStepper,
    FinNoise,
    SwitchingController,
    VoltageLimiter,
    simulate,
    white_noise,
)
from tail_buffet_ros.control_design.sampled_loop import (
    DiscreteController,
    discrete_loop,
    discretize_controller,
    discretize_plant,
    loop_statistics,
)

from control_helpers import RHO, first_order_plant


@pytest.fixture(scope="module")
def problem(coarse_problem):
    return coarse_problem


def test_simulation_is_the_sampled_loop_and_approaches_lyapunov(problem):
    p = problem.plant
    ctrl = design(p, "sof", RHO)
    dt = 1e-3
    dp, dc = discretize_plant(p, ctrl, dt), discretize_controller(ctrl, dt)
    loop = discrete_loop(dp, dc, 1)
    xi = white_noise(7, 2000, dp.L.shape[1])
    res = simulate(dp, dc, xi, delay_samples=1)
    s = np.zeros(loop.Phi.shape[0])
    z = []
    for k in range(len(xi)):  # the same loop, written as one recursion
        z.append((loop.C_A @ s)[0])
        s = loop.Phi @ s + loop.L @ xi[k]
    np.testing.assert_allclose(res.z_A, z, rtol=1e-9, atol=1e-12 * np.abs(z).max())
    exact = loop_statistics(loop)
    stable, rms_exact = exact.stable, exact.rms_A
    long = simulate(dp, dc, white_noise(8, 150_000, dp.L.shape[1]), delay_samples=1)
    assert stable and np.sqrt(np.mean(long.z_A[5000:] ** 2)) == pytest.approx(rms_exact, rel=0.05)


def test_saturation_clips_every_applied_voltage(problem):
    """The applied voltages are the commands -K y_k recomputed here from the recorded
    measurements, clipped at the limit, and the plant ran on them: replaying
    x_k+1 = Phi x_k + Gamma V_k + L xi_k reproduces z_A. Catches a limit missed on some sample
    or channel, applied to the record but not to the plant, or to another sample's command."""
    p = problem.plant
    ctrl = design(p, "sof", 1e-12)
    dp, dc = discretize_plant(p, ctrl, 1e-3), discretize_controller(ctrl, 1e-3)
    xi = white_noise(1, 3000, dp.L.shape[1])
    res = simulate(dp, dc, xi, voltage_limit=50.0)
    command = res.y @ (-ctrl.K).T
    np.testing.assert_allclose(res.V, np.clip(command, -50.0, 50.0), rtol=0, atol=1e-9)
    assert res.saturated_samples == np.sum(np.any(np.abs(command) > 50.0, axis=1)) > 100
    x, z_A = np.zeros(len(dp.Phi)), np.empty(len(xi))
    for k in range(len(xi)):
        z_A[k] = dp.C_A[0] @ x
        x = dp.Phi @ x + dp.Gamma @ res.V[k] + dp.L @ xi[k]
    np.testing.assert_allclose(res.z_A, z_A, rtol=0, atol=1e-9 * np.abs(z_A).max())
    with pytest.raises(ValueError, match="delay_samples = 2; allowed: 0 or 1"):
        simulate(dp, dc, white_noise(1, 10, dp.L.shape[1]), delay_samples=2)


@pytest.mark.parametrize(
    "name, rho, noise, delay, limit, slew, superposable",
    [
        ("sof", 1e-11, 1e-7, 0, 40.0, np.inf, True),
        ("lqg", 1e-10, 1e-7, 1, 150.0, np.inf, True),  # 3e-11: unstable with the delay
        ("lqg", 3e-11, 1e-7, 0, 150.0, 3e4, True),  # slew: at most 30 V per sample
        ("sof", 1e-11, 1e-7, 1, np.inf, 2e4, True),
        # linear loop unstable at 1 kHz with the delay: stepwise
        ("lqg", 1e-11, 1e-8, 1, 40.0, np.inf, False),
    ],
)
def test_windowed_integrator_equals_the_reference_loop(
    problem, name, rho, noise, delay, limit, slew, superposable
):
    from tail_buffet_ros.simulation.windowed import WindowedLoop

    p = problem.plant
    ctrl = design(p, name, rho, sensor_noise=noise)
    dp, dc = discretize_plant(p, ctrl, 1e-3), discretize_controller(ctrl, 1e-3)
    xi = white_noise(5, 5000, dp.L.shape[1])  # not a multiple of the window: padding
    ref = simulate(dp, dc, xi, voltage_limit=limit, delay_samples=delay, slew_rate=slew)
    windowed = WindowedLoop(discrete_loop(dp, dc, delay), block=16)
    fast = windowed.run(xi, limit, slew)
    assert windowed.superposable == superposable
    assert fast.saturated_samples == ref.saturated_samples
    assert ref.saturated_samples > 50
    np.testing.assert_allclose(fast.z_A, ref.z_A, rtol=0, atol=1e-9 * np.abs(ref.z_A).max())
    np.testing.assert_allclose(fast.V, ref.V, rtol=0, atol=1e-9 * max(np.abs(ref.V).max(), 1.0))


def test_per_sample_noise_draws_equal_the_block_draw():
    """The plant node draws xi_k one sample at a time; the offline run draws the block at once."""
    from tail_buffet_ros.simulation.integrate import white_noise

    block = white_noise(11, 200, 13)
    rng = np.random.default_rng(11)
    np.testing.assert_array_equal(block, np.array([rng.standard_normal(13) for _ in range(200)]))


def test_voltage_limiter_ramps_at_the_slew_rate_and_never_passes_nan():
    """A step to 1000 V through a 600 V, 1e5 V/s limiter at 1 kHz: 100 V per sample up to the
    rating; a NaN command (a diverged controller) heads for 0 V at the same rate."""
    limiter = VoltageLimiter(600.0, 1e5, 1e-3)
    out = [float(limiter.apply(np.array([1000.0]))[0]) for _ in range(8)]
    assert out == pytest.approx([100, 200, 300, 400, 500, 600, 600, 600])
    assert float(limiter.apply(np.array([np.nan]))[0]) == pytest.approx(500.0)
    assert VoltageLimiter(600.0).apply(np.array([np.nan, -np.inf]))[0] == 0.0
    with pytest.raises(ValueError, match="needs the sample period"):
        VoltageLimiter(600.0, 1e5)


def test_sensor_noise_in_the_sampled_loop_is_the_scalar_analytic_one():
    """x' = -a x + u + w sampled at dt with u_k = -k y_k, y_k = x_k + v_k, v_k ~ N(0, R / dt):
    x_k+1 = (phi - gamma k) x_k - gamma k v_k + l eta_k, whose stationary variances are written
    out by hand (phi = e^{-a dt}, gamma = (1 - phi) / a, l^2 = (1 - phi^2) / (2 a)). The sampled
    loop (noise register in the plant, the Lyapunov equation) must give the same; a noise per
    sample of R dt, or the noise fed to the plant instead of the measurement, would not."""
    from tail_buffet_ros.control_design.sampled_loop import SampledEvaluation

    a, k, R, dt = 3.0, 4.0, 2e-3, 0.01
    plant, ctrl = first_order_plant(a), static_controller("k", np.array([[k]]))
    phi = np.exp(-a * dt)
    gamma, l2, s2 = (1 - phi) / a, (1 - phi**2) / (2 * a), R / dt
    var_x = (l2 + (gamma * k) ** 2 * s2) / (1 - (phi - gamma * k) ** 2)
    var_u = k**2 * (var_x + s2)
    st = SampledEvaluation(dt, 0, R)(plant, ctrl)
    assert st.stable
    assert st.rms_A == pytest.approx(np.sqrt(var_x), rel=1e-9)
    assert st.rms_V[0] == pytest.approx(np.sqrt(var_u), rel=1e-9)
    # The same through the steppers the plant node runs, sample by sample (a long run).
    dp = discretize_plant(plant, ctrl, dt, R)
    res = simulate(dp, discretize_controller(ctrl, dt), white_noise(4, 200_000, dp.L.shape[1]))
    assert np.std(res.V[1000:, 0]) == pytest.approx(np.sqrt(var_u), rel=0.02)
    assert np.std(res.y[1000:, 0] - res.z_A[1000:]) == pytest.approx(np.sqrt(s2), rel=0.02)


def _static(D: np.ndarray) -> DiscreteController:
    """A static output feedback V = D y as a sampled controller (no state)."""
    return DiscreteController(
        Ad=np.zeros((0, 0)),
        Bd=np.zeros((0, D.shape[1])),
        Cd=np.zeros((D.shape[0], 0)),
        Dd=D,
        Hd=np.zeros((0, D.shape[0])),
    )


def test_switch_crossfades_linearly_between_two_static_gains():
    """V_k = ((1 - j/(R+1)) D1 + j/(R+1) D2) y_k on the j-th sample after the switch, D2 y_k
    from the R-th on: the blend written out for two gains."""
    rng = np.random.default_rng(3)
    D1, D2 = rng.standard_normal((2, 3)), rng.standard_normal((2, 3))
    ramp = 4
    loop = SwitchingController(_static(D1), VoltageLimiter(), ramp)
    ys = rng.standard_normal((12, 3))
    out = []
    for k, y in enumerate(ys):
        if k == 3:
            loop.switch(_static(D2))
        out.append(loop.command(y)[0])
    for k, (y, V) in enumerate(zip(ys, out)):
        j = min(max(k - 2, 0), ramp + 1)  # the 1st sample after the switch is k = 3
        a = 0.0 if k < 3 else min(j / (ramp + 1), 1.0)
        np.testing.assert_allclose(V, ((1 - a) * D1 + a * D2) @ y, rtol=1e-13, atol=1e-13)
    assert not loop.switching


def test_instant_switch_is_the_new_controller_from_rest(problem):
    """ramp 0: from the switch on, the commands of a fresh stepper of the new controller (a
    dynamic one: its state from rest)."""
    p = problem.plant
    dt = 1e-3
    old = discretize_controller(design(p, "sof", RHO), dt)
    new = discretize_controller(design(p, "lqg", RHO), dt)
    assert new.Ad.shape[0] > 0
    ys = np.random.default_rng(5).standard_normal((40, old.Dd.shape[1]))
    loop = SwitchingController(old, VoltageLimiter(), 0)
    for y in ys[:10]:
        loop.command(y)
    loop.switch(new)
    fresh = ControllerStepper(new)
    for y in ys[10:]:
        np.testing.assert_allclose(loop.command(y)[0], fresh.command(y)[0], rtol=1e-12)


def test_the_rating_holds_across_a_switch():
    """One limiter for the stream: a switch from a gain at the voltage limit to its opposite
    slews at the rate limit (a second limiter for the new controller would jump)."""
    D = np.full((1, 1), 1000.0)
    limiter = VoltageLimiter(100.0, 2000.0, 1e-3)  # 2 V per sample
    loop = SwitchingController(_static(D), limiter, 0)
    y = np.ones(1)
    V = [loop.command(y)[0][0] for _ in range(60)]
    loop.switch(_static(-D))
    V += [loop.command(y)[0][0] for _ in range(120)]
    steps = np.abs(np.diff(V))
    assert max(np.abs(V)) <= 100.0 and steps.max() <= 2.0 + 1e-12
    assert V[-1] == -100.0  # got there, at the slew rate


def _fin_responses(problem, coherence: float, n: int, dt: float = 2e-3):
    """Open-loop z_A of two identical fins driven by FinNoise streams of one run."""
    p = problem.plant
    off = design(p, "off", 1.0)
    dp = discretize_plant(p, off, dt, sensor_noise=1e-6)
    dc = discretize_controller(off, dt)
    assert dp.n_sensor_noise > 0  # the fins' own sensor noise is part of xi
    fins = [FinNoise(11, 12 + i, dp.L.shape[1], dp.n_sensor_noise, coherence) for i in (0, 1)]
    xi = [np.array([f.draw().copy() for _ in range(n)]) for f in fins]
    return dp, xi, [simulate(dp, dc, x).z_A for x in xi]


@pytest.mark.parametrize("coherence", [0.0, 0.25, 1.0])
def test_twin_fins_buffet_coherence_is_the_configured_one(problem, coherence):
    """Two identical fins whose buffet noises are correlated by rho = sqrt(c): their open-loop
    responses have correlation coefficient rho and, by an independent route, magnitude-squared
    coherence c across the band of the first modes (scipy.signal.coherence); the sensor noise
    stays each fin's own."""
    import scipy.signal

    n, dt = 40_000, 2e-3
    dp, xi, (za, zb) = _fin_responses(problem, coherence, n, dt)
    nb = dp.L.shape[1] - dp.n_sensor_noise
    assert not np.any(xi[0][:, nb:] == xi[1][:, nb:])  # own sensor noise, whatever c
    if coherence == 1.0:
        np.testing.assert_array_equal(xi[0][:, :nb], xi[1][:, :nb])
    settled = slice(1000, None)
    a, b = za[settled], zb[settled]
    r, rho = np.corrcoef(a, b)[0, 1], np.sqrt(coherence)
    # Bartlett: for two identical filters of white noises correlated by rho, the sample
    # correlation's variance is (1 - rho^2)^2 sum_k rho_x(k)^2 / N (a lightly damped response
    # has few independent samples).
    x = (a - a.mean()) / a.std()
    acf = np.fft.irfft(np.abs(np.fft.rfft(x, 2 * x.size)) ** 2)[: x.size // 10] / x.size
    sigma = (1 - rho**2) * np.sqrt((2 * np.sum(acf[1:] ** 2) + acf[0] ** 2) / x.size)
    assert abs(r - rho) <= 4 * sigma + 1e-12, (r, rho, sigma)
    f, coh = scipy.signal.coherence(za[settled], zb[settled], fs=1 / dt, nperseg=2048)
    _, g = scipy.signal.welch(za[settled], fs=1 / dt, nperseg=2048)
    band = g > 0.01 * g.max()  # where the response has its energy
    assert np.median(coh[band]) == pytest.approx(coherence, abs=0.08)


@pytest.mark.parametrize("a, bk", [(0.9, 0.3), (0.5, 0.05), (-0.2, 0.4)])
def test_gain_margin_is_the_jury_boundary_of_a_scalar_loop(a, bk):
    """x+ = a x + g b u, u = -k x: without delay the loop pole a - g b k leaves the unit circle
    at g = (1 + a) / (b k); with one sample of delay the characteristic polynomial is
    z^2 - a z + g b k, whose Jury conditions (1 - a + g b k > 0, 1 + a + g b k > 0 hold for
    |a| < 1, g > 0) leave g b k < 1: g = 1 / (b k)."""
    from tail_buffet_ros.control_design.sampled_loop import DiscretePlant
    from tail_buffet_ros.control_design.margins import gain_margin

    plant = DiscretePlant(
        Phi=np.array([[a]]),
        Gamma=np.array([[bk]]),
        L=np.zeros((1, 1)),
        C_meas=np.eye(1),
        C_A=np.eye(1),
        dt=1e-3,
    )
    gain = DiscreteController(
        Ad=np.zeros((0, 0)), Bd=np.zeros((0, 1)), Cd=np.zeros((1, 0)), Dd=-np.eye(1),
        Hd=np.zeros((0, 1)),
    )  # fmt: skip
    assert gain_margin(plant, gain, 0) == pytest.approx((1 + a) / bk, rel=1e-6)
    assert gain_margin(plant, gain, 1) == pytest.approx(1 / bk, rel=1e-6)
    unstable = dataclasses.replace(plant, Phi=np.array([[1.5]]))
    assert np.isnan(gain_margin(unstable, gain, 1))  # unstable as it is: no margin
