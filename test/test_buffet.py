"""Buffet loads: POD, colorizing filters, measured-file format, and sampled statistics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from tail_buffet_ros.io import cache
from tail_buffet_ros.buffet.model import build_buffet_model, target_spectrum
from tail_buffet_ros.buffet.pod import pod, tracked_eigenpairs
from tail_buffet_ros.buffet.spectra import CrossSpectrum
from tail_buffet_ros.exceptions import DataFileError
from tail_buffet_ros.config.tail import load_config
from tail_buffet_ros.buffet.psd_file import read_cross_spectrum, write_cross_spectrum
from tail_buffet_ros.control_design.discretize import noise_covariance, noise_factor, zoh


@pytest.fixture(scope="module")
def config():
    return load_config()


@pytest.fixture(scope="module")
def model(config):
    return build_buffet_model(config)


def _with_buffet(config, **changes):
    return dataclasses.replace(config, buffet=dataclasses.replace(config.buffet, **changes))


def _state_space_spectrum(filters, omega: np.ndarray) -> np.ndarray:
    """C (i w I - A)^-1 B B^T (i w I - A)^-* C^T of the realisation the plant uses (Eq. 48),
    not of the filters' polynomials."""
    A, B, C = filters.scaled()
    n = A.shape[0]
    H = np.array([C @ np.linalg.solve(1j * w * np.eye(n) - A, B) for w in omega])
    return H @ np.conj(np.swapaxes(H, 1, 2))


def _stationarity_error(filters) -> float:
    """Largest relative difference, over the key points, between the realisation's stationary
    variance (Lyapunov equation of A_w) and the integral of its PSD, (1/pi) int_0^inf S_ii dw
    (trapezoid on a log grid 1e-2..1e3 times the band, the S ~ w^-2 tail added). The two agree
    only for a stable A_w: with mirrored (unstable) poles the PSD is the same and the Lyapunov
    solution is not the covariance."""
    A, B, C = filters.scaled()
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    var_lyap = np.einsum("ij,jk,ik->i", C, P, C)
    w0 = np.abs(np.concatenate([np.roots(a) for a in filters.denominators]))
    w = np.concatenate([[0.0], np.geomspace(1e-2 * w0.min(), 1e3 * w0.max(), 8000)])
    S = np.sum(np.abs(filters.frequency_response(w)) ** 2, axis=2)
    var_psd = (np.trapezoid(S, w, axis=0) + S[-1] * w[-1]) / np.pi
    return float(np.max(np.abs(var_psd / var_lyap - 1)))


def test_default_filters_match_target_within_5_percent(config, model):
    """The realised state space (not the polynomials the error was computed from) reproduces
    the target within 5 % and is the error reported; its loads are stationary; the POD modes
    kept hold the configured energy of S_FF, by projecting S_FF on them, and are the fewest
    that do (a wrong ordering, vectors that are not eigenvectors or one mode too many fail)."""
    s = model.spectrum
    S_ss = _state_space_spectrum(model.filters, s.omega)
    error = np.sqrt(np.sum(np.abs(S_ss - s.S) ** 2) / np.sum(np.abs(s.S) ** 2))
    assert error < 0.05 and error == pytest.approx(model.psd_rel_error, rel=1e-6)
    assert _stationarity_error(model.filters) < 1e-4
    V = model.modes.vectors
    captured = np.einsum("kim,kij,kjm->km", V.conj(), s.S, V).real
    share = np.trapezoid(captured, s.omega, axis=0) / np.trapezoid(
        np.einsum("kii->k", s.S).real, s.omega
    )
    target = config.buffet.energy_fraction
    assert share.sum() >= target > share.sum() - share.min()


def test_second_spectrum_shape_within_5_percent(config):
    """A non-rational von Karman-type spectrum (-5/3 decay), fitted with order-6 filters."""
    syn = dataclasses.replace(config.buffet.synthetic, shape="vonkarman")
    with cache.disabled():
        m = build_buffet_model(_with_buffet(config, synthetic=syn, filter_order=6))
    assert m.psd_rel_error < 0.05 and _stationarity_error(m.filters) < 1e-4


