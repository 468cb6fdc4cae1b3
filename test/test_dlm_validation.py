"""Doublet-lattice aerodynamics against outside truth.

- Theodorsen's two-dimensional unsteady thin-airfoil theory (Theodorsen, NACA Report 496, 1935):
  the strip next to the plane of symmetry of an aspect-ratio-40 rectangular wing in plunge and in
  pitch about mid-chord, at k = 0.1, 0.5, 1.0 (k on the half chord b).
- Steady limit: the DLM as k -> 0 equals panelaero's vortex lattice.
- Lift-curve slope of a rectangular AR = 2 flat plate from lifting-surface theory, 2.47 per rad
  (e.g. the lifting-surface solutions tabulated by Lawrence, J. Aeronaut. Sci. 18, 1951, and
  by Wagner's kernel method); the Helmbold-Diederich formula 2 pi A / (2 + sqrt(A^2 + 4)) = 2.60
  is its known upper approximation.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import hankel2

from tail_buffet_ros.aero.dlm import pressure_influence, steady_influence
from tail_buffet_ros.aero.gaf import lift_curve_slope
from tail_buffet_ros.aero.panels import PanelGrid, planform_grid
from tail_buffet_ros.config.tail import Geometry

B = 0.5  # half chord of the unit-chord wing
SEMISPAN = 20.0  # mirrored at the root: aspect ratio 40
K_VALUES = np.array([0.1, 0.5, 1.0])


def theodorsen(k: float) -> complex:
    """C(k) = H1(k) / (H1(k) + i H0(k)), Hankel functions of the second kind."""
    h1, h0 = hankel2(1, k), hankel2(0, k)
    return h1 / (h1 + 1j * h0)


def theodorsen_coefficients(k: float) -> dict[str, complex]:
    """Lift and mid-chord moment per unit amplitude; z up, alpha nose-up, a = 0.

    CL = L / (q 2b), CM = M / (rho U^2 b^2) = M / (2 q b^2) (nose-up positive):
    plunge z = h:  CL = (pi k^2 - 2 pi i k C) h / b,  CM = -pi i k C h / b
    pitch alpha:   CL = 2 pi C + i pi k (1 + C),
                   CM = pi (k^2 / 8 - i k / 2) + pi C (1 + i k / 2)
    """
    C = theodorsen(k)
    return {
        "plunge_L": (np.pi * k**2 - 2j * np.pi * k * C) / B,
        "plunge_M": -1j * np.pi * k * C / B,
        "pitch_L": 2 * np.pi * C + 1j * np.pi * k * (1 + C),
        "pitch_M": np.pi * (k**2 / 8 - 0.5j * k) + np.pi * C * (1 + 0.5j * k),
    }


def strip_errors(n_chord: int) -> dict[str, np.ndarray]:
    """Relative errors of the root strip's lift and moment against Theodorsen at K_VALUES.

    Spanwise strips grow geometrically (ratio 1.25) from a root strip of 2 chordwise boxes.
    """
    stations = [0.0]
    width = 2.0 / n_chord
    while stations[-1] + width < SEMISPAN:
        stations.append(stations[-1] + width)
        width *= 1.25
    stations[-1] = SEMISPAN
    geo = Geometry(
        root_chord=2 * B, tip_chord=2 * B, span=SEMISPAN, sweep_le_deg=0.0, thickness=0.01
    )
    grid = planform_grid(geo, n_chord, len(stations) - 1, True, np.array(stations))
    Q = pressure_influence(grid, 0.0, K_VALUES, B)
    n = grid.n_real
    x_ctrl, x_force, area = grid.control_points[:n, 0], grid.force_points[:n, 0], grid.areas[:n]
    strip, dy, x_mid = np.arange(n_chord), stations[1], B
    errors = {key: [] for key in ("plunge_L", "plunge_M", "pitch_L", "pitch_M")}
    for m, k in enumerate(K_VALUES):
        ref = theodorsen_coefficients(k)
        # w/U = -(dz/dx + i (k/b) z): plunge z = 1; pitch z = -(x - x_mid)
        for name, w in (
            ("plunge", -1j * (k / B) * np.ones(n)),
            ("pitch", 1.0 + 1j * (k / B) * (x_ctrl - x_mid)),
        ):
            dcp = (Q[m] @ w)[strip] * area[strip]
            CL = dcp.sum() / dy / (2 * B)
            CM = (dcp * (x_mid - x_force[strip])).sum() / dy / (2 * B**2)
            errors[f"{name}_L"].append(abs(CL / ref[f"{name}_L"] - 1))
            errors[f"{name}_M"].append(abs(CM / ref[f"{name}_M"] - 1))
    return {key: np.array(v) for key, v in errors.items()}


@pytest.fixture(scope="module")
def theodorsen_errors():
    return {n: strip_errors(n) for n in (8, 16)}


def test_lift_matches_theodorsen_within_3_percent(theodorsen_errors):
    fine = theodorsen_errors[16]
    assert np.all(fine["plunge_L"] < 0.03) and np.all(fine["pitch_L"] < 0.03)


def test_moment_matches_theodorsen_within_5_percent_and_converges(theodorsen_errors):
    coarse, fine = theodorsen_errors[8], theodorsen_errors[16]
    assert np.all(fine["plunge_M"] < 0.05) and np.all(fine["pitch_M"] < 0.05)
    # Halving the chordwise box at k = 1 must shrink the moment error markedly (first order).
    assert fine["plunge_M"][-1] < 0.6 * coarse["plunge_M"][-1]
    assert fine["pitch_M"][-1] < 0.6 * coarse["pitch_M"][-1]


def test_dlm_tends_to_vlm_as_k_goes_to_zero():
    geo = Geometry(root_chord=0.5, tip_chord=0.25, span=0.5, sweep_le_deg=30.0, thickness=0.003)
    grid = planform_grid(geo, 6, 6, True)
    Q = pressure_influence(grid, 0.0, np.array([1e-5]), 0.1875)[0]
    Q_vlm = steady_influence(grid, 0.0)
    assert np.linalg.norm(Q - Q_vlm) < 1e-3 * np.linalg.norm(Q_vlm)


def test_rectangular_ar2_lift_slope_matches_lifting_surface_theory():
    """Uniform boxes converge like 1/N: Richardson extrapolation of N = 16 and 32."""
    geo = Geometry(root_chord=1.0, tip_chord=1.0, span=1.0, sweep_le_deg=0.0, thickness=0.01)
    coarse, fine = (lift_curve_slope(planform_grid(geo, n, n, True), 0.0) for n in (16, 32))
    assert 2.47 < fine < coarse < 2.6
    assert 2 * fine - coarse == pytest.approx(2.47, rel=0.015)


def full_span_grid(
    geo: Geometry, n_chord: int, n_span: int, dihedral_deg: float = 0.0
) -> PanelGrid:
    """Panels over the whole span -s..s of the planform and its mirror image, from the planform
    formulas themselves (x_le = |y| tan(sweep), linear taper in |y|, z = |y| tan(dihedral)),
    numbered chordwise first from the left tip; corners left to right as in :class:`PanelGrid`,
    normals up."""
    s, tan = geo.span, np.tan(np.radians(geo.sweep_le_deg))
    y = np.linspace(-s, s, 2 * n_span + 1)
    xi = np.linspace(0.0, 1.0, n_chord + 1)

    def point(i: int, j: int) -> list[float]:
        a = abs(y[j])
        chord = geo.root_chord + (geo.tip_chord - geo.root_chord) * a / s
        return [a * tan + xi[i] * chord, y[j], a * np.tan(np.radians(dihedral_deg))]

    corners = np.array(
        [
            [point(i, j), point(i + 1, j), point(i + 1, j + 1), point(i, j + 1)]
            for j in range(2 * n_span)
            for i in range(n_chord)
        ]
    )
    return PanelGrid(corners=corners, n_real=len(corners), n_chord=n_chord, n_span=2 * n_span)


def with_dihedral(grid: PanelGrid, dihedral_deg: float) -> PanelGrid:
    """The mirrored grid bent up about the root: z = |y| tan(dihedral) on fin and image."""
    corners = grid.corners.copy()
    corners[..., 2] = np.abs(corners[..., 1]) * np.tan(np.radians(dihedral_deg))
    return PanelGrid(corners, grid.n_real, grid.n_chord, grid.n_span)


@pytest.mark.parametrize("mach, dihedral_deg", [(0.0, 0.0), (0.45, 0.0), (0.45, 10.0)])
def test_mirrored_grid_equals_a_full_span_wing(mach, dihedral_deg):
    """The reflection plane (image panels) against the whole swept, tapered wing -s..s built as
    one grid of its own: the same pressures on the fin for a symmetric normalwash, unsteady and
    steady. Catches an image grid that is not the mirror image of the fin (normals flipped,
    left and right edges swapped, chordwise order reversed), a wrong Q[R, R] + Q[R, L] sum, and
    the planar grid's half-size solution (dlm._halves: fin and image senders, the fin's
    receivers) used on a wing with dihedral, where it is wrong."""
    geo = Geometry(root_chord=0.5, tip_chord=0.3, span=0.5, sweep_le_deg=30.0, thickness=0.003)
    nc, ns = 4, 5
    mirrored = with_dihedral(planform_grid(geo, nc, ns, True), dihedral_deg)
    full = full_span_grid(geo, nc, ns, dihedral_deg)
    # Fin panel (strip j, box i) is full-span strip ns + j; its mirror image is strip ns - 1 - j.
    j, i = np.divmod(np.arange(nc * ns), nc)
    right, left = (ns + j) * nc + i, (ns - 1 - j) * nc + i
    w = np.random.default_rng(0).normal(size=nc * ns) * (1 + 0.5j)
    w_full = np.zeros(full.n, dtype=complex)
    w_full[right], w_full[left] = w, w
    k = np.array([0.3])
    Q_full = pressure_influence(full, mach, k, 0.2)[0]
    Q_sym = pressure_influence(mirrored, mach, k, 0.2)[0]
    dcp = Q_full @ w_full
    # The reference itself: a symmetric normalwash on the full wing gives symmetric pressures.
    np.testing.assert_allclose(dcp[left], dcp[right], rtol=0, atol=1e-9 * np.abs(dcp).max())
    np.testing.assert_allclose(Q_sym @ w, dcp[right], rtol=0, atol=1e-9 * np.abs(dcp).max())
    steady = steady_influence(full, mach) @ w_full.real
    np.testing.assert_allclose(
        steady_influence(mirrored, mach) @ w.real,
        steady[right],
        rtol=0,
        atol=1e-9 * np.abs(steady).max(),
    )


@pytest.mark.parametrize("factor", [1e-2, 1e-1, 1e1, 1e2])
def test_influence_coefficients_do_not_depend_on_the_unit_of_length(factor):
    """Pressure coefficients per normalwash are dimensionless: the same planform in another
    unit (or another size at the same reduced frequency) gives the same matrices and lift
    slope. panelaero's absolute cutoffs broke this on small grids (1 cm boxes and below)."""
    geo = Geometry(root_chord=0.5, tip_chord=0.25, span=0.5, sweep_le_deg=30.0, thickness=0.003)
    small = Geometry(
        root_chord=0.5 * factor,
        tip_chord=0.25 * factor,
        span=0.5 * factor,
        sweep_le_deg=30.0,
        thickness=0.003 * factor,
    )
    grids = [planform_grid(g, 10, 10, True) for g in (geo, small)]
    slopes = [lift_curve_slope(g, 0.0) for g in grids]
    assert slopes[1] == pytest.approx(slopes[0], rel=1e-9)
    assert 2.0 < slopes[0] < 3.5  # a plausible slope for this AR-2.7 swept wing, not 119
    Q = [
        pressure_influence(g, 0.3, np.array([0.5]), 0.1875 * f)[0]
        for g, f in zip(grids, (1.0, factor))
    ]
    assert np.linalg.norm(Q[1] - Q[0]) <= 1e-9 * np.linalg.norm(Q[0])
