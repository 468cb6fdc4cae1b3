"""Pressure influence matrices of the doublet-lattice method (the only module importing panelaero).

For a panel grid, Mach number and reduced frequencies this returns Q_jj(k) such that

    delta_cp = Q_jj(k) (w / U),        w_j / U = -(dz/dx + i (omega / U) z)  at control points j,

where delta_cp acts along the panel normal at its quarter-chord point. panelaero's ``k`` is
omega / U (1/m): callers pass the reduced frequency k = omega b_R / U and b_R, and the conversion
is done here. With a mirrored grid the symmetric solution is returned for the fin's panels:
Q_sym = Q[R, R] + Q[R, L] (image normalwash equal to the fin's), on a planar grid solved as the
fin's own half-size problem (:func:`_halves`). Steady contributions come from
panelaero's VLM, the oscillatory increment from its DLM kernel (Rodden et al. 1971/72, parabolic).
Matrices are cached by a hash of the grid, Mach number, frequencies and the panelaero version.

The matrices are dimensionless, and panelaero computes them here on the grid in units of its
mean panel chord (:func:`unit_grid`): its VLM zeroes terms under absolute cutoffs (1e-5 of a
length and of a length squared), which on millimetre boxes removed real influences (the default
fin scaled down 10x had a lift slope of 119 /rad instead of 3.06). So no result depends on the
unit of length or the size of the model.
"""

from __future__ import annotations

import copy
import logging
from importlib.metadata import version

import numpy as np
from threadpoolctl import threadpool_limits

from ..io import cache
from .panels import PanelGrid

log = logging.getLogger(__name__)

_saved = np.geterr()
from panelaero import DLM, VLM  # noqa: E402  (its import switches numpy warnings off globally)

np.seterr(**_saved)


def unit_grid(grid: PanelGrid) -> tuple[dict, float]:
    """panelaero's grid mapping in units of the mean panel chord, and that scale (1/m)."""
    scale = 1.0 / float(np.mean(grid.chords))
    return grid.scaled(scale).panelaero_grid(), scale


def _symmetric(Q: np.ndarray, n_real: int, mirrored: bool) -> np.ndarray:
    """Fin-panel response to a symmetric normalwash of fin and image: Q[R, R] + Q[R, L]."""
    return Q[:n_real, :n_real] + Q[:n_real, n_real:] if mirrored else Q


def _halves(aerogrid: dict, n_real: int) -> tuple[dict, dict] | None:
    """For a planar mirrored grid, the fin's own grid and the "cross" grid whose receiving
    points are the fin's and whose sending boxes are the image's; None otherwise.

    Why: with the image the influence matrix is A = [[P, C], [C, P]] (P fin on fin, C image on
    fin), and the fin's symmetric solution is -(P + C)^-1 = Q[R, R] + Q[R, L] of Q = -A^-1. The
    DLM then evaluates 2 n_real^2 kernel entries instead of 4 n_real^2 and inverts a matrix of
    half the size. panelaero's calc_Ajj reads receivers (offset_j) and senders (offset_P1/P3/l)
    separately, but takes every dihedral angle from the senders; on a planar grid (one z) all
    of them are zero, so the cross grid is exact there, and only there.
    """
    if (
        aerogrid["n"] != 2 * n_real
        or np.ptp(aerogrid["offset_P1"][:, 2])
        or np.ptp(aerogrid["offset_P3"][:, 2])
    ):
        return None
    fin, image = slice(0, n_real), slice(n_real, None)
    senders = ("offset_l", "offset_P1", "offset_P3", "N", "l")
    own = {key: aerogrid[key][fin] for key in ("offset_j", *senders)}
    cross = {key: aerogrid[key][image] for key in senders}
    cross["offset_j"] = aerogrid["offset_j"][fin]
    return {**own, "n": n_real}, {**cross, "n": n_real}


def _steady_influence(aerogrid: dict, mach: float) -> np.ndarray:
    A_vlm, _ = VLM.calc_Ajj(aerogrid=copy.deepcopy(aerogrid), Ma=mach)
    return A_vlm


def _oscillatory_chunk(
    aerogrid: dict,
    mach: float,
    omega_over_u: np.ndarray,
    n_real: int,
    mirrored: bool,
    blas_threads: int | None = None,
) -> np.ndarray:
    """Q_jj for a few frequencies (runs in a worker process, one BLAS thread per worker)."""
    A_vlm = _steady_influence(aerogrid, mach)
    halves = _halves(aerogrid, n_real) if mirrored else None
    if halves is not None:  # the fin's symmetric problem directly (see _halves)
        A_vlm, grids = _symmetric(A_vlm, n_real, True), halves
    else:
        grids = (aerogrid,)
    out = []
    # The kernel's singularities are expected (panelaero's own comment); BLAS threads of parallel
    # workers would only compete for the same cores.
    with np.errstate(all="ignore"), threadpool_limits(blas_threads):
        for kk in omega_over_u:
            A = A_vlm.astype(complex)
            if kk > 0:
                for g in grids:
                    A += DLM.calc_Ajj(aerogrid=copy.deepcopy(g), Ma=mach, k=float(kk))
            Q = -np.linalg.inv(A)
            out.append(Q if halves is not None else _symmetric(Q, n_real, mirrored))
    return np.array(out, dtype=complex)


def aic_cache_key(
    grid: PanelGrid, mach: float, omega_over_u: np.ndarray, kind: str = "aic"
) -> str:
    """The key of influence matrices (``kind``: "aic", or "aic-steady" at k = 0): the grid, the
    Mach number, omega / U and the DLM library's version."""
    return cache.key(
        kind,
        np.ascontiguousarray(grid.corners, dtype=float),
        np.array([grid.n_real, mach], dtype=float),
        np.asarray(omega_over_u, dtype=float),
        f"panelaero{version('panelaero')}|parabolic",
    )


def pressure_influence(
    grid: PanelGrid,
    mach: float,
    k_reduced: np.ndarray,
    b_ref: float,
    blas_threads: int | None = None,
) -> np.ndarray:
    """Q_jj(k) for each reduced frequency (n_k, n_real, n_real), symmetric if mirrored.

    Parameters
    ----------
    k_reduced : reduced frequencies k = omega b_ref / U (k = 0 gives the steady VLM solution)
    b_ref : reference length of k (m)
    blas_threads : BLAS threads (1 in each of parallel processes: :func:`parallel.split_map`)
    """
    if not 0.0 <= mach < 1.0:
        raise ValueError(f"Mach number {mach}; allowed: 0 <= Mach < 1 (subsonic DLM)")
    aerogrid, scale = unit_grid(grid)
    omega_over_u = np.asarray(k_reduced, dtype=float) / b_ref / scale  # per unit length
    return _oscillatory_chunk(
        aerogrid, mach, omega_over_u, grid.n_real, grid.mirrored, blas_threads
    )


def steady_influence(grid: PanelGrid, mach: float) -> np.ndarray:
    """Q_jj at k = 0 (vortex lattice), symmetric if mirrored; real (n_real, n_real)."""
    aerogrid, _ = unit_grid(grid)
    return _symmetric(
        -np.linalg.inv(_steady_influence(aerogrid, mach)), grid.n_real, grid.mirrored
    )