def test_target_is_hermitian_nonnegative_and_has_the_configured_rms(config):
    s = target_spectrum(config)
    np.testing.assert_allclose(s.S, np.conj(np.swapaxes(s.S, 1, 2)), atol=0)
    assert np.linalg.eigvalsh(s.S).min() > -1e-12 * np.abs(s.S).max()
    # Variance of the pressure at a key point, (1/pi) int_0^inf S_p d omega (two-sided), from the
    # band and the analytic tails of the band-pass shape: the band holds most of it.
    syn, q = config.buffet.synthetic, config.aero.dynamic_pressure
    var_band = np.trapezoid(s.S[:, 0, 0].real / s.areas[0] ** 2, s.omega) / np.pi
    assert 0.8 * (syn.cp_rms * q) ** 2 < var_band <= (syn.cp_rms * q) ** 2


def test_pod_captures_a_fully_coherent_field_in_one_mode():
    omega = np.linspace(1.0, 100.0, 64)
    v = np.array([1.0, 2.0, -1.0, 0.5j]) / np.sqrt(6.25)
    S = (1.0 / (1 + (omega / 30) ** 2))[:, None, None] * np.outer(v, v.conj())[None]
    modes = pod(CrossSpectrum(omega=omega, S=S, points=np.zeros((4, 3))), 0.99)
    assert modes.n_modes == 1 and modes.retained_energy == pytest.approx(1.0)


def test_tracking_follows_modes_through_an_eigenvalue_crossing():
    omega = np.linspace(1.0, 10.0, 50)
    v1, v2 = np.array([1.0, 1.0, 0.0]) / np.sqrt(2), np.array([1.0, -1.0, 0.0]) / np.sqrt(2)
    l1, l2 = 10.0 - omega, omega  # cross at omega = 5
    S = (
        l1[:, None, None] * np.outer(v1, v1)[None]
        + l2[:, None, None] * np.outer(v2, v2)[None]
        + 1e-3 * np.diag([0, 0, 1.0])[None]
    )
    lam, vec = tracked_eigenpairs(S)
    np.testing.assert_allclose(lam[:, 0], l1, atol=1e-9)  # mode 0 stays v1 throughout
    assert np.all(np.abs(vec[:, :, 0] @ v1) > 1 - 1e-9)
    overlap = np.abs(np.einsum("kim,kim->km", vec[:-1].conj(), vec[1:]))
    assert np.all(overlap[:, :2] > 1 - 1e-9)  # continuous, no sign flips


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_measured_file_round_trip_gives_the_same_filters(config, model, tmp_path, suffix):
    path = write_cross_spectrum(tmp_path / f"sff{suffix}", model.spectrum)
    back = read_cross_spectrum(path)
    np.testing.assert_allclose(back.S, model.spectrum.S, rtol=1e-15)
    with cache.disabled():
        from_file = build_buffet_model(_with_buffet(config, source="file", file=str(path)))
    # The fit is an optimisation that stops at its own tolerance, so an input equal to 1e-15
    # moved the polynomial coefficients by up to 5e-7 in one CI run: compare what the filters
    # reproduce, the modal cross-spectrum, at 1e-6 of its peak (the fit's own error is percent).
    omega = model.spectrum.omega
    expected = model.filters.cross_spectrum(omega)
    np.testing.assert_allclose(
        from_file.filters.cross_spectrum(omega),
        expected,
        rtol=0,
        atol=1e-6 * np.abs(expected).max(),
    )
    np.testing.assert_allclose(
        np.sort_complex(from_file.filters.poles), np.sort_complex(model.filters.poles), rtol=1e-5
    )


