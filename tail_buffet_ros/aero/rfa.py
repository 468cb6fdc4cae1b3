"""Rational function approximation of tabulated GAFs: Karpel's minimum state and Roger's method.

Both are returned in the minimum-state form of Eq. (21), s = i k (reduced Laplace variable):

    Q(s) ~ A0 + A1 s + A2 s^2 + D (I s - R)^-1 E s,        R = diag(-gamma), gamma > 0.

Minimum state (Karpel 1982; Tiffany & Adams, NASA TP-2776, 1988): D (n x m), E (m x n), m lag
states in all. Roger: one n x n matrix per lag root, i.e. D = [A_3 ... A_{m+2}], E = [I; ...; I],
R = blockdiag(-gamma_l I), m n states. Written by hand: no maintained library offers either fit.

Fit: entry weights W_ij = 1 / max(max_l |Q_ij(k_l)|, 0.01 max|Q|) (each entry relative to its own
size, small entries floored); error = ||W o (Q_fit - Q)||_F / ||W o Q||_F over the table. With
``match_k0`` A0 is the steady matrix Q(0), so the approximation is exact at k = 0. Minimum state:
Roger start (rank-1 split of its lag matrices), alternating least squares for D and E, then a
joint Levenberg-Marquardt step on all coefficients and the log roots with an analytic Jacobian.
Roger: the linear least squares for fixed roots, roots optimised by variable projection.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .gaf import GAFTable


#: Lag roots are kept within these multiples of k_max: roots far above the band add stiff poles
#: ((V / b_R) gamma) to the state space while acting only as extra damping terms A1.
ROOT_BOUNDS = np.array([1e-3, 2.0])
FIT_TOL = 1e-9
MAX_NFEV = 80


@dataclass(frozen=True)
class RationalApproximation:
    """Coefficients of Eq. (21) and the fit error; see the module docstring."""

    method: str
    A0: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    D: np.ndarray
    E: np.ndarray
    R: np.ndarray
    n_lag: int
    rel_error: float

    @property
    def n_states(self) -> int:
        """Number of aerodynamic lag states in the state space."""
        return len(self.R)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The fit as named arrays (the cache's entry)."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> RationalApproximation:
        """Inverse of :meth:`to_arrays`."""
        return cls(
            method=str(a["method"]),
            n_lag=int(a["n_lag"]),
            rel_error=float(a["rel_error"]),
            **{k: a[k] for k in ("A0", "A1", "A2", "D", "E", "R")},
        )

    def evaluate(self, k: np.ndarray) -> np.ndarray:
        """Q(i k) of the approximation, (n_k, n, n) complex."""
        s = 1j * np.asarray(k, dtype=float)
        lag = s[:, None] / (s[:, None] - self.R[None, :])  # (n_k, m)
        return (
            self.A0[None]
            + s[:, None, None] * self.A1
            + (s**2)[:, None, None] * self.A2
            + np.einsum("im,lm,mj->lij", self.D, lag, self.E)
        )


def entry_weights(Q: np.ndarray) -> np.ndarray:
    """W_ij of the module docstring."""
    peak = np.abs(Q).max(axis=0)
    return 1.0 / np.maximum(peak, 0.01 * peak.max())


def weighted_error(fit: np.ndarray, Q: np.ndarray, W: np.ndarray) -> float:
    """||W o (fit - Q)||_F / ||W o Q||_F over all frequencies."""
    return float(np.linalg.norm(W * (fit - Q)) / np.linalg.norm(W * Q))


def _initial_roots(k: np.ndarray, m: int) -> np.ndarray:
    """Lag roots spread over the tabulated band (geometric between 0.1 and 1.2 k_max)."""
    return np.geomspace(0.1, 1.2, m) * k.max() if m > 1 else np.array([0.5 * k.max()])


def _roger_solve(k: np.ndarray, Q: np.ndarray, gamma: np.ndarray, A0: np.ndarray | None):
    """Least squares of Roger's form for fixed roots; returns (A0, A1, A2, lag matrices)."""
    s = 1j * k
    cols = [s, s**2] + [s / (s + g) for g in gamma]
    if A0 is None:
        cols = [np.ones_like(s)] + cols
        target = Q
    else:
        target = Q - A0[None]
    X = np.array(cols).T  # (L, p)
    X_ri = np.vstack([X.real, X.imag])
    n = Q.shape[1]
    T = target.reshape(len(k), n * n)
    T_ri = np.vstack([T.real, T.imag])
    coef, *_ = np.linalg.lstsq(X_ri, T_ri, rcond=None)
    coef = coef.reshape(len(cols), n, n)
    if A0 is None:
        A0, coef = coef[0], coef[1:]
    return A0, coef[0], coef[1], coef[2:]


