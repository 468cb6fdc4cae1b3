"""Exact discretisation of continuous-time state spaces with deterministic and white-noise inputs.

- Zero-order hold for inputs held over a sample: x_{k+1} = Phi x_k + Gamma u_k,
  Phi = e^{A dt}, Gamma = int_0^dt e^{A t} dt B (one matrix exponential of an augmented matrix).
- Unit-intensity white noise w (E[w(t) w(tau)^T] = I delta(t - tau)): the sampled state obeys
  x_{k+1} = Phi x_k + v_k with E[v v^T] = Q_d = int_0^dt e^{A t} B B^T e^{A^T t} dt, computed by
  Van Loan's method (C. F. Van Loan, IEEE Trans. Autom. Control 23, 1978).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of the zero-order-hold discretisation."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def noise_covariance(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Q_d) for unit white noise through B, by Van Loan's block exponential."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
    E = scipy.linalg.expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


def noise_factor(Qd: np.ndarray) -> np.ndarray:
    """L with L L^T = Q_d (symmetric square root, robust to a semi-definite Q_d)."""
    w, V = np.linalg.eigh(Qd)
    return V * np.sqrt(np.maximum(w, 0.0))


def sampled_dynamics(
    A: np.ndarray, B_u: np.ndarray, B_w: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, Gamma, L) of a plant x' = A x + B_u u + B_w w sampled at ``dt``: the ZOH of u and
    the factor L L^T = Q_d of the unit white noise's increments."""
    Phi, Gamma = zoh(A, B_u, dt)
    _, Qd = noise_covariance(A, B_w, dt)
    return Phi, Gamma, noise_factor(Qd)


_LAST: list = []  # (plant, dt, dynamics) of the last call: a design sweep asks for one plant


def plant_dynamics(plant, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`sampled_dynamics` of a plant with ``A``, ``B_u``, ``B_w`` (a
    ``control_design.plant.Plant``), the last one kept: the designs of a tuning sweep and the
    loops judging them share one ZOH and one Van Loan exponential."""
    if not (_LAST and _LAST[0] is plant and _LAST[1] == dt):
        _LAST[:] = [plant, dt, sampled_dynamics(plant.A, plant.B_u, plant.B_w, dt)]
    return _LAST[2]
