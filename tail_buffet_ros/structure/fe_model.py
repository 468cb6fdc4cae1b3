"""Full FE solution of the tail: short- and open-circuit modes (Eq. 14), static voltage response.

:func:`solve_fe_model` runs mesh -> assembly -> electrodes -> eigen -> static; :class:`FEModel`
holds what later stages need (mesh, z-displacement of the modes on every node, modal piezo loads,
static influence of each patch) and round-trips through the cache as plain arrays.
"""

from __future__ import annotations

import logging
import time
from contextlib import nullcontext
from dataclasses import dataclass, fields
from importlib.metadata import version
from typing import TYPE_CHECKING, Callable

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, eigsh, splu

from ..io import cache
from ..config.tail import TailConfig, sections_text
from .memory import check_fe_memory
from ..parallel import forked
from .mesh import patch_corners, polygon_area

if TYPE_CHECKING:
    from .electrodes import ElectrodeSystem

log = logging.getLogger(__name__)

#: Config sections that define the FE solution (damping and truncation are applied afterwards).
FE_SECTIONS = ("geometry", "material", "mesh", "piezo", "patches")


@dataclass(frozen=True)
class FEModel:
    """Results of the full FE model, all in SI units.

    Attributes
    ----------
    mesh_p, mesh_t : ndarray
        Hex mesh vertices (3, n_v) and connectivity (8, n_e).
    freq_hz : (n_computed,)
        Short-circuit natural frequencies (Eq. 14), ascending.
    uz_modes : (N, n_computed)
        z-displacement of each mass-normalised mode (Phi^T M Phi = I) at the N scalar DOFs.
    B_modal : (n_computed, n_patches)
        Phi^T K_u_phi T_v of Eq. (17), per volt; the modal piezo force is -B_modal V.
    freq_open_hz : (n_open,)
        Open-circuit (zero electrode charge) natural frequencies.
    static_uz : (N, n_patches)
        Static z-displacement per volt on each patch alone (superpose for any pattern).
    capacitance_blocked : (n_patches,)
        Blocked capacitance of each patch (F).
    patch_area : (n_patches,)
        Planform area of each patch (m^2).
    n_dof : int
        Free DOFs of the clamped coupled model (displacements + interior potentials).
    """

    mesh_p: np.ndarray
    mesh_t: np.ndarray
    freq_hz: np.ndarray
    uz_modes: np.ndarray
    B_modal: np.ndarray
    freq_open_hz: np.ndarray
    static_uz: np.ndarray
    capacitance_blocked: np.ndarray
    patch_area: np.ndarray
    n_dof: int

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays for the cache."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "FEModel":
        """Inverse of :meth:`to_arrays`."""
        values = {f.name: arrays[f.name] for f in fields(cls)}
        values["n_dof"] = int(values["n_dof"])
        return cls(**values)


def fe_cache_key(config: TailConfig) -> str:
    """The key of the FE solution: the sections that define it, the modes computed and the FE
    library's version."""
    return cache.key(
        "structure",
        sections_text(config, FE_SECTIONS),
        str(config.modal.n_modes_computed),
        f"skfem{version('scikit-fem')}",
    )


def factorize(K: sp.spmatrix) -> Callable[[np.ndarray], np.ndarray]:
    """Sparse LU of the (indefinite) coupled stiffness; returns its solve function.

    The stiffness is symmetric and quasi-definite (K_uu positive definite, the potentials'
    block negative definite), so every symmetric ordering has a stable LDL^T-like
    factorisation: SuperLU's symmetric mode (one ordering of K^T + K, the diagonal pivots kept
    unless one is under a tenth of its column's largest entry) factors the default tail in half
    the time of the column ordering ``MMD_ATA`` with half its fill, and its solves are 1.7x
    faster (``bench/structure_build.py``).
    """
    lu = splu(
        K.tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.1,
        options=dict(SymmetricMode=True),
    )
    return lu.solve


#: Seed of the shift-invert Lanczos start vector (:func:`lowest_modes`): the same modes, bit for
#: bit, every time the same model is solved.
EIGSH_SEED = 20090101


