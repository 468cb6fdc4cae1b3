"""The reported figures (metrics): the first-mode PSD peak reduction against closed forms, and
the model's (exact PSD) against the measured one (Welch of a simulated record)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
import pytest

from tail_buffet_ros.analysis.replay import NPERSEG, welch_segments
from tail_buffet_ros.control_design.synthesis import design
from tail_buffet_ros.metrics import first_mode_band, peak_reduction_pct
from tail_buffet_ros.simulation.integrate import simulate, white_noise
from tail_buffet_ros.control_design.sampled_loop import (
    discrete_loop,
    discretize_controller,
    discretize_plant,
    displacement_psd,
)


def _oscillator_psd(f, f0, zeta, gain=1.0):
    """|H(i w)|^2 of x'' + 2 zeta w0 x' + w0^2 x = gain u."""
    w, w0 = 2 * np.pi * f, 2 * np.pi * f0
    return gain**2 / ((w0**2 - w**2) ** 2 + (2 * zeta * w0 * w) ** 2)


def test_peak_reduction_of_two_oscillators_is_the_closed_form():
    """Open: zeta 0.02, closed: zeta 0.2 (its peak moved to f0 sqrt(1 - 2 zeta^2), still in the
    band), each with a twice higher second peak at 3 f0 outside the band (0.1 % of the closed
    peak at f0). The peak of |H|^2 is
    1 / (4 zeta^2 (1 - zeta^2) w0^4), so closed/open = z1^2 (1 - z1^2) / (z2^2 (1 - z2^2)).
    Fails for a band that takes in the second mode, one that misses the moved peak, or a
    ratio inverted or in the wrong unit."""
    f0, z1, z2 = 8.0, 0.02, 0.2
    f = np.linspace(0.1, 30.0, 300_001)
    second = _oscillator_psd(f, 3 * f0, 0.001, gain=np.sqrt(0.405))
    g_open, g_closed = _oscillator_psd(f, f0, z1) + second, _oscillator_psd(f, f0, z2) + second
    expected = 100 * (1 - z1**2 * (1 - z1**2) / (z2**2 * (1 - z2**2)))
    assert second.max() > g_open.max() / 2  # it would win outside the band
    assert peak_reduction_pct(f, g_open, g_closed, f0) == pytest.approx(expected, abs=0.01)
    band = first_mode_band(f0)
    assert band[0] == pytest.approx(0.7 * f0) and band[-1] == pytest.approx(1.3 * f0)


@pytest.fixture(scope="module")
def problem(coarse_problem):
    return coarse_problem


def test_model_and_measured_peak_reductions_agree(problem):
    """``simulate`` reports the exact PSD's peak reduction, ``analyze`` Welch's of a record: the
    same figure by two routes (a band, a scale or a segment mismatch between them fails).
    Welch's level in one bin has a relative spread sigma = 1 / sqrt(segments) (measured here:
    0.10 for 97 segments of 4096), and a maximum over the band's bins is biased up on a flat
    peak: the measured closed/open ratio lies within (1 - sigma)/(1 + 3 sigma) and
    (1 + 3 sigma)/(1 - 3 sigma) of the model's (3 sigma each way, the closed maximum not
    below one sigma under)."""
    p = problem.plant
    dt, n, settle = 1e-3, 200_000, 5000
    f1 = p.freq_hz[0]
    band = first_mode_band(f1)
    psd, z = {}, {}
    for label, rho in (("open", None), ("closed", 3e-11)):
        ctrl = design(p, "off", 1.0) if rho is None else design(p, "sof", rho)
        dp, dc = discretize_plant(p, ctrl, dt), discretize_controller(ctrl, dt)
        psd[label] = displacement_psd(discrete_loop(dp, dc, 1), band, dt)
        z[label] = simulate(dp, dc, white_noise(11, n, dp.L.shape[1]), delay_samples=1).z_A
    model = peak_reduction_pct(band, psd["open"], psd["closed"], f1)
    segments = (n - settle) // NPERSEG
    sigma = 1 / np.sqrt(segments)
    ratio = 1 - model / 100
    lo = 100 * (1 - ratio * (1 + 3 * sigma) / (1 - 3 * sigma))
    hi = 100 * (1 - ratio * (1 - sigma) / (1 + 3 * sigma))
    measured = peak_reduction_pct(
        *welch_segments(z["open"][settle:], z["closed"][settle:], 1 / dt), f1
    )
    assert 50.0 < model < 99.0  # a controller that does something, not everything
    assert lo < measured < hi, (model, measured, lo, hi)


def _solved_psd(Phi, L, C, freq_hz, dt):
    """dt |C (z I - Phi)^-1 L|^2 by a solve per frequency (the reference)."""
    out = []
    for f in freq_hz:
        h = C @ np.linalg.solve(np.exp(2j * np.pi * f * dt) * np.eye(len(Phi)) - Phi, L)
        out.append(dt * np.sum(np.abs(h) ** 2))
    return np.array(out)


@pytest.mark.parametrize("defective", [False, True])
def test_displacement_psd_equals_a_solve_per_frequency(defective):
    """The PSD from one Schur form against a solve per frequency: on a lightly damped,
    non-normal loop, and on a nearly defective one (a Jordan block split by 1e-20, where a
    modal form would be 2e-7 off: cond(V) 1e10)."""
    from tail_buffet_ros.control_design.sampled_loop import DiscreteLoop

    rng = np.random.default_rng(3)
    dt, n = 1e-3, 40
    poles = np.exp(dt * (-2.0 + 1j * 2 * np.pi * rng.uniform(5, 60, n // 2)))
    blocks = [np.array([[p.real, p.imag], [-p.imag, p.real]]) for p in poles]
    T = np.eye(n) + 0.3 * rng.normal(size=(n, n))  # non-normal, well conditioned
    Phi = T @ scipy.linalg.block_diag(*blocks) @ np.linalg.inv(T)
    if defective:
        Phi[:2, :2] = [[0.99, 1.0], [1e-20, 0.99]]
        Phi[:2, 2:] = Phi[2:, :2] = 0.0
    L, C = rng.normal(size=(n, 3)), rng.normal(size=(1, n))
    loop = DiscreteLoop(Phi=Phi, L=L, C_A=C, C_V=C, G=L, dt=dt)
    f = np.linspace(1.0, 80.0, 300)
    np.testing.assert_allclose(
        displacement_psd(loop, f, dt), _solved_psd(Phi, L, C, f, dt), rtol=1e-7
    )
