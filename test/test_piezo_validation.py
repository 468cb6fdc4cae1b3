"""Piezo patches against outside truth: capacitance, composite-beam actuation; model properties."""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.io.config import parse_config
from tail_buffet_ros.structure.assembly import assemble
from tail_buffet_ros.structure.electrodes import build_electrode_system
from tail_buffet_ros.structure.fe_model import factorize, lowest_modes, solve_fe_model
from tail_buffet_ros.structure.materials import piezo_stress_form, stress_to_strain
from tail_buffet_ros.structure.mesh import build_mesh
from tail_buffet_ros.structure.modal import Structure

from conftest import plate_config, raw_with

L, B, H, E_HOST, NU = 0.2, 0.02, 0.003, 40e9, 0.33


def strip_config(raw: dict, n_span: int = 40):
    return plate_config(
        raw,
        chord=B,
        span=L,
        thickness=H,
        n_chord=2,
        n_span=n_span,
        E=E_HOST,
        nu=NU,
        rho=2765.0,
        patches=[{"name": "P", "chord_start": 0.0, "chord_end": 1.0, "y_start": 0.0, "y_end": L}],
    )


def composite_beam_tip_deflection(cfg, volts: float) -> float:
    """Euler-Bernoulli unimorph: host [-h/2, h/2], piezo [h/2, h/2 + t_p] in uniaxial stress.

    Piezo modulus 1/s11^E and free strain d31 E_3 (E_3 = -V / t_p, top electrode at V); axial
    force and moment balance give the uniform curvature chi, tip deflection -chi L^2 / 2.
    """
    tp = cfg.piezo.thickness
    m = stress_to_strain(piezo_stress_form(cfg.piezo))
    E_p, free_strain = 1 / m.s_E[0, 0], m.d[0, 2] * (-volts / tp)
    layers = [(E_HOST, -H / 2, H / 2), (E_p, H / 2, H / 2 + tp)]
    A = sum(E * (z1 - z0) for E, z0, z1 in layers)
    S = sum(E * (z1**2 - z0**2) / 2 for E, z0, z1 in layers)
    D = sum(E * (z1**3 - z0**3) / 3 for E, z0, z1 in layers)
    N_p = E_p * free_strain * tp
    M_p = E_p * free_strain * ((H / 2 + tp) ** 2 - (H / 2) ** 2) / 2
    _, chi = np.linalg.solve([[A, S], [S, D]], [N_p, M_p])
    return -chi * L**2 / 2


def test_strip_tip_deflection_matches_composite_beam_theory(default_raw):
    cfg = strip_config(default_raw)
    structure = Structure(cfg, solve_fe_model(cfg))
    fe_tip = structure.static_deflection_at(np.array([[B / 2, L]]), np.array([100.0]))[0]
    theory = composite_beam_tip_deflection(cfg, 100.0)
    assert theory < 0  # expanding top layer bends the strip towards -z
    assert fe_tip == pytest.approx(theory, rel=0.05)


def test_blocked_capacitance_is_eps33_area_over_thickness(default_raw):
    cfg = parse_config(raw_with(default_raw, mesh={"n_chord": 10, "n_span": 10}))
    tm = build_mesh(cfg)
    system = build_electrode_system(assemble(cfg, tm), tm)
    eps33 = piezo_stress_form(cfg.piezo).eps_S[2, 2]
    from tail_buffet_ros.structure.mesh import patch_corners, polygon_area

    area = np.array([polygon_area(patch_corners(cfg, j)) for j in range(len(cfg.patches))])
    np.testing.assert_allclose(system.C_blocked, eps33 * area / cfg.piezo.thickness, rtol=1e-9)


@pytest.fixture(scope="module")
def coarse_system(default_raw):
    cfg = parse_config(
        raw_with(
            default_raw,
            mesh={"n_chord": 12, "n_span": 12},
            modal={"n_modes": 4, "n_modes_computed": 6},
        )
    )
    tm = build_mesh(cfg)
    return cfg, build_electrode_system(assemble(cfg, tm), tm)


def test_modes_are_mass_normalised_and_stiffness_diagonal(coarse_system):
    _, system = coarse_system
    omega, phi = lowest_modes(system.K, system.M, 6, factorize(system.K))
    np.testing.assert_allclose(phi.T @ system.M @ phi, np.eye(6), atol=1e-9)
    np.testing.assert_allclose(
        phi.T @ system.K @ phi, np.diag(omega**2), atol=1e-6 * omega[-1] ** 2
    )
    assert np.all(np.diff(omega) > 0)


def test_open_circuit_frequencies_above_short_circuit(coarse_system, default_raw):
    cfg, _ = coarse_system
    fe = solve_fe_model(cfg)
    n = len(fe.freq_open_hz)
    assert np.all(fe.freq_open_hz > fe.freq_hz[:n])
    assert np.all(
        fe.freq_open_hz < 1.05 * fe.freq_hz[:n]
    )  # PZT coupling stiffens by a few percent
    bare = solve_fe_model(
        parse_config(
            raw_with(
                default_raw,
                mesh={"n_chord": 12, "n_span": 12},
                patches=[],
                modal={"n_modes": 4, "n_modes_computed": 6},
            )
        )
    )
    assert fe.freq_open_hz.size and bare.freq_open_hz.size == 0


def test_static_response_linear_and_antisymmetric(coarse_system):
    """Direct solves of whole voltage patterns against the stored per-patch superposition."""
    cfg, system = coarse_system
    solve = factorize(system.K)
    structure = Structure(cfg, solve_fe_model(cfg))
    tip = np.array([[cfg.monitor.x, cfg.monitor.y]])
    val, _ = structure.evaluator.operators(tip)
    N = system.n_scalar
    uz_rows = np.searchsorted(system.free, np.arange(2 * N, 3 * N))
    is_free = np.isin(np.arange(2 * N, 3 * N), system.free)
    rng = np.random.default_rng(1)
    pattern = rng.uniform(-600, 600, len(cfg.patches))
    results = {}
    for scale in (1.0, -1.0, 0.5):
        x = solve(-system.B_V @ (scale * pattern))
        uz = np.zeros(N)
        uz[is_free] = x[uz_rows[is_free]]
        results[scale] = (val @ uz)[0]
    assert results[-1.0] == pytest.approx(-results[1.0], rel=1e-10)
    assert results[0.5] == pytest.approx(0.5 * results[1.0], rel=1e-10)
    assert structure.static_deflection_at(tip, pattern)[0] == pytest.approx(results[1.0], rel=1e-8)
