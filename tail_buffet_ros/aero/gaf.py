"""Generalized aerodynamic forces Q(M, k) of Eq. (20) from the DLM and the structural modes.

    F_us = q_d Q(M, k) q,    Q_hk(k) = sum_j Phi_h(f_j) A_j [Q_jj(k) w_k]_j,
    w_k / U = -(dPhi_k/dx + i (k / b_R) Phi_k)  at the panels' control points,

with f_j the panels' quarter-chord force points, A_j their areas and Q_jj the DLM pressure
influence (delta-cp along +z per unit normalwash). Reduced frequency k = omega b_R / V.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from dataclasses import dataclass

import numpy as np

from ..io import cache
from ..config.tail import TailConfig
from ..parallel import process_count, split_map
from ..structure.modal import Structure
from .dlm import aic_cache_key, pressure_influence, steady_influence
from .panels import PanelGrid, planform_grid

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GAFTable:
    """Tabulated GAFs: ``Q[l]`` at reduced frequency ``k[l]``; ``Q0`` the steady (k = 0) matrix."""

    k: np.ndarray
    Q: np.ndarray
    Q0: np.ndarray
    b_ref: float

    @property
    def n_modes(self) -> int:
        """Number of modes of the table."""
        return self.Q.shape[1]

    def truncated(self, n: int) -> "GAFTable":
        """The first ``n`` modes only."""
        return GAFTable(k=self.k, Q=self.Q[:, :n, :n], Q0=self.Q0[:n, :n], b_ref=self.b_ref)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The table as named arrays (the cache's entry)."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> "GAFTable":
        """Inverse of :meth:`to_arrays`."""
        return cls(k=a["k"], Q=a["Q"], Q0=a["Q0"], b_ref=float(a["b_ref"]))


#: Auto k_max is this multiple of the highest retained mode's k at the lowest speed of interest:
#: a mode's aeroelastic frequency and the flutter frequencies stay inside the table with room.
K_MAX_MARGIN = 1.25


def lowest_speed(config: TailConfig) -> float:
    """The lowest airspeed at which the table must hold every retained mode (m/s)."""
    a = config.aero
    v = a.reduced_frequencies.speed_min
    return a.airspeed if v is None else v


def reduced_frequencies(config: TailConfig, mode_freq_hz: np.ndarray) -> np.ndarray:
    """The reduced frequencies of the GAF table (ascending); ``mode_freq_hz``: the retained modes.

    ``k_max: auto`` is :data:`K_MAX_MARGIN` times omega_max b_R / V at :func:`lowest_speed`.
    """
    rf = config.aero.reduced_frequencies
    k_max = rf.k_max
    if k_max is None:
        omega = 2 * np.pi * float(np.max(mode_freq_hz))
        k_max = K_MAX_MARGIN * omega * reference_length(config) / lowest_speed(config)
        if not k_max > rf.k_min:
            raise ValueError(
                f"aero.reduced_frequencies: auto k_max ({k_max:.4g}) is not above k_min "
                f"({rf.k_min}); lower k_min"
            )
    if rf.spacing == "log":
        return np.geomspace(rf.k_min, k_max, rf.n)
    return np.linspace(rf.k_min, k_max, rf.n)


def reference_length(config: TailConfig) -> float:
    """b_R: the configured value, or half of the mean geometric chord."""
    return config.aero.b_ref if config.aero.b_ref is not None else 0.5 * config.geometry.mean_chord


def fin_grid(config: TailConfig) -> PanelGrid:
    """The configured panel grid on the fin (with its image if the root is a reflection plane)."""
    a = config.aero
    return planform_grid(config.geometry, a.panels.n_chord, a.panels.n_span, a.reflection_plane)


def modal_normalwash(
    structure: Structure, grid: PanelGrid, n_modes: int
) -> tuple[np.ndarray, ...]:
    """Mode values at force points, values and x-slopes at control points (n_real, n_modes)."""
    n = grid.n_real
    w_force, _ = structure.mode_shapes_at(grid.force_points[:n, :2], n_modes)
    w_ctrl, slope_ctrl = structure.mode_shapes_at(grid.control_points[:n, :2], n_modes)
    return w_force, w_ctrl, slope_ctrl


def generalized_forces(
    Qjj: np.ndarray,
    k: np.ndarray,
    b_ref: float,
    grid: PanelGrid,
    w_force: np.ndarray,
    w_ctrl: np.ndarray,
    slope_ctrl: np.ndarray,
) -> np.ndarray:
    """Q(k) (n_k, n_modes, n_modes) from pressure influence matrices, Eq. (20)."""
    weighted = (grid.areas[: grid.n_real, None] * w_force).T  # Phi_f^T diag(A)
    out = np.empty((len(k), w_force.shape[1], w_force.shape[1]), dtype=complex)
    for j, kj in enumerate(k):
        normalwash = -(slope_ctrl + 1j * (kj / b_ref) * w_ctrl)
        out[j] = weighted @ (Qjj[j] @ normalwash)
    return out


def influence_key(config: TailConfig, grid: PanelGrid, k: np.ndarray, b_ref: float) -> str:
    """Cache key of the influence matrices Q_jj(k) (:func:`~.dlm.aic_cache_key`)."""
    return aic_cache_key(grid, config.aero.mach, np.asarray(k, float) / b_ref)


def influence_matrices(config: TailConfig, grid: PanelGrid, k: np.ndarray, b_ref: float):
    """Q_jj(k) of the fin's grid (cached), the frequencies split over ``aero.workers``
    processes."""
    mach = config.aero.mach
    workers = process_count(len(k), config.aero.workers)

    def build() -> np.ndarray:
        log.info(
            "aero: DLM on %d panels at %d reduced frequencies (%d processes)",
            grid.n,
            len(k),
            workers,
        )
        blas = 1 if workers > 1 else None  # parallel workers' BLAS threads would compete
        solve = functools.partial(pressure_influence, grid, mach, b_ref=b_ref, blas_threads=blas)
        return split_map(solve, k, workers)

    key = influence_key(config, grid, k, b_ref)
    return cache.cached("aic", key, build, lambda Q: {"Q": Q}, lambda a: a["Q"])


def steady_matrix(grid: PanelGrid, mach: float) -> np.ndarray:
    """Q_jj at k = 0 (:func:`~.dlm.steady_influence`, cached: the lift slope of a cached stage)."""
    return cache.cached(
        "aic-steady",
        aic_cache_key(grid, mach, np.zeros(0), "aic-steady"),
        lambda: steady_influence(grid, mach),
        lambda Q: {"Q": Q},
        lambda a: a["Q"],
    )


def table_grid(config: TailConfig, structure: Structure) -> tuple[PanelGrid, np.ndarray, float]:
    """The panel grid, reduced frequencies and b_R of ``config``'s GAF tables."""
    k = reduced_frequencies(config, structure.fe.freq_hz[: config.modal.n_modes])
    return fin_grid(config), k, reference_length(config)


