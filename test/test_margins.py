"""Margins of the sampled loop (control_design.margins): common-mode gain margins both ways against
the Jury boundaries of scalar loops, disk margins against their closed form for a pure-delay
loop and against python-control's ``disk_margins`` (state-space feedback, slycot's mu) on a
MIMO loop with its delay."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tail_buffet_ros.control_design.sampled_loop import DiscreteController, DiscretePlant
from tail_buffet_ros.control_design import margins

DT = 1e-3


def _plant(Phi, Gamma, C) -> DiscretePlant:
    Phi, Gamma, C = (np.atleast_2d(np.asarray(a, float)) for a in (Phi, Gamma, C))
    return DiscretePlant(Phi=Phi, Gamma=Gamma, L=np.zeros_like(Phi), C_meas=C, C_A=C[:1], dt=DT)


def _static(K) -> DiscreteController:
    """V = -K y."""
    K = np.atleast_2d(np.asarray(K, float))
    m, p = K.shape
    return DiscreteController(
        Ad=np.zeros((0, 0)), Bd=np.zeros((0, p)), Cd=np.zeros((m, 0)), Dd=-K, Hd=np.zeros((0, m))
    )


def test_gain_margins_both_ways_are_the_jury_boundaries_of_an_unstable_scalar_plant():
    """x+ = 1.5 x + g u, u = -1.5 x: the pole 1.5 - 1.5 g is inside the unit circle for
    1/3 < g < 5/3, so a gain margin below (the open loop is unstable) and one above."""
    lo, hi = margins.gain_margins(_plant(1.5, 1.0, 1.0), _static(1.5), 0)
    assert lo == pytest.approx(1 / 3, rel=1e-6)
    assert hi == pytest.approx(5 / 3, rel=1e-6)


def test_a_stable_open_loop_has_no_lower_gain_margin_and_unstable_loops_none_at_all():
    lo, hi = margins.gain_margins(_plant(0.5, 1.0, 1.0), _static(0.5), 1)
    assert lo == 0.0 and np.isfinite(hi) and hi > 1
    assert all(np.isnan(margins.gain_margins(_plant(0.5, 1.0, 1.0), _static(-2.0), 0)))
    assert margins.gain_db(0.0) == -math.inf and margins.gain_db(float("nan")) is None


@pytest.mark.parametrize("k", [0.25, 0.5, 0.8])
def test_disk_margin_of_a_pure_delay_loop_is_its_closed_form(k):
    """L(z) = k / z: S - 1/2 = (z - k) / (2 (z + k)) is largest at z = -1 (Nyquist), so
    alpha = 2 (1 - k) / (1 + k), whose gain margin (1 + alpha/2) / (1 - alpha/2) = 1 / k is the
    loop's exact gain margin (the disk is tight on the real axis here)."""
    plant, ctrl = _plant(0.0, 1.0, 1.0), _static(k)  # G = 1/z, V = -k y: L = k/z
    f = np.linspace(1.0, 0.5 / DT, 4001)[:-1]
    dm = margins.loop_margins(plant, ctrl, 0, freq_hz=f)
    alpha = 2 * (1 - k) / (1 + k)
    for disk in (dm.input_simultaneous, dm.input_loop_at_a_time, dm.output_simultaneous):
        assert disk.alpha == pytest.approx(alpha, rel=1e-4)
        assert 10 ** (disk.gain_db / 20) == pytest.approx(1 / k, rel=1e-3)
        assert disk.phase_deg == pytest.approx(
            math.degrees(2 * math.atan((1 - k) / (1 + k))), rel=1e-3
        )
    assert margins.gain_margin(plant, ctrl, 0) == pytest.approx(1 / k, rel=1e-6)


def test_six_db_is_a_disk_of_two_thirds_and_thirty_seven_degrees():
    """The balanced disk's published correspondence (Seiler, Packard and Gahinet, IEEE Control
    Systems Magazine 40(5), 2020): alpha = 2/3 gives +-6.02 dB and +-36.87 deg."""
    d = margins.DiskMargin(alpha=2 / 3, freq_hz=1.0)
    assert d.gain_db == pytest.approx(20 * math.log10(2), rel=1e-12)
    assert d.phase_deg == pytest.approx(36.8699, abs=1e-3)
    assert margins.margin_alpha(d.gain_db) == pytest.approx(2 / 3, rel=1e-12)
    assert margins.phase_alpha(d.phase_deg) == pytest.approx(2 / 3, rel=1e-12)


