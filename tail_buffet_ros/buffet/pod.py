"""Proper orthogonal decomposition of the cross-PSD matrix (Eqs. 31-33 and 39).

At each frequency S_FF = Psi Lambda Psi^* with Psi^* Psi = I. The eigenvectors are tracked
continuously across frequency, so that each retained column can be fitted by one smooth rational
filter: at every step the new eigenvectors are matched to the previous ones by the largest overlap
|Psi_prev^* Psi_new| (an assignment problem, which follows modes through eigenvalue crossings) and
each is rotated by the phase that makes its overlap with its predecessor real and positive. The
retained modes are those with the largest band energy int lambda_i d omega, as many as the energy
fraction needs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..io import cache
from .spectra import CrossSpectrum


@dataclass(frozen=True)
class PODModes:
    """Tracked POD modes of S_FF over its frequency grid.

    Attributes
    ----------
    omega : (n_omega,) rad/s
    eigenvalues : (n_omega, n_keep) lambda_i(omega), two-sided PSD units
    vectors : (n_omega, N, n_keep) Psi_i(omega), unit norm, continuous in omega
    energy_share : (n_keep,) band energy of each retained mode over the total (trace) energy
    """

    omega: np.ndarray
    eigenvalues: np.ndarray
    vectors: np.ndarray
    energy_share: np.ndarray

    @property
    def retained_energy(self) -> float:
        """Fraction of the total band energy in the retained modes."""
        return float(self.energy_share.sum())

    @property
    def n_modes(self) -> int:
        """N-bar, the number of retained modes."""
        return self.eigenvalues.shape[1]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The modes as named arrays (the cache's entry)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> "PODModes":
        """Inverse of :meth:`to_arrays`."""
        return cls(**{f.name: a[f.name] for f in dataclasses.fields(cls)})


def tracked_eigenpairs(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (n_omega, N), continuous eigenvectors (n_omega, N, N) of Hermitian S(omega)."""
    from scipy.optimize import linear_sum_assignment  # here: cached modes never need it

    n_w, N = S.shape[:2]
    lam = np.empty((n_w, N))
    vec = np.empty((n_w, N, N), dtype=complex)
    for k in range(n_w):
        w, v = np.linalg.eigh(0.5 * (S[k] + S[k].conj().T))
        w, v = w[::-1], v[:, ::-1]
        if k > 0:
            overlap = np.abs(vec[k - 1].conj().T @ v)
            _, order = linear_sum_assignment(-overlap)
            w, v = w[order], v[:, order]
            c = np.einsum("ij,ij->j", vec[k - 1].conj(), v)
            v = v * (np.conj(c) / np.maximum(np.abs(c), 1e-300))
        lam[k], vec[k] = np.maximum(w, 0.0), v
    return lam, vec


def pod(spectrum: CrossSpectrum, energy_fraction: float) -> PODModes:
    """Decompose and keep the most energetic modes up to ``energy_fraction`` of the band energy."""
    lam, vec = tracked_eigenpairs(spectrum.S)
    energy = np.trapezoid(lam, spectrum.omega, axis=0)
    total = np.trapezoid(np.einsum("kii->k", spectrum.S).real, spectrum.omega)
    order = np.argsort(energy)[::-1]
    share = energy[order] / total
    n_keep = int(np.searchsorted(np.cumsum(share), energy_fraction - 1e-12) + 1)
    n_keep = min(n_keep, len(order))
    keep = order[:n_keep]
    return PODModes(
        omega=spectrum.omega,
        eigenvalues=lam[:, keep],
        vectors=vec[:, :, keep],
        energy_share=share[:n_keep],
    )


def pod_key(spectrum: CrossSpectrum, energy_fraction: float) -> str:
    """The key of the POD of ``spectrum`` keeping ``energy_fraction`` of its energy."""
    return cache.key("pod", spectrum.omega, spectrum.S, energy_fraction)


def cached_pod(spectrum: CrossSpectrum, energy_fraction: float) -> PODModes:
    """:func:`pod`, cached under a digest of the spectrum and the fraction (every later stage
    rebuilds the buffet model, and the tracking is most of a cached stage's buffet time)."""
    key = pod_key(spectrum, energy_fraction)
    return cache.cached(
        "pod",
        key,
        lambda: pod(spectrum, energy_fraction),
        PODModes.to_arrays,
        PODModes.from_arrays,
    )