def lowest_modes(
    K: sp.spmatrix, M: sp.spmatrix, k: int, solve: Callable[[np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ``k`` eigenpairs of K x = w^2 M x (M may be singular), mass-normalised, ascending.

    Shift-invert about zero with ``solve`` = K^-1: the massless potential DOFs map to infinite
    eigenvalues and are never returned. With a singular M the Lanczos vectors carry arbitrary
    components in the null space of M (the potentials); one more step x <- K^-1 M x purifies them
    (Nour-Omid, Parlett et al., 1987), which the modal piezo loads of Eq. (17) depend on. A
    Rayleigh-Ritz step on the purified basis then makes the modes exactly M-orthonormal.
    """
    k = min(k, K.shape[0] - 2)
    op = LinearOperator(K.shape, matvec=solve, dtype=float)
    # A fixed starting vector: ARPACK's default is random, and K is so ill-conditioned
    # (cond ~2e11 on the coarse test tail) that the modes then differ from run to run by
    # ~1e-7 in frequency, enough to move a design tuned near its stability edge.
    v0 = np.random.default_rng(EIGSH_SEED).standard_normal(K.shape[0])
    _, vecs = eigsh(K, k=k, M=M, sigma=0.0, which="LM", OPinv=op, v0=v0)
    vecs = solve(M @ vecs)
    w2, ritz = scipy.linalg.eigh(vecs.T @ (K @ vecs), vecs.T @ (M @ vecs))
    vecs = vecs @ ritz
    # Fix the arbitrary sign: the largest entry of each mode is positive.
    vecs = vecs * np.sign(vecs[np.argmax(np.abs(vecs), axis=0), np.arange(vecs.shape[1])])
    return np.sqrt(np.maximum(w2, 0.0)), vecs


def _open_circuit(
    system: ElectrodeSystem, k: int, solve: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    """Frequencies with floating electrodes: V_j are extra massless unknowns, zero net charge.

    The bordered stiffness [[K, B_V], [B_V^T, K_VV]] is inverted through its Schur complement, so
    the factorisation of K is reused.
    """
    B = system.B_V
    m = B.shape[1]
    if m == 0:
        return np.zeros(0)
    KiB = solve(B)
    schur = system.K_VV - B.T @ KiB

    def bordered_solve(r: np.ndarray) -> np.ndarray:
        x0 = solve(r[:-m])
        V = np.linalg.solve(schur, r[-m:] - B.T @ x0)
        return np.concatenate([x0 - KiB @ V, V])

    K = sp.bmat(
        [[system.K, sp.csr_matrix(B)], [sp.csr_matrix(B.T), sp.csr_matrix(system.K_VV)]],
        format="csr",
    )
    M = sp.block_diag([system.M, sp.csr_matrix((m, m))], format="csr")
    omega, _ = lowest_modes(K, M, k, bordered_solve)
    return omega / (2 * np.pi)


def solve_fe_model(config: TailConfig, n_open: int | None = None) -> FEModel:
    """Build the FE model of ``config`` from scratch (see the module docstring); ``n_open``
    open-circuit frequencies (default ``modal.n_modes``; 0: none, for studies)."""
    # The FE library and its assembly here, not at the top: a cached model never needs them.
    from .assembly import assemble
    from .electrodes import build_electrode_system
    from .mesh import build_mesh

    check_fe_memory(config)  # refuse a mesh too big for this machine before allocating it
    t0 = time.perf_counter()
    tm = build_mesh(config)
    mats = assemble(config, tm)
    system = build_electrode_system(mats, tm)
    N = system.n_scalar
    log.info(
        "structure: %d elements, %d free DOFs assembled in %.1f s",
        tm.mesh.t.shape[1],
        system.K.shape[0],
        time.perf_counter() - t0,
    )
    solve = factorize(system.K)
    n_open = config.modal.n_modes if n_open is None else n_open
    # The open-circuit modes on the second core (a forked child shares the factorisation).
    ahead = forked(lambda: _open_circuit(system, n_open, solve)) if n_open else nullcontext()
    with ahead as open_circuit:
        omega, vecs = lowest_modes(system.K, system.M, config.modal.n_modes_computed, solve)
        log.info(
            "structure: %d short-circuit modes at %.2f-%.1f Hz (%.1f s)",
            len(omega),
            omega[0] / 2 / np.pi,
            omega[-1] / 2 / np.pi,
            time.perf_counter() - t0,
        )
        freq_open = open_circuit.result() if n_open else np.zeros(0)
    static = -solve(system.B_V) if system.B_V.shape[1] else np.zeros((system.K.shape[0], 0))
    log.info(
        "structure: open-circuit modes and static response done (%.1f s)", time.perf_counter() - t0
    )
    uz_row = np.searchsorted(system.free, np.arange(2 * N, 3 * N))
    is_free = np.isin(np.arange(2 * N, 3 * N), system.free)
    uz_modes = np.zeros((N, vecs.shape[1]))
    uz_modes[is_free] = vecs[uz_row[is_free]]
    static_uz = np.zeros((N, static.shape[1]))
    static_uz[is_free] = static[uz_row[is_free]]
    return FEModel(
        mesh_p=tm.mesh.p,
        mesh_t=tm.mesh.t,
        freq_hz=omega / (2 * np.pi),
        uz_modes=uz_modes,
        B_modal=vecs.T @ system.B_V,
        freq_open_hz=freq_open,
        static_uz=static_uz,
        capacitance_blocked=system.C_blocked,
        patch_area=np.array(
            [polygon_area(patch_corners(config, j)) for j in range(len(config.patches))]
        ),
        n_dof=system.K.shape[0],
    )


def load_fe_model(config: TailConfig) -> FEModel:
    """The FE model of ``config``, from the cache when its key matches, else solved and stored."""
    return cache.cached(
        "structure",
        fe_cache_key(config),
        lambda: solve_fe_model(config),
        FEModel.to_arrays,
        FEModel.from_arrays,
    )