def test_measured_file_errors_name_the_problem(model, tmp_path):
    s = model.spectrum
    bad = tmp_path / "bad.npz"
    S = s.S.copy()
    S[3, 0, 1] += 0.1 * np.abs(S[3]).max()
    np.savez(bad, omega=s.omega, S_FF=S, points=s.points)
    with pytest.raises(DataFileError, match=r"not Hermitian at omega = .* rad/s"):
        read_cross_spectrum(bad)
    S = s.S.copy()
    S[5] = S[5] - 2 * np.linalg.eigvalsh(S[5]).max() * np.eye(s.n_points)
    np.savez(bad, omega=s.omega, S_FF=S, points=s.points)
    with pytest.raises(DataFileError, match="not non-negative definite"):
        read_cross_spectrum(bad)
    np.savez(bad, omega=s.omega[::-1], S_FF=s.S, points=s.points)
    with pytest.raises(DataFileError, match="strictly increasing"):
        read_cross_spectrum(bad)
    np.savez(bad, omega=s.omega, S_FF=s.S[:, :3, :3], points=s.points)
    with pytest.raises(DataFileError, match=r"S_FF must be \(n_omega, N, N\)"):
        read_cross_spectrum(bad)
    np.savez(bad, omega=s.omega, points=s.points)
    with pytest.raises(DataFileError, match=r"missing arrays \['S_FF'\]"):
        read_cross_spectrum(bad)
    csv = tmp_path / "bad.csv"
    csv.write_text("point,0,0.1,0.1\npsd,1.0,0,0,1.0\n")
    with pytest.raises(DataFileError, match="line 2"):
        read_cross_spectrum(csv)
    with pytest.raises(DataFileError, match="does not exist"):
        read_cross_spectrum(tmp_path / "none.npz")


def test_file_points_must_lie_on_the_planform(config, model, tmp_path):
    s = model.spectrum
    pts = s.points.copy()
    pts[0, 0] = -1.0
    path = tmp_path / "off.npz"
    np.savez(path, omega=s.omega, S_FF=s.S, points=pts)
    with pytest.raises(DataFileError, match="key point 0 .* outside the planform"):
        target_spectrum(_with_buffet(config, source="file", file=str(path)))


def test_van_loan_covariance_reproduces_the_continuous_lyapunov_solution():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 4)) - 4 * np.eye(4)
    B = rng.normal(size=(4, 2))
    Phi, Qd = noise_covariance(A, B, 0.01)
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    np.testing.assert_allclose(scipy.linalg.solve_discrete_lyapunov(Phi, Qd), P, rtol=1e-9)
    L = noise_factor(Qd)
    np.testing.assert_allclose(L @ L.T, Qd, atol=1e-15)
    Phi2, Gamma = zoh(np.array([[-2.0]]), np.array([[3.0]]), 0.1)
    assert Phi2[0, 0] == pytest.approx(np.exp(-0.2)) and Gamma[0, 0] == pytest.approx(
        1.5 * (1 - np.exp(-0.2))
    )


@pytest.mark.slow
def test_sampled_loads_reproduce_target_psds_and_coherence(model):
    """Seeded white noise through the exact discretisation, 600 s at 2 kHz, Welch estimates."""
    f = model.filters
    fs, T = 2000.0, 600.0
    Phi, Qd = noise_covariance(f.A_w, f.B_w, 1 / fs)
    L = noise_factor(Qd)
    rng = np.random.default_rng(42)
    n = int(T * fs)
    x = np.zeros(f.A_w.shape[0])
    xi = rng.standard_normal((n, L.shape[1])) @ L.T
    pts = [0, 5, 10, 15]
    y = np.empty((n, len(pts)))
    C = f.C_w[pts]
    for k in range(n):
        x = Phi @ x + xi[k]
        y[k] = C @ x
    freq, G = scipy.signal.welch(y, fs=fs, nperseg=2048, axis=0)  # one-sided, per Hz
    S_est = G / 2  # two-sided, per rad/s
    s = model.spectrum
    f_t = s.omega / (2 * np.pi)
    for col, i in enumerate(pts):
        target = np.interp(freq, f_t, s.S[:, i, i].real)
        for lo, hi in ((5, 15), (15, 35), (35, 60), (60, 100)):
            band = (freq >= lo) & (freq < hi)
            assert S_est[band, col].mean() == pytest.approx(target[band].mean(), rel=0.10), (i, lo)
    f_peak = model.spectrum.omega[np.argmax(s.S[:, 0, 0].real)] / (2 * np.pi)
    _, coh = scipy.signal.coherence(y[:, 0], y[:, 1], fs=fs, nperseg=2048)
    at = np.argmin(np.abs(freq - f_peak))
    k = np.argmin(np.abs(f_t - f_peak))
    target_coh = np.abs(s.S[k, 0, 5]) ** 2 / (s.S[k, 0, 0].real * s.S[k, 5, 5].real)
    assert coh[at] == pytest.approx(target_coh, abs=0.1)