def shared_table_inputs(config: TailConfig, structure: Structure) -> None:
    """Build (into the cache) what every GAF table of ``config``, of any number of modes, is
    computed from: the DLM's Q_jj(k) and the computed modes' values at the panels; e.g. once,
    before tables of two sizes are built in two processes."""
    grid, k, b_ref = table_grid(config, structure)
    influence_matrices(config, grid, k, b_ref)
    modal_normalwash(structure, grid, len(structure.fe.freq_hz))


def gaf_table(config: TailConfig, structure: Structure, n_modes: int | None = None) -> GAFTable:
    """The GAF table of ``config`` for the first ``n_modes`` modes (default: all computed) of
    ``structure``.

    Cached per number of modes, keyed by all it is computed from: the influence matrices' key,
    the mesh and mode shapes themselves (a structure not built from the config, a study's
    scaled or a layout's uncached one, keys its own modes), k and b_R; not by the config, so a
    study's airspeeds share one table. A cached stage skips the mode-shape evaluation at the
    panels and Eq. (20).
    """
    n = n_modes or len(structure.fe.freq_hz)
    grid, k, b_ref = table_grid(config, structure)

    def build() -> GAFTable:
        Qjj = influence_matrices(config, grid, k, b_ref)
        shapes = modal_normalwash(structure, grid, n)
        Q = generalized_forces(Qjj, k, b_ref, grid, *shapes)
        Q0 = generalized_forces(
            steady_matrix(grid, config.aero.mach)[None], np.zeros(1), b_ref, grid, *shapes
        )[0].real
        return GAFTable(k=k, Q=Q, Q0=Q0, b_ref=b_ref)

    fe = structure.fe
    influence = influence_key(config, grid, k, b_ref)
    modes = (fe.mesh_p, fe.mesh_t, fe.uz_modes[:, :n])
    key = cache.key("gaf", influence, *modes, k, np.array(b_ref))
    return cache.cached("gaf", key, build, GAFTable.to_arrays, GAFTable.from_arrays)


def lift_curve_slope(grid: PanelGrid, mach: float) -> float:
    """Steady lift-curve slope of the rigid fin (1/rad), on the fin's planform area.

    Uniform angle of attack: z = -alpha x, so w/U = alpha at every control point.
    """
    n = grid.n_real
    dcp = steady_matrix(grid, mach) @ np.ones(n)
    return float(dcp @ grid.areas[:n] / grid.areas[:n].sum())
