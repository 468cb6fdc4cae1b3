"""Bare cantilever plate against classical Kirchhoff plate theory, and mesh convergence.

Reference: A. W. Leissa, Vibration of Plates, NASA SP-160 (1969), cantilever square plate (one edge
clamped, three free), nu = 0.3: lambda = omega a^2 sqrt(rho h / D) = 3.4917, 8.5246, 21.429,
27.331, 31.111.
"""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.structure.fe_model import solve_fe_model

from conftest import plate_config

LEISSA = np.array([3.4917, 8.5246, 21.429, 27.331, 31.111])
A, H, E, NU, RHO = 0.28, 0.002, 70e9, 0.3, 2700.0


def frequency_parameters(raw: dict, n: int) -> np.ndarray:
    cfg = plate_config(raw, chord=A, span=A, thickness=H, n_chord=n, n_span=n, E=E, nu=NU, rho=RHO)
    D = E * H**3 / (12 * (1 - NU**2))
    return 2 * np.pi * solve_fe_model(cfg).freq_hz[:5] * A**2 * np.sqrt(RHO * H / D)


def test_square_cantilever_at_default_mesh_density_matches_kirchhoff(default_raw):
    n = default_raw["mesh"]["n_chord"]
    lam = frequency_parameters(default_raw, n)
    np.testing.assert_allclose(lam, LEISSA, rtol=0.02)


def test_mesh_convergence_towards_kirchhoff(default_raw):
    lams = [frequency_parameters(default_raw, n) for n in (4, 8, 16)]
    errors = [np.abs(lam / LEISSA - 1) for lam in lams]
    assert np.all(errors[1] < errors[0]) and np.all(errors[2] < errors[1])
    steps = [np.abs(lams[1] - lams[0]), np.abs(lams[2] - lams[1])]
    assert np.all(steps[1] < steps[0] / 2)  # halving h more than halves the change: converging
    assert np.max(errors[2]) < 0.005
    # 8-node hexahedra would lock: the quadratic element is within 1.5 % at 8 x 8 on mode 1.
    assert errors[1][0] == pytest.approx(0.0, abs=0.015)
