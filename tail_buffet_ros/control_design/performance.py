"""Closed loops of plant and controller: Lyapunov statistics, eigenvalues, delay margin.

Stationary statistics under the unit white-noise buffet input are exact from the Lyapunov
equation A_cl X + X A_cl^T + B_cl B_cl^T = 0 (the reference the simulated rms must approach).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..metrics import three_sigma
from .plant import Plant
from .controller import Controller, measurement


@dataclass(frozen=True)
class ClosedLoop:
    """x_cl = [x; x_c]: x_cl' = A x_cl + B_w w;  z_A = C_A x_cl;  V = C_V x_cl."""

    A: np.ndarray
    B_w: np.ndarray
    C_A: np.ndarray
    C_V: np.ndarray

    @property
    def eigenvalues(self) -> np.ndarray:
        """Closed-loop eigenvalues (1/s)."""
        return np.linalg.eigvals(self.A)

    @property
    def stable(self) -> bool:
        """All closed-loop eigenvalues in the open left half plane."""
        return bool(np.all(self.eigenvalues.real < 0))


def close_loop(plant: Plant, controller: Controller) -> ClosedLoop:
    """Interconnect: u = C_c x_c + D_c y, x_c' = A_c x_c + B_c y, y = C_meas x."""
    C = measurement(plant, controller)
    A, B = plant.A, plant.B_u
    nc = controller.Ac.shape[0]
    A_cl = (
        np.block(
            [[A + B @ controller.Dc @ C, B @ controller.Cc], [controller.Bc @ C, controller.Ac]]
        )
        if nc
        else A + B @ controller.Dc @ C
    )
    pad = np.zeros((nc, plant.B_w.shape[1]))
    C_V = np.hstack([controller.Dc @ C, controller.Cc])
    return ClosedLoop(
        A=A_cl,
        B_w=np.vstack([plant.B_w, pad]),
        C_A=np.hstack([plant.C_A, np.zeros((1, nc))]),
        C_V=C_V,
    )


@dataclass(frozen=True)
class Statistics:
    """Stationary rms values of the closed loop (inf when unstable)."""

    stable: bool
    rms_A: float
    rms_V: np.ndarray

    @property
    def max_rms_V(self) -> float:
        """Largest rms voltage over the patches."""
        return float(np.max(self.rms_V)) if self.rms_V.size else 0.0

    @property
    def max_3sigma_V(self) -> float:
        """The largest patch voltage judged against the rating (:func:`metrics.three_sigma`)."""
        return float(three_sigma(self.max_rms_V))

    @classmethod
    def of_covariance(cls, X: np.ndarray, C_A: np.ndarray, C_V: np.ndarray) -> Statistics:
        """From the stationary state covariance ``X`` of a stable loop."""
        rms_A = float(np.sqrt(max((C_A @ X @ C_A.T)[0, 0], 0.0)))
        rms_V = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", C_V, X, C_V), 0.0))
        return cls(True, rms_A, rms_V)

    @classmethod
    def unstable(cls, n_patches: int) -> Statistics:
        """An unstable loop's: no stationary statistics (inf)."""
        return cls(False, np.inf, np.full(n_patches, np.inf))


def statistics(loop: ClosedLoop) -> Statistics:
    """rms displacement at A and rms voltage of each patch from the Lyapunov equation."""
    if not loop.stable:
        return Statistics.unstable(loop.C_V.shape[0])
    X = scipy.linalg.solve_continuous_lyapunov(loop.A, -loop.B_w @ loop.B_w.T)
    return Statistics.of_covariance(X, loop.C_A, loop.C_V)


def loop_frequency_response(plant: Plant, controller: Controller, omega: np.ndarray) -> np.ndarray:
    """M(i w) = K(i w) G(i w) (n_u x n_u), the loop broken at the voltages: V = M V_in."""
    C = measurement(plant, controller)
    n = plant.n_states
    out = []
    for w in omega:
        G = C @ np.linalg.solve(1j * w * np.eye(n) - plant.A, plant.B_u)
        Kc = controller.Dc.astype(complex)
        if controller.Ac.shape[0]:
            nc = controller.Ac.shape[0]
            Kc = Kc + controller.Cc @ np.linalg.solve(
                1j * w * np.eye(nc) - controller.Ac, controller.Bc
            )
        out.append(Kc @ G)
    return np.array(out)


def delay_margin(plant: Plant, controller: Controller, omega: np.ndarray | None = None) -> float:
    """Largest pure delay tau in the loop (all channels) that keeps the closed loop stable (s).

    With a delay, the closed loop's characteristic equation is det(I - e^{-i w tau} M(i w)) = 0,
    i.e. e^{i w tau} = mu for an eigenvalue mu of M(i w) with |mu| = 1. Eigenvalue loci are
    followed over a log frequency grid by nearest-neighbour matching; each crossing of |mu| = 1
    gives tau = angle(mu) / w (taken in (0, 2 pi / w]); the margin is the smallest. inf when no
    locus reaches |mu| = 1; 0 when the delay-free loop is already unstable.
    """
    if not close_loop(plant, controller).stable:
        return 0.0
    if omega is None:
        f_max = max(plant.freq_hz.max(), 1.0)
        omega = 2 * np.pi * np.geomspace(1e-2, 40 * f_max, 3000)
    M = loop_frequency_response(plant, controller, omega)
    mu_prev = np.linalg.eigvals(M[0])
    best = np.inf
    for k in range(1, len(omega)):
        mu = np.linalg.eigvals(M[k])
        # nearest-neighbour continuation of the loci
        order = np.argmin(np.abs(mu[None, :] - mu_prev[:, None]), axis=1)
        if len(set(order)) == len(order):
            mu = mu[order]
        for a, b in zip(mu_prev, mu):
            if (abs(a) - 1) * (abs(b) - 1) <= 0 and abs(a) != abs(b):
                t = (1 - abs(a)) / (abs(b) - abs(a))
                w = omega[k - 1] + t * (omega[k] - omega[k - 1])
                z = a + t * (b - a)
                phase = np.angle(z) % (2 * np.pi)
                tau = (phase if phase > 0 else 2 * np.pi) / w
                best = min(best, tau)
        mu_prev = mu
    return float(best)
