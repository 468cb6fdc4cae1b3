"""Aeroelastic state space (Eqs. 23-30): limits, flutter against p-k, divergence, GAF symmetry."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from tail_buffet_ros.aero.aeroelastic import (
    aeroelastic_state_space,
    divergence_speed,
    pk_solution,
    stability_sweep,
)
from tail_buffet_ros.aero.model import build_aero_model

from conftest import coarse_aero_config


@pytest.fixture(scope="module")
def model(default_raw):
    return build_aero_model(coarse_aero_config(default_raw))


def _structural_roots(lam: np.ndarray, n: int) -> np.ndarray:
    lam = lam[lam.imag > np.abs(lam.real)]
    return lam[np.argsort(lam.imag)][:n]


def test_in_vacuo_limit_reproduces_the_structure(model):
    """rho -> 0: the eigenvalues are those of M q'' + C q' + K q = 0 exactly."""
    mm = model.modal
    sys = aeroelastic_state_space(mm, model.rfa, 50.0, 1e-12, model.table.b_ref)
    zeta = np.diag(mm.C) / (2 * mm.omega)
    expected = -zeta * mm.omega + 1j * mm.omega * np.sqrt(1 - zeta**2)
    np.testing.assert_allclose(_structural_roots(sys.eigenvalues, mm.n_modes), expected, rtol=1e-9)


def test_still_air_limit_adds_the_apparent_mass(model):
    """V -> 0 at sea-level density: only the apparent mass q (b/V)^2 A2 = rho b^2 A2 / 2 stays."""
    mm, fit, b = model.modal, model.rfa, model.table.b_ref
    rho = model.config.aero.air_density
    sys = aeroelastic_state_space(mm, fit, 1e-4, rho, b)
    M_air = mm.M - 0.5 * rho * b**2 * fit.A2
    n = mm.n_modes
    A = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(M_air, mm.K), -np.linalg.solve(M_air, mm.C)],
        ]
    )
    expected = _structural_roots(scipy.linalg.eigvals(A), n)
    np.testing.assert_allclose(_structural_roots(sys.eigenvalues, n), expected, rtol=1e-4)
    assert np.all(np.abs(expected) < mm.omega)  # air adds mass: frequencies drop


def test_flutter_from_state_space_agrees_with_pk_on_the_table(model):
    a = model.config.aero
    speeds = np.linspace(a.sweep.v_min, a.sweep.v_max, a.sweep.n)
    sweep = stability_sweep(model.modal, model.rfa, a.air_density, model.table.b_ref, speeds)
    pk = pk_solution(model.modal, model.table, a.air_density, speeds)
    assert sweep.flutter_speed is not None and pk.flutter_speed is not None
    assert sweep.flutter_speed == pytest.approx(pk.flutter_speed, rel=0.03)
    assert sweep.divergence_speed is None


def test_forward_swept_fin_diverges_at_the_static_divergence_speed(default_raw):
    """Forward sweep couples bending into wash-in: the sweep must find the root of K - q A0."""
    m = build_aero_model(
        coarse_aero_config(
            default_raw, sweep_le_deg=-25.0, sweep={"v_min": 2.0, "v_max": 400.0, "n": 100}
        )
    )
    a = m.config.aero
    sweep = stability_sweep(
        m.modal,
        m.rfa,
        a.air_density,
        m.table.b_ref,
        np.linspace(a.sweep.v_min, a.sweep.v_max, a.sweep.n),
    )
    exact = divergence_speed(m.modal, m.table.Q0, a.air_density)
    assert exact is not None and sweep.divergence_speed == pytest.approx(exact, rel=2e-3)
    back = build_aero_model(coarse_aero_config(default_raw))
    back_div = divergence_speed(back.modal, back.table.Q0, a.air_density)
    assert back_div is None or back_div > 3 * exact  # sweep-back delays divergence


def test_gaf_real_part_at_k0_is_the_steady_table(model):
    np.testing.assert_allclose(
        model.table.Q[0].real, model.table.Q0, rtol=0, atol=1e-3 * np.abs(model.table.Q0).max()
    )
