"""Point evaluation, Rayleigh damping (Eq. 8) and the truncated modal model (Eqs. 15-17)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from tail_buffet_ros.exceptions import DimensionError
from tail_buffet_ros.config.tail import Damping
from tail_buffet_ros.structure.fe_model import solve_fe_model
from tail_buffet_ros.structure.mesh import build_mesh, grid_with_breakpoints
from tail_buffet_ros.structure.modal import Structure, rayleigh_coefficients
from tail_buffet_ros.structure.point_values import PointEvaluator

from conftest import plate_config


def test_point_evaluator_reproduces_quadratic_field_and_its_slope(default_raw):
    cfg = plate_config(default_raw, chord=0.3, span=0.2, thickness=0.002, n_chord=5, n_span=4)
    mesh = build_mesh(cfg).mesh
    ev = PointEvaluator(mesh.p, mesh.t)
    x, y, _ = ev.dof_locations
    field = 1.0 + 2.0 * x - 3.0 * y + 4.0 * x**2 - 5.0 * x * y + 6.0 * y**2
    pts = np.array([[0.0, 0.0], [0.3, 0.2], [0.1234, 0.0567], [0.29, 0.11]])
    val, dx = ev.operators(pts)
    px, py = pts.T
    np.testing.assert_allclose(
        val @ field, 1 + 2 * px - 3 * py + 4 * px**2 - 5 * px * py + 6 * py**2, rtol=1e-10
    )
    np.testing.assert_allclose(dx @ field, 2 + 8 * px - 5 * py, rtol=1e-10)
    with pytest.raises(DimensionError, match=r"points must be an \(n, 2\) array"):
        ev.operators(np.zeros(3))


def test_rayleigh_coefficients_hit_both_ratios():
    a, b = rayleigh_coefficients((0.02, 0.03), (10.0, 100.0))
    for zeta, f in ((0.02, 10.0), (0.03, 100.0)):
        w = 2 * np.pi * f
        assert a / (2 * w) + b * w / 2 == pytest.approx(zeta)


def test_grid_includes_breakpoints_and_element_count():
    nodes = grid_with_breakpoints([0.08, 0.31, 0.33], 0.0, 1.0, 28, "mesh.n_chord")
    assert len(nodes) == 29 and nodes[0] == 0.0 and nodes[-1] == 1.0
    for b in (0.08, 0.31, 0.33):
        assert np.min(np.abs(nodes - b)) < 1e-15
    from tail_buffet_ros.exceptions import ConfigError

    with pytest.raises(ConfigError, match="mesh.n_chord = 3 is invalid; allowed: at least 4"):
        grid_with_breakpoints([0.2, 0.4, 0.6], 0.0, 1.0, 3, "mesh.n_chord")


@pytest.fixture(scope="module")
def strip_structure(default_raw):
    cfg = plate_config(
        default_raw,
        chord=0.05,
        span=0.3,
        thickness=0.003,
        n_chord=3,
        n_span=24,
        patches=[
            {"name": "P", "chord_start": 0.1, "chord_end": 0.9, "y_start": 0.0, "y_end": 0.1}
        ],
    )
    return Structure(cfg, solve_fe_model(cfg))


def test_modal_model_matrices(strip_structure):
    """Free vibration of the modal model (the roots of det(M s^2 + C s + K) = 0) against the FE
    natural frequencies and the Rayleigh curve zeta(w) = alpha / w + beta w through the two
    configured ratios (written out here, unequal ratios); the monitor row against the FE mode
    values at the DOF on the tip corner. Catches K in Hz^2, a and b of Eq. 8 exchanged or
    applied to the wrong matrix, and a monitor row from the wrong point or mode."""
    (z1, z2), (f1, f2) = (0.01, 0.04), (40.0, 400.0)
    s = strip_structure
    cfg = dataclasses.replace(s.config, damping=Damping(ratios=(z1, z2), frequencies_hz=(f1, f2)))
    mm = Structure(cfg, s.fe).modal_model()
    n = cfg.modal.n_modes
    assert mm.M.shape == (n, n) and mm.B_piezo.shape == (n, 1)
    zero, one = np.zeros((n, n)), np.eye(n)
    lam = scipy.linalg.eigvals(
        np.block([[zero, one], [-mm.K, -mm.C]]), np.block([[one, zero], [zero, mm.M]])
    )
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    w = 2 * np.pi * s.fe.freq_hz[:n]
    np.testing.assert_allclose(np.abs(lam), w, rtol=1e-9)
    w1, w2 = 2 * np.pi * f1, 2 * np.pi * f2
    alpha = w1 * w2 * (z1 * w2 - z2 * w1) / (w2**2 - w1**2)
    beta = (z2 * w2 - z1 * w1) / (w2**2 - w1**2)
    np.testing.assert_allclose(-lam.real / np.abs(lam), alpha / w + beta * w, rtol=1e-9)
    x, y, z = s.evaluator.dof_locations
    tip = np.flatnonzero((np.abs(x - 0.05) < 1e-12) & (np.abs(y - 0.3) < 1e-12) & (z == 0))
    assert len(tip) == 1
    np.testing.assert_allclose(mm.C_monitor[0], s.fe.uz_modes[tip[0], :n], rtol=1e-9)
    small = mm.truncated(2)
    assert small.n_modes == 2 and small.C_sensor.shape == (1, 2) and small.B_piezo.shape == (2, 1)


def test_modal_piezo_load_is_modal_work_of_the_static_response(strip_structure):
    """Phi^T B_V (Eq. 17) against the static solution: q_static = -Omega^-2 B_piezo V, all modes.

    With every mode, the static tip deflection from the modes converges to the FE static one.
    """
    fe = strip_structure.fe
    tip = np.array([[0.025, 0.3]])
    w, _ = strip_structure.mode_shapes_at(tip, len(fe.freq_hz))
    omega2 = (2 * np.pi * fe.freq_hz) ** 2
    modal_static = (w @ (-fe.B_modal[:, 0] / omega2))[0]
    fe_static = strip_structure.static_deflection_at(tip, np.array([1.0]))[0]
    assert modal_static == pytest.approx(fe_static, rel=0.02)


def test_the_same_model_solved_twice_gives_the_same_modes_bit_for_bit(strip_structure):
    """Shift-invert Lanczos from ARPACK's random start gave frequencies that differed by ~1e-7
    from run to run (the stiffness's condition number is ~1e11), enough to move a design tuned
    near its stability edge; the start is fixed, so a model is reproducible from its inputs."""
    again = solve_fe_model(strip_structure.config)
    np.testing.assert_array_equal(again.freq_hz, strip_structure.fe.freq_hz)
    np.testing.assert_array_equal(again.uz_modes, strip_structure.fe.uz_modes)
