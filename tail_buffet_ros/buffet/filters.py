"""Rational colorizing filters of the POD modes and their state space (Eqs. 40-53).

For each retained mode, a stable H_i(s) = b_i(s) / a_i(s) (a_i monic of degree n, b_i an N-vector
of polynomials of degree n - 1) with H_i(i w) H_i(i w)^* ~ Psi_i lambda_i Psi_i^* (Eq. 44). Written
by hand (no kept library fits a vector spectral factor):

1. Scalar spectral factor: a stable, minimum-phase h_i(s) = beta(s) / a_i(s) with
   |h_i(i w)|^2 ~ lambda_i(w), fitted in log magnitude by nonlinear least squares over
   second-order sections with positive coefficients (stable and minimum phase by construction).
2. G_i = Psi_i sqrt(lambda_i) is a factor of the target up to a phase e^{i phi(w)} per frequency;
   it starts with the phase of h_i on its dominant component. With a_i fixed, the numerators b_i
   are linear least squares in G_i; then phi is re-aligned to the fit (phi = arg(G^* H), exactly
   the freedom H H^* cannot see) and the two steps repeat. Each mode thereby picks the phase that a
   causal rational filter can follow (e.g. convective delays between key points).

State space (Eqs. 45-53): A_i in companion form, B_i = [0 ... 0 1]^T, C_i = [b^(n) ... b^(1)];
block-diagonal over the modes; white-noise input of unit intensity, E[w(t) w(tau)^T] = I delta.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .pod import PODModes

#: Residual evaluations per parameter of the spectral-factor fit: it converges in a few tens;
#: beyond that it only creeps along the boundary where two real poles merge, for no gain.
MAX_NFEV = 25
# |theta| bound of a factor's coefficients exp(theta) (s in units of the band's top): a trial
# step of the fit beyond it would overflow the polynomials (and is never a solution).
THETA_MAX = 30.0


@dataclass(frozen=True)
class BuffetFilter:
    """Stable rational filters of the retained POD modes and their realisation (Eq. 48).

    Attributes
    ----------
    denominators : (n_modes, n + 1) monic a_i, highest power first
    numerators : (n_modes, N, n) b_i, highest power first
    A_w, B_w, C_w : state space from unit white noise W_w (n_modes) to the loads F_bs (N)
    """

    denominators: np.ndarray
    numerators: np.ndarray
    A_w: np.ndarray
    B_w: np.ndarray
    C_w: np.ndarray

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The polynomials (what defines the filters; the cache's entry)."""
        return {"denominators": self.denominators, "numerators": self.numerators}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> BuffetFilter:
        """Inverse of :meth:`to_arrays` (the state space realised again)."""
        return realise(a["denominators"], a["numerators"])

    def frequency_response(self, omega: np.ndarray) -> np.ndarray:
        """H(i w) (n_omega, N, n_modes)."""
        s = 1j * np.asarray(omega)
        den = np.array([np.polyval(a, s) for a in self.denominators]).T  # (n_w, m)
        num = np.stack(
            [np.stack([np.polyval(b, s) for b in modes_b], axis=1) for modes_b in self.numerators],
            axis=2,
        )  # (n_w, N, m)
        return num / den[:, None, :]

    def cross_spectrum(self, omega: np.ndarray) -> np.ndarray:
        """H(i w) H(i w)^* (n_omega, N, N)."""
        H = self.frequency_response(omega)
        return np.einsum("kim,kjm->kij", H, H.conj())

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of A_w."""
        return np.linalg.eigvals(self.A_w)

    def scaled(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The same filters in diagonally scaled companion coordinates, for numerical work.

        The companion form of Eqs. (45)-(47) has entries from 1 to w^n (about 1e12 here), which
        ruins Riccati and Lyapunov solutions of the plant. Scaling the states of each block by
        x_j / w_i^j (w_i = |a_i(0)|^(1/n), the geometric mean of its pole magnitudes) is a
        similarity transform: same transfer function, entries of order w_i. A common factor per
        block then balances the sizes of its input and output matrices.
        """
        n = self.denominators.shape[1] - 1
        d = np.concatenate([np.abs(a[-1]) ** (-np.arange(n) / n) for a in self.denominators])
        B, C = d[:, None] * self.B_w, self.C_w / d[None, :]
        blocks = np.arange(len(d)) // n
        g = np.array(
            [
                np.sqrt(np.abs(C[:, blocks == i]).max() / np.abs(B[blocks == i]).max())
                for i in range(len(self.denominators))
            ]
        )[blocks]
        return d[:, None] * self.A_w / d[None, :], g[:, None] * B, C / g[None, :]