def _roger_form(A0, A1, A2, lags, gamma, error: float = np.nan) -> RationalApproximation:
    """Roger's lag matrices written in the minimum-state form (D = [A_3 ...], E = [I; ...])."""
    n, m = A0.shape[0], len(gamma)
    D = np.hstack(list(lags)) if m else np.zeros((n, 0))
    E = np.vstack([np.eye(n)] * m) if m else np.zeros((0, n))
    return RationalApproximation(
        method="roger",
        A0=A0,
        A1=A1,
        A2=A2,
        D=D,
        E=E,
        R=-np.repeat(gamma, n),
        n_lag=m,
        rel_error=error,
    )


def _fit_data(table: GAFTable, match_k0: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Frequencies and matrices to fit, and A0 when it is fixed to Q(0)."""
    if match_k0:
        return table.k, table.Q, table.Q0
    return np.concatenate([[0.0], table.k]), np.concatenate([table.Q0[None], table.Q]), None


def fit_roger(table: GAFTable, n_lag: int, match_k0: bool = True) -> RationalApproximation:
    """Roger's approximation with ``n_lag`` lag roots (n_lag * n states), roots optimised."""
    from scipy.optimize import least_squares  # here: a cached fit needs none of scipy.optimize

    W = entry_weights(table.Q)
    k_fit, Q_fit, A0 = _fit_data(table, match_k0)

    def approximation(log_gamma: np.ndarray) -> RationalApproximation:
        gamma = np.exp(log_gamma)
        return _roger_form(*_roger_solve(k_fit, Q_fit, gamma, A0), gamma)

    def residual(log_gamma: np.ndarray) -> np.ndarray:
        diff = W * (approximation(log_gamma).evaluate(table.k) - table.Q)
        return np.concatenate([diff.real.ravel(), diff.imag.ravel()])

    bounds = np.log(ROOT_BOUNDS * table.k.max())
    sol = least_squares(
        residual,
        np.log(_initial_roots(table.k, n_lag)),
        bounds=tuple(bounds),
        method="trf",
        xtol=FIT_TOL,
        ftol=FIT_TOL,
        max_nfev=MAX_NFEV,
    )
    best = approximation(sol.x)
    gamma = np.exp(sol.x)
    return _roger_form(
        best.A0,
        best.A1,
        best.A2,
        np.split(best.D, n_lag, axis=1),
        gamma,
        weighted_error(best.evaluate(table.k), table.Q, W),
    )


class _MinimumStateProblem:
    """Variable-projection least squares of the minimum-state fit over (D, E, log gamma).

    For fixed (D, E, gamma) the remaining coefficients (A1, A2, and A0 unless matched) enter
    linearly with the same regressors [1, s, s^2] for every entry, so they are projected out:
    r = P_perp W o (Q - A0 - D lag E), with Kaufman's approximate Jacobian -P_perp W o dM/dtheta
    (Golub & Pereyra 2003). This shrinks the nonlinear problem to n m + m n + m unknowns.
    """

    def __init__(self, k: np.ndarray, Q: np.ndarray, W: np.ndarray, A0: np.ndarray | None, m: int):
        self.s = 1j * k
        self.Q, self.W, self.A0_fixed, self.m = Q, W, A0, m
        self.n = Q.shape[1]
        s = self.s
        regressors = ([np.ones_like(s)] if A0 is None else []) + [s, s**2]
        B = np.array(regressors).T
        self.B = np.vstack([B.real, B.imag])  # (2L, nb)
        self.B_pinv = np.linalg.pinv(self.B)
        self.P_perp = np.eye(len(self.B)) - self.B @ self.B_pinv
        self.target = Q if A0 is None else Q - A0[None]

    def unpack(self, p: np.ndarray):
        n, m = self.n, self.m
        return p[: n * m].reshape(n, m), p[n * m : 2 * n * m].reshape(m, n), p[2 * n * m :]

    @staticmethod
    def pack(D: np.ndarray, E: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        return np.concatenate([D.ravel(), E.ravel(), np.log(gamma)])

    def _stack(self, z: np.ndarray) -> np.ndarray:
        """(L, ...) complex -> (2L, ...) real."""
        return np.concatenate([z.real, z.imag], axis=0)

    def _lag(self, log_gamma: np.ndarray) -> np.ndarray:
        return self.s[:, None] / (self.s[:, None] + np.exp(log_gamma)[None, :])

    def remainder(self, p: np.ndarray) -> np.ndarray:
        """(2L, n*n) real: Q - A0 - D lag E, stacked, before the weights and the projection."""
        D, E, lg = self.unpack(p)
        L = len(self.s)
        lagged = np.einsum("im,lm,mj->lij", D, self._lag(lg), E)
        return self._stack((self.target - lagged).reshape(L, -1))

    def residual(self, p: np.ndarray) -> np.ndarray:
        return (self.P_perp @ (self.remainder(p) * self.W.ravel()[None])).ravel()

    def jacobian(self, p: np.ndarray) -> np.ndarray:
        D, E, lg = self.unpack(p)
        s, n, m = self.s, self.n, self.m
        L = len(s)
        gamma = np.exp(lg)
        lag = self._lag(lg)
        dlag = -s[:, None] * gamma[None, :] / (s[:, None] + gamma[None, :]) ** 2
        eye = np.eye(n)
        dD = np.einsum("ic,la,aj->lijca", eye, lag, E).reshape(L, n * n, n * m)
        dE = np.einsum("ia,la,jc->lijac", D, lag, eye).reshape(L, n * n, m * n)
        dG = np.einsum("ia,la,aj->lija", D, dlag, E).reshape(L, n * n, m)
        J = -self._stack(np.concatenate([dD, dE, dG], axis=2)) * self.W.ravel()[None, :, None]
        J = np.einsum("ab,bkp->akp", self.P_perp, J)
        return J.reshape(2 * L * n * n, -1)

    def linear_coefficients(self, p: np.ndarray) -> list[np.ndarray]:
        """The projected-out coefficients [A0,] A1, A2 for the final (D, E, gamma)."""
        coef = self.B_pinv @ self.remainder(p)
        return [c.reshape(self.n, self.n) for c in coef]


def _alternate_DE(k, Q, W, A0_fixed, gamma, D, E, sweeps: int):
    """Alternating linear least squares: E (and A's) for fixed D, then D for fixed E."""
    s = 1j * k
    lag = s[:, None] / (s[:, None] + gamma[None, :])  # (L, m)
    n, m = Q.shape[1], len(gamma)
    base = [np.ones_like(s)] if A0_fixed is None else []
    base += [s, s**2]
    target = Q if A0_fixed is None else Q - A0_fixed[None]
    nb = len(base)
    for _ in range(sweeps):
        # Column j: Q_.j(l) = sum_b base_b(l) X_b,.j + D diag(lag_l) E_.j   (rows weighted by W_.j)
        Xs = np.zeros((nb, n, n))
        for j in range(n):
            w = W[:, j]
            cols = [np.kron(b[:, None], np.diag(w)) for b in base]  # (L n, n) each
            cols.append((lag[:, None, :] * D[None]).reshape(-1, m) * np.tile(w, len(s))[:, None])
            X = np.hstack(cols)
            y = (target[:, :, j] * w[None]).ravel()
            sol, *_ = np.linalg.lstsq(
                np.vstack([X.real, X.imag]), np.concatenate([y.real, y.imag]), rcond=None
            )
            Xs[:, :, j] = sol[: nb * n].reshape(nb, n)
            E[:, j] = sol[nb * n :]
        # Row i: Q_i.(l) = sum_b base_b(l) X_b,i. + D_i. diag(lag_l) E
        for i in range(n):
            w = W[i, :]
            cols = [np.kron(b[:, None], np.diag(w)) for b in base]
            cols.append((lag[:, None, :] * E.T[None]).reshape(-1, m) * np.tile(w, len(s))[:, None])
            X = np.hstack(cols)
            y = (target[:, i, :] * w[None]).ravel()
            sol, *_ = np.linalg.lstsq(
                np.vstack([X.real, X.imag]), np.concatenate([y.real, y.imag]), rcond=None
            )
            Xs[:, i, :] = sol[: nb * n].reshape(nb, n)
            D[i, :] = sol[nb * n :]
    A0 = Xs[0] if A0_fixed is None else A0_fixed
    return A0, Xs[-2], Xs[-1], D, E


def fit_minimum_state(table: GAFTable, n_lag: int, match_k0: bool = True) -> RationalApproximation:
    """Karpel's minimum-state approximation with ``n_lag`` lag states (see module docstring)."""
    from scipy.optimize import least_squares  # here: a cached fit needs none of scipy.optimize

    W = entry_weights(table.Q)
    k_fit, Q_fit, A0_fixed = _fit_data(table, match_k0)
    n = table.n_modes
    gamma = _initial_roots(table.k, n_lag)
    _, _, _, lags = _roger_solve(k_fit, Q_fit, gamma, A0_fixed)
    D, E = np.zeros((n, n_lag)), np.zeros((n_lag, n))
    for a, lag_matrix in enumerate(lags):  # rank-1 split of Roger's lag matrices
        u, sv, vt = np.linalg.svd(lag_matrix)
        D[:, a], E[a, :] = u[:, 0] * np.sqrt(sv[0]), vt[0] * np.sqrt(sv[0])
    _, _, _, D, E = _alternate_DE(k_fit, Q_fit, W, A0_fixed, gamma, D, E, sweeps=3)
    problem = _MinimumStateProblem(k_fit, Q_fit, W, A0_fixed, n_lag)
    p0 = problem.pack(D, E, gamma)
    lower, upper = np.full(p0.shape, -np.inf), np.full(p0.shape, np.inf)
    lower[-n_lag:], upper[-n_lag:] = np.log(ROOT_BOUNDS * table.k.max())
    p0[-n_lag:] = np.clip(p0[-n_lag:], lower[-n_lag:] + 1e-9, upper[-n_lag:] - 1e-9)
    sol = least_squares(
        problem.residual,
        p0,
        jac=problem.jacobian,
        bounds=(lower, upper),
        method="trf",
        x_scale="jac",
        ftol=FIT_TOL,
        xtol=FIT_TOL,
        max_nfev=MAX_NFEV,
    )
    D, E, lg = problem.unpack(sol.x)
    linear = problem.linear_coefficients(sol.x)
    A0 = A0_fixed if A0_fixed is not None else linear.pop(0)
    A1, A2 = linear
    approx = RationalApproximation(
        method="minimum_state",
        A0=A0,
        A1=A1,
        A2=A2,
        D=D,
        E=E,
        R=-np.exp(lg),
        n_lag=n_lag,
        rel_error=np.nan,
    )
    error = weighted_error(approx.evaluate(table.k), table.Q, W)
    return dataclasses.replace(approx, rel_error=error)


def fit_rfa(
    table: GAFTable, method: str, n_lag: int, match_k0: bool = True
) -> RationalApproximation:
    """Fit the configured method."""
    if method == "minimum_state":
        return fit_minimum_state(table, n_lag, match_k0)
    if method == "roger":
        return fit_roger(table, n_lag, match_k0)
    raise ValueError(f"rfa method {method!r}; allowed: 'minimum_state', 'roger'")