@pytest.mark.parametrize("degree", [1, 4, 5])
def test_spectral_factor_jacobian_equals_central_differences(degree):
    """The analytic d log|a(s)|^2 / d theta of the filter fit (its Jacobian) against central
    differences of the polynomial itself; a wrong power of s or a dropped factor of 2 fails."""
    from tail_buffet_ros.buffet.filters import _log_sections_jacobian, _sections

    theta = np.random.default_rng(degree).normal(size=degree)
    s = 1j * np.geomspace(0.01, 3.0, 50)

    def log_mag2(t):
        return np.log(np.abs(np.polyval(_sections(t, degree), s)) ** 2)

    h = 1e-6
    fd = np.column_stack(
        [(log_mag2(theta + h * e) - log_mag2(theta - h * e)) / (2 * h) for e in np.eye(degree)]
    )
    np.testing.assert_allclose(_log_sections_jacobian(theta, degree, s), fd, rtol=1e-6, atol=1e-8)


def test_no_filter_pole_is_slower_than_the_band(config):
    """At 45 m/s the fit left a pole at -0.014 rad/s, 1/220 of the band's bottom (cancelled in
    the band by a zero, a nearly marginal state that was the closed loop's slowest eigenvalue in
    the envelope study): every pole of the realised filters (eigenvalues of A_w, not the
    polynomials) is at the band's bottom or above, and they reproduce the target within 5 %."""
    cfg = dataclasses.replace(config, aero=dataclasses.replace(config.aero, airspeed=45.0))
    with cache.disabled():
        m = build_buffet_model(cfg)
    poles = np.linalg.eigvals(m.filters.A_w)
    assert np.all(poles.real < 0)
    assert np.min(np.abs(poles)) >= 2 * np.pi * cfg.buffet.band_hz[0] * (1 - 1e-9)
    s = m.spectrum
    S_ss = _state_space_spectrum(m.filters, s.omega)
    assert np.sqrt(np.sum(np.abs(S_ss - s.S) ** 2) / np.sum(np.abs(s.S) ** 2)) < 0.05


def test_garbage_load_levels_are_refused_and_an_unfittable_spectrum_is_said(
    config, model, tmp_path
):
    """A measured file scaled by 1e200 (its fit overflowed: 'PSD error nan %' and a raw numpy
    warning, exit 0 even with --strict) or 1e-300 is refused with the point and the allowed
    range; one whose energy lies at a single frequency (fitted to 100 %) is fitted with a
    ResultWarning naming the error and the tolerance (so --strict fails it)."""
    from tail_buffet_ros.buffet.model import PSD_ERROR_TOLERANCE
    from tail_buffet_ros.quality import ResultWarning

    s = model.spectrum
    for factor, level in ((1e200, r"2\.\d+e\+100"), (1e-300, r"\d\.\d+e-1\d\d")):
        path = tmp_path / f"scaled_{factor:g}.npz"
        np.savez(path, omega=s.omega, S_FF=factor * s.S, points=s.points)
        with pytest.raises(DataFileError, match=rf"rms force at point \d+ = {level} N is invalid"):
            read_cross_spectrum(path)
    spike = np.zeros_like(s.S)
    k = len(s.omega) // 3
    spike[k] = 50 * s.S[k]
    path = tmp_path / "spike.npz"
    np.savez(path, omega=s.omega, S_FF=spike, points=s.points)
    with cache.disabled(), pytest.warns(ResultWarning, match=r"fit the target cross-PSD to"):
        fitted = build_buffet_model(_with_buffet(config, source="file", file=str(path)))
    assert fitted.psd_rel_error > PSD_ERROR_TOLERANCE