@pytest.fixture(scope="module")
def mimo_loop():
    """A lightly damped 3-input, 2-output sampled plant with an LQG-like dynamic controller
    and a one-sample delay: what the tail's loop is, small."""
    rng = np.random.default_rng(7)
    blocks = []
    for f, zeta in ((3.0, 0.02), (11.0, 0.01), (37.0, 0.015)):
        w = 2 * np.pi * f
        blocks.append(np.array([[0, 1], [-(w**2), -2 * zeta * w]]))
    import scipy.linalg

    A = scipy.linalg.block_diag(*blocks)
    B = rng.standard_normal((6, 3))
    C = rng.standard_normal((2, 6))
    from tail_buffet_ros.control_design.discretize import zoh

    Phi, Gamma = zoh(A, B, DT)
    plant = _plant(Phi, Gamma, C)
    # A Kalman filter and an LQR on the delayed model, as the dlqg builds them.
    n, m = 6, 3
    Ad = np.block([[Phi, Gamma], [np.zeros((m, n + m))]])
    Bd = np.vstack([np.zeros((n, m)), np.eye(m)])
    Cd = np.hstack([C, np.zeros((2, m))])
    Q = scipy.linalg.block_diag(C.T @ C, np.zeros((m, m)))
    P = scipy.linalg.solve_discrete_are(Ad, Bd, 50 * Q, np.eye(m))
    K = np.linalg.solve(np.eye(m) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    W = scipy.linalg.block_diag(Gamma @ Gamma.T, np.zeros((m, m))) + 1e-6 * np.eye(n + m)
    S = scipy.linalg.solve_discrete_are(Ad.T, Cd.T, W, 1e-2 * np.eye(2))
    M = np.linalg.solve(Cd @ S @ Cd.T + 1e-2 * np.eye(2), Cd @ S).T
    closed, filtered = Ad - Bd @ K, np.eye(n + m) - M @ Cd
    ctrl = DiscreteController(
        Ad=closed @ filtered, Bd=closed @ M, Cd=-K @ filtered, Dd=-K @ M, Hd=Bd
    )
    assert margins.spectral_radius(plant, ctrl, 1) < 1
    return plant, ctrl


def _control_loops(plant, ctrl):
    """The loops broken at the plant input and at the output as python-control systems."""
    import control

    m, p = plant.Gamma.shape[1], plant.C_meas.shape[0]
    G = control.ss(plant.Phi, plant.Gamma, plant.C_meas, np.zeros((p, m)), DT)
    K = control.ss(ctrl.Ad, ctrl.Bd, ctrl.Cd, ctrl.Dd, DT)
    delay = control.ss(np.zeros((m, m)), np.eye(m), np.eye(m), np.zeros((m, m)), DT)
    return -(K * G * delay), -(G * delay * K)


def test_disk_margins_agree_with_python_control_on_a_mimo_loop_with_its_delay(mimo_loop):
    import control

    plant, ctrl = mimo_loop
    f = margins.frequency_grid(DT, n=1500)
    dm = margins.loop_margins(plant, ctrl, 1, freq_hz=f)
    L_in, L_out = _control_loops(plant, ctrl)
    for ours, loop in ((dm.input_simultaneous, L_in), (dm.output_simultaneous, L_out)):
        theirs, _, _ = control.disk_margins(loop, 2 * np.pi * f)
        # Ours refines the minimum between grid points: never larger, and close.
        assert ours.alpha <= theirs * (1 + 1e-9)
        assert ours.alpha == pytest.approx(theirs, rel=2e-3)
    # Loop at a time: each channel broken alone, the others closed, as its own SISO loop
    # built by state-space feedback (python-control), then its SISO disk margin.
    S = control.feedback(control.ss([], [], [], np.eye(3), DT), L_in)
    alphas = []
    for i in range(3):
        s_ii = control.ss(S.A, S.B[:, [i]], S.C[[i], :], S.D[[i], [i]], DT)
        loop_i = 1 / control.tf(s_ii) - 1  # S_ii = 1 / (1 + l_i)
        alphas.append(control.disk_margins(loop_i, 2 * np.pi * f)[0])
    assert dm.input_loop_at_a_time.alpha == pytest.approx(min(alphas), rel=2e-3)
    assert dm.input_channel == int(np.argmin(alphas))
    # A simultaneous perturbation can do what no single channel's can.
    assert dm.input_simultaneous.alpha <= dm.input_loop_at_a_time.alpha


def test_mu_is_solved_only_where_its_bound_could_be_the_largest(mimo_loop):
    """The screened mu curve (an upper bound where mu was not solved) has the same maximum as
    mu solved at every frequency, and bounds it everywhere."""
    plant, ctrl = mimo_loop
    f = margins.frequency_grid(DT, n=400)
    G, K = margins._responses(plant, ctrl, 1, f)
    Si, _ = margins._sides(G, K)
    full = np.array([margins._mu_diagonal(s) for s in Si])
    screened = margins._mu_curve(Si)
    assert screened.max() == full.max()
    assert np.all(screened >= full * (1 - 1e-12))


def test_common_mode_gain_margin_is_inside_the_simultaneous_disk(mimo_loop):
    """A disk margin guarantees stability for every gain inside it, so the common-mode gain
    margin (a real, equal gain on every channel) is at least the disk's gain margin."""
    plant, ctrl = mimo_loop
    dm = margins.loop_margins(plant, ctrl, 1)
    lo, hi = margins.gain_margins(plant, ctrl, 1)
    g_disk = 10 ** (dm.input_simultaneous.gain_db / 20)
    assert hi >= g_disk * (1 - 1e-6)
    assert lo <= 1 / g_disk * (1 + 1e-6)