def _sections(theta: np.ndarray, degree: int) -> np.ndarray:
    """Monic polynomial of ``degree`` from positive coefficients exp(theta) of its factors.

    Second-order factors s^2 + c1 s + c0 (and one s + c for odd degree): all roots in the left
    half plane for any real theta.
    """
    c = np.exp(np.clip(theta, -THETA_MAX, THETA_MAX))
    poly = np.ones(1)
    for k in range(degree // 2):
        poly = np.convolve(poly, [1.0, c[2 * k], c[2 * k + 1]])
    if degree % 2:
        poly = np.convolve(poly, [1.0, c[-1]])
    return poly


def _log_sections_jacobian(theta: np.ndarray, degree: int, s: np.ndarray) -> np.ndarray:
    """d log|poly(s)|^2 / d theta of :func:`_sections` (len(s), len(theta)): the factor of
    c = exp(theta_k) contributes 2 Re(c s^j / factor(s)), j its power of s."""
    c = np.exp(np.clip(theta, -THETA_MAX, THETA_MAX))
    J = np.empty((len(s), len(theta)))
    for k in range(degree // 2):
        factor = s * s + c[2 * k] * s + c[2 * k + 1]
        J[:, 2 * k] = 2 * np.real(c[2 * k] * s / factor)
        J[:, 2 * k + 1] = 2 * np.real(c[2 * k + 1] / factor)
    if degree % 2:
        J[:, -1] = 2 * np.real(c[-1] / (s + c[-1]))
    return J * (np.abs(theta) < THETA_MAX)[None, :]  # flat where clipped


def _ladder_theta(degree: int, freqs: np.ndarray) -> np.ndarray:
    """theta of :func:`_sections` placing sections (damping 0.5) at ``freqs`` (cycled)."""
    theta = []
    for k in range(degree // 2):
        w = freqs[k % len(freqs)]
        theta += [np.log(w), np.log(w * w)]
    if degree % 2:
        theta.append(np.log(freqs[-1]))
    return np.array(theta)


def fit_spectral_factor(
    omega: np.ndarray, power: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Stable minimum-phase (beta, a), deg a = n (monic), deg beta = n - 1, |beta/a|^2 ~ power.

    Log-magnitude least squares, weighted towards the energetic part of the band; the start puts
    the poles and zeros on a geometric ladder over the band.
    """
    s = 1j * omega
    keep = power > 0
    log_p = np.log(np.where(keep, power, power[keep].min()))
    weight = np.sqrt(power / power.max()) + 0.05
    ladder = np.geomspace(omega.min(), omega.max(), 2 * n + 1)[1::2]
    den0 = _ladder_theta(n, ladder[1::2] if n > 1 else ladder)
    num0 = _ladder_theta(n - 1, ladder[0::2])

    def model(p):
        den = _sections(p[:n], n)
        num = _sections(p[n : 2 * n - 1], n - 1) if n > 1 else np.ones(1)
        return np.exp(p[-1]) * num, den

    def residual(p):
        num, den = model(p)
        mag2 = np.abs(np.polyval(num, s) / np.polyval(den, s)) ** 2
        return weight * (np.log(np.maximum(mag2, 1e-300)) - log_p)

    def jacobian(p):  # analytic: finite differences took 7 residuals per step
        J = np.empty((len(s), len(p)))
        J[:, :n] = -_log_sections_jacobian(p[:n], n, s)
        J[:, n : 2 * n - 1] = _log_sections_jacobian(p[n : 2 * n - 1], n - 1, s)
        J[:, -1] = 2.0
        num, den = model(p)
        floored = np.abs(np.polyval(num, s) / np.polyval(den, s)) ** 2 < 1e-300
        J[floored] = 0.0
        return weight[:, None] * J

    p0 = np.concatenate([den0, num0, [0.0]])
    num, den = model(p0)
    p0[-1] = 0.5 * np.median(log_p - np.log(np.abs(np.polyval(num, s) / np.polyval(den, s)) ** 2))
    from scipy.optimize import least_squares  # here: cached filters never need it

    sol = least_squares(
        residual,
        p0,
        jac=jacobian,
        method="lm",
        xtol=1e-8,
        ftol=1e-8,
        max_nfev=MAX_NFEV * len(p0),
    )
    return model(sol.x)


def _numerators(s: np.ndarray, G: np.ndarray, a: np.ndarray, n: int) -> np.ndarray:
    """Least-squares numerators for a fixed denominator: b_j(s) / a(s) ~ G_j(s)."""
    powers = s[:, None] ** np.arange(n - 1, -1, -1)[None, :] / np.polyval(a, s)[:, None]
    P = np.vstack([powers.real, powers.imag])
    T = np.vstack([G.real, G.imag])
    coef, *_ = np.linalg.lstsq(P, T, rcond=None)
    return coef.T


def fit_mode_filter(
    omega: np.ndarray, G: np.ndarray, n: int, iterations: int = 30
) -> tuple[np.ndarray, np.ndarray]:
    """Stable (a, b) with b(i w)/a(i w) ~ G(w) up to a per-frequency phase (module docstring).

    The fit runs in s / w0 (w0: the top of the band) for conditioning and is scaled back.
    """
    w0 = float(np.max(omega))
    x = omega / w0
    s = 1j * x
    beta, a = fit_spectral_factor(x, np.sum(np.abs(G) ** 2, axis=1), n)
    a = _poles_in_band(a, float(np.min(x)))
    ref = np.argmax(np.sum(np.abs(G) ** 2, axis=0))
    h_phase = np.angle(np.polyval(beta, s) / np.polyval(a, s))
    G = G * np.exp(1j * (h_phase - np.angle(G[:, ref])))[:, None]
    best = None
    for _ in range(iterations):
        b = _numerators(s, G, a, n)
        H = np.array([np.polyval(bj, s) for bj in b]).T / np.polyval(a, s)[:, None]
        err = _rank1_error(H, G)
        if best is not None and err > best[0] * (1 - 1e-6):
            break
        best = (err, b)
        G = G * np.exp(1j * np.angle(np.einsum("kj,kj->k", G.conj(), H)))[:, None]
    b = best[1]
    a = a * w0 ** np.arange(n + 1)  # a(s) = w0^n a~(s / w0), monic
    b = b * w0 ** np.arange(1, n + 1)[None, :]  # b(s) = w0^n b~(s / w0)
    return a, b


def _poles_in_band(a: np.ndarray, x_lo: float) -> np.ndarray:
    """``a`` with every root slower than ``x_lo`` (the band's bottom) moved out to it, its
    damping kept (the numerators are fitted to the result afterwards). Below the band the fit
    has no data: a pole it leaves there, with a zero cancelling it in the band, is a nearly
    marginal state of the plant that no control can move (the default tail at 45 m/s: one at
    -0.014 rad/s, 1/220 of the band's bottom; the closed loop's slowest eigenvalue then)."""
    roots = np.roots(a)
    slow = np.abs(roots) < x_lo
    if not slow.any():
        return a
    roots[slow] *= x_lo / np.abs(roots[slow])
    return np.real(np.poly(roots))


def _rank1_error(H: np.ndarray, G: np.ndarray) -> float:
    """||H H^* - G G^*||_F / ||G G^*||_F over frequency, via the rank-1 identity."""
    hh = np.sum(np.abs(H) ** 2, axis=1)
    gg = np.sum(np.abs(G) ** 2, axis=1)
    cross = np.abs(np.einsum("kj,kj->k", G.conj(), H)) ** 2
    # >= 0 exactly; rounding makes it slightly negative for an exact fit (a coherent white load)
    return float(np.sqrt(max(np.sum(hh**2 + gg**2 - 2 * cross), 0.0) / np.sum(gg**2)))


def companion_realisation(
    a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_i, B_i, C_i) of Eqs. (46)-(47) for a monic a (degree n) and numerators b (N x n)."""
    n = len(a) - 1
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -a[1:][::-1]  # -a^(n) ... -a^(1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    C = b[:, ::-1]  # [b^(n) ... b^(1)]
    return A, B, C


def realise(denominators: np.ndarray, numerators: np.ndarray) -> BuffetFilter:
    """Block-diagonal state space of Eqs. (48)-(53) from the filters' polynomials."""
    blocks = [companion_realisation(a, b) for a, b in zip(denominators, numerators)]
    return BuffetFilter(
        denominators=np.asarray(denominators),
        numerators=np.asarray(numerators),
        A_w=scipy.linalg.block_diag(*[blk[0] for blk in blocks]),
        B_w=scipy.linalg.block_diag(*[blk[1] for blk in blocks]),
        C_w=np.hstack([blk[2] for blk in blocks]),
    )


def fit_filters(modes: PODModes, order: int) -> BuffetFilter:
    """Colorizing filters of every retained mode, realised as Eqs. (48)-(53)."""
    fits = [
        fit_mode_filter(
            modes.omega, modes.vectors[:, :, i] * np.sqrt(modes.eigenvalues[:, i])[:, None], order
        )
        for i in range(modes.n_modes)
    ]
    return realise(np.array([a for a, _ in fits]), np.array([b for _, b in fits]))


def psd_error(target: np.ndarray, fitted: np.ndarray) -> float:
    """Weighted relative Frobenius error over the band: sqrt(sum ||fit - S||^2 / sum ||S||^2).

    Uniform weight per frequency sample of the (uniform) band grid.
    """
    return float(np.sqrt(np.sum(np.abs(fitted - target) ** 2) / np.sum(np.abs(target) ** 2)))
