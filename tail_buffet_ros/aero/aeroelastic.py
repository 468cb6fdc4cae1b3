"""Open-loop aeroelastic state space (Eqs. 23-30), stability sweep, flutter, divergence, p-k.

X_a = [q, q', q_a],   X_a' = A_a X_a + B_a V_con + D_a F_bs                          (Eq. 27)

M_bar = M - q_d (b_R/V)^2 A2,  C_bar = C - q_d (b_R/V) A1,  K_bar = K - q_d A0      (Eqs. 24-25)
A_a = [[0, I, 0], [-M_bar^-1 K_bar, -M_bar^-1 C_bar, q_d M_bar^-1 D],
       [0, E, (V/b_R) R]]                                                          (Eq. 28)
B_a = [0; -M_bar^-1 B_piezo; 0],  D_a = [0; M_bar^-1; 0]                           (Eq. 29)

p-k on the tabulated Q(k) = Q_R + i Q_I of Eq. (20) (no fit), k = Im(p) b_R / V:
[p^2 M + p (C - q_d (b_R/V) Q_I(k) / k) + K - q_d Q_R(k)] x = 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..io import cache
from ..structure.modal import ModalModel
from .gaf import GAFTable
from .rfa import RationalApproximation

#: Bump when the sweep or the p-k method changes, so their cached results are not reused.


@dataclass(frozen=True)
class AeroelasticSystem:
    """Eq. (27) at one flight condition, with the output rows of the modal model.

    Attributes
    ----------
    A : (2n + m, 2n + m); B_V : (2n + m, n_patches), per volt; B_F : (2n + m, n), per modal force
    C_sensor : (n_sensors, 2n + m), z-velocities; C_monitor : (1, 2n + m), z-displacement at A
    airspeed, q_dyn : m/s, Pa
    """

    A: np.ndarray
    B_V: np.ndarray
    B_F: np.ndarray
    C_sensor: np.ndarray
    C_monitor: np.ndarray
    airspeed: float
    q_dyn: float
    n_modes: int
    n_lag_states: int

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A_a (1/s)."""
        return np.linalg.eigvals(self.A)


def aeroelastic_state_space(
    modal: ModalModel,
    rfa: RationalApproximation,
    airspeed: float,
    air_density: float,
    b_ref: float,
) -> AeroelasticSystem:
    """Assemble Eqs. (23)-(30) for the modal model and a rational approximation at ``airspeed``."""
    n, m = modal.n_modes, rfa.n_states
    if rfa.A0.shape != (n, n):
        raise ValueError(f"RFA has {rfa.A0.shape[0]} modes, the modal model {n}")
    V = float(airspeed)
    q = 0.5 * air_density * V**2
    tau = b_ref / V
    M_bar = modal.M - q * tau**2 * rfa.A2  # Eq. (24)
    C_bar = modal.C - q * tau * rfa.A1
    K_bar = modal.K - q * rfa.A0  # Eq. (25)
    Minv = np.linalg.inv(M_bar)
    A = np.zeros((2 * n + m, 2 * n + m))
    A[:n, n : 2 * n] = np.eye(n)
    A[n : 2 * n, :n] = -Minv @ K_bar
    A[n : 2 * n, n : 2 * n] = -Minv @ C_bar
    A[n : 2 * n, 2 * n :] = q * Minv @ rfa.D
    A[2 * n :, n : 2 * n] = rfa.E  # Eq. (26)
    A[2 * n :, 2 * n :] = np.diag(rfa.R) / tau
    B_V = np.zeros((2 * n + m, modal.B_piezo.shape[1]))
    B_V[n : 2 * n] = -Minv @ modal.B_piezo
    B_F = np.zeros((2 * n + m, n))
    B_F[n : 2 * n] = Minv
    C_sensor = np.zeros((modal.C_sensor.shape[0], 2 * n + m))
    C_sensor[:, n : 2 * n] = modal.C_sensor
    C_monitor = np.zeros((1, 2 * n + m))
    C_monitor[:, :n] = modal.C_monitor
    return AeroelasticSystem(
        A=A,
        B_V=B_V,
        B_F=B_F,
        C_sensor=C_sensor,
        C_monitor=C_monitor,
        airspeed=V,
        q_dyn=q,
        n_modes=n,
        n_lag_states=m,
    )


@dataclass(frozen=True)
class StabilitySweep:
    """Eigenvalues of A_a over airspeed and the first instabilities found in the sweep."""

    speeds: np.ndarray
    eigenvalues: np.ndarray  # (n_speeds, 2n + m) complex
    flutter_speed: float | None
    flutter_frequency_hz: float | None
    divergence_speed: float | None

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The sweep as named arrays (the cache's entry; None as NaN)."""
        return {
            "speeds": self.speeds,
            "eigenvalues": self.eigenvalues,
            "flutter_speed": _nan_if_none(self.flutter_speed),
            "flutter_frequency_hz": _nan_if_none(self.flutter_frequency_hz),
            "divergence_speed": _nan_if_none(self.divergence_speed),
        }

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> StabilitySweep:
        """Inverse of :meth:`to_arrays`."""
        return cls(
            speeds=a["speeds"],
            eigenvalues=a["eigenvalues"],
            flutter_speed=_none_if_nan(a["flutter_speed"]),
            flutter_frequency_hz=_none_if_nan(a["flutter_frequency_hz"]),
            divergence_speed=_none_if_nan(a["divergence_speed"]),
        )


def _nan_if_none(value: float | None) -> np.ndarray:
    return np.asarray(np.nan if value is None else value, dtype=float)


def _none_if_nan(value: np.ndarray) -> float | None:
    x = float(value)
    return None if np.isnan(x) else x


def _unstable(modal, rfa, V, rho, b_ref) -> tuple[bool, complex | None]:
    lam = aeroelastic_state_space(modal, rfa, V, rho, b_ref).eigenvalues
    worst = lam[np.argmax(lam.real)]
    return bool(worst.real > 0.0), worst


def stability_sweep(
    modal: ModalModel,
    rfa: RationalApproximation,
    air_density: float,
    b_ref: float,
    speeds: np.ndarray,
    tol: float = 1e-3,
    cached: bool = False,
) -> StabilitySweep:
    """Root locus over ``speeds``; the first crossing of Re(lambda) = 0 is refined by bisection
    (``cached``: kept in the cache under a digest of everything it reads).

    A crossing eigenvalue with |Im| below 1e-3 of the retained natural frequencies is a
    divergence (static), otherwise flutter.
    """
    if cached:
        fit = (rfa.A0, rfa.A1, rfa.A2, rfa.D, rfa.E, rfa.R)
        return _cached(
            "sweep",
            StabilitySweep,
            lambda: stability_sweep(modal, rfa, air_density, b_ref, speeds, tol),
            *fit,
            air_density,
            b_ref,
            speeds,
            tol,
            modal=modal,
        )
    eig = np.array(
        [aeroelastic_state_space(modal, rfa, V, air_density, b_ref).eigenvalues for V in speeds]
    )
    unstable = np.max(eig.real, axis=1) > 0.0
    flutter = divergence = freq = None
    if unstable.any():
        i = int(np.argmax(unstable))
        if i == 0:
            raise ValueError(f"A_a is already unstable at the lowest sweep speed {speeds[0]} m/s")
        lo, hi = float(speeds[i - 1]), float(speeds[i])
        while hi - lo > tol * hi:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if _unstable(modal, rfa, mid, air_density, b_ref)[0] else (mid, hi)
        _, worst = _unstable(modal, rfa, hi, air_density, b_ref)
        if abs(worst.imag) < 1e-3 * modal.omega.min():
            divergence = hi
        else:
            flutter, freq = hi, abs(worst.imag) / (2 * np.pi)
    return StabilitySweep(
        speeds=np.asarray(speeds),
        eigenvalues=eig,
        flutter_speed=flutter,
        flutter_frequency_hz=freq,
        divergence_speed=divergence,
    )


def _libraries() -> str:
    """What besides the arguments and the code defines a sweep or p-k result: its libraries."""
    import scipy  # its top level only (the version), not a subpackage

    return f"numpy{np.__version__}|scipy{scipy.__version__}"


def _cached(kind: str, result, compute, *defining, modal: ModalModel):
    """``compute()``'s ``result`` (a class with ``to_arrays``/``from_arrays``) cached under a
    key of the modal model's part in it (its output rows take none), ``defining`` and the
    libraries."""
    key = cache.key(kind, _libraries(), modal.omega, modal.M, modal.C, modal.K, *defining)
    return cache.cached(kind, key, compute, result.to_arrays, result.from_arrays)


def divergence_speed(modal: ModalModel, Q0: np.ndarray, air_density: float) -> float | None:
    """Static divergence from K x = q A0 x: the smallest positive real q, as a speed (m/s)."""
    q = (
        np.linalg.eigvals(np.linalg.solve(Q0, modal.K))
        if np.linalg.cond(Q0) < 1e12
        else np.array([])
    )
    q = q[(np.abs(q.imag) < 1e-9 * np.abs(q)) & (q.real > 0)].real
    return float(np.sqrt(2 * q.min() / air_density)) if q.size else None


@dataclass(frozen=True)
class PKResult:
    """p-k solution: per airspeed and mode the eigenvalue p (1/s); NaN where k leaves the table
    or the frequency match did not converge."""

    speeds: np.ndarray
    p: np.ndarray  # (n_speeds, n_modes) complex
    flutter_speed: float | None
    flutter_mode: int | None
    flutter_frequency_hz: float | None = None

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The solution as named arrays (the cache's entry; None as NaN, a mode's as -1)."""
        return {
            "speeds": self.speeds,
            "p": self.p,
            "flutter_speed": _nan_if_none(self.flutter_speed),
            "flutter_mode": np.asarray(-1 if self.flutter_mode is None else self.flutter_mode),
            "flutter_frequency_hz": _nan_if_none(self.flutter_frequency_hz),
        }

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> PKResult:
        """Inverse of :meth:`to_arrays`."""
        mode = int(a["flutter_mode"])
        return cls(
            speeds=a["speeds"],
            p=a["p"],
            flutter_speed=_none_if_nan(a["flutter_speed"]),
            flutter_mode=None if mode < 0 else mode,
            flutter_frequency_hz=_none_if_nan(a["flutter_frequency_hz"]),
        )


def pk_aerodynamics(table: GAFTable, n: int | None = None) -> Callable[[float], tuple]:
    """The p-k split of the tabulated GAFs: ``split(k) = (Q_R(k), Q_I(k) / k)``, real (n, n).

    Q(k) is a cubic spline in k through Q(0) = Q0 (real) and the table (Eq. 20's Q_uu(M, k) with
    k = omega b_R / V, the table's own b_R). Q_I / k at k -> 0: the spline's own limit, dQ_I/dk at
    k = 0 (the quasi-steady aerodynamic damping, A1 - D R^-1 E for an Eq. 21 fit). On the first
    interval [0, k_1] it is evaluated from that piece's polynomial divided by k analytically
    (its constant term, Im Q0, is zero), so the p-k matrices are continuous in k down to k = 0 and
    an aperiodic root (k = 0) sees the same aerodynamics as an oscillatory one near it; a
    small-k floor would put a step into Q_I / k at the floor instead.
    """
    from scipy.interpolate import CubicSpline  # here: a cached aero stage never needs it

    n = table.n_modes if n is None else n
    k_tab = np.concatenate([[0.0], table.k])
    Q_tab = np.concatenate([table.Q0[None, :n, :n].astype(complex), table.Q[:, :n, :n]])
    c = CubicSpline(k_tab, Q_tab, axis=0).c  # (4, pieces, n, n): c0 s^3 + c1 s^2 + c2 s + c3
    c_first = c[:, 0].imag  # first piece: Im Q = c0 k^3 + c1 k^2 + c2 k (+ 0)
    k1, last_piece = k_tab[1], len(k_tab) - 2

    def split(k: float) -> tuple[np.ndarray, np.ndarray]:
        # The spline's own piece and sum, term by term in the order of scipy's PPoly (0.0 plus
        # powers of s, not Horner): its value to the last bit, without PPoly's call overhead.
        i = min(max(int(np.searchsorted(k_tab, k, side="right")) - 1, 0), last_piece)
        s = k - k_tab[i]
        Q = 0.0 + c[3, i] + c[2, i] * s + c[1, i] * (s * s) + c[0, i] * (s * s * s)
        damping = (c_first[0] * k + c_first[1]) * k + c_first[2] if k < k1 else Q.imag / k
        return Q.real, damping

    return split


def pk_solution(
    modal: ModalModel,
    table: GAFTable,
    air_density: float,
    speeds: np.ndarray,
    max_iter: int = 60,
    tol: float = 1e-8,
    cached: bool = False,
) -> PKResult:
    """p-k method (Hassig 1971; MSC Nastran Aeroelastic Analysis User's Guide, PK method) on the
    tabulated GAFs of Eq. (20), split as Q = Q_R + i Q_I by :func:`pk_aerodynamics`.

    For each mode, p solves the real quadratic eigenproblem

        [p^2 M + p (C - q_d (b_R/V) Q_I(k) / k) + (K - q_d Q_R(k))] x = 0,   k = Im(p) b_R / V,

    i.e. Eq. (21)'s motion-induced force q_d Q(s_bar) q with Q(s_bar) taken as its first-order
    (in Re s_bar) continuation Q_R(k) + (Q_I(k) / k) s_bar from s_bar = i k: the real part acts as
    stiffness, the imaginary part as aerodynamic damping, so the roots come in conjugate pairs,
    match the exact roots of Eq. (27) (for the same aerodynamics) at zero damping and differ from
    them at first order in g = Re(p) b_R / V (the residual -q_d g (Q'(i k) - Q_I(k) / k), nil for
    a Q linear in i k and small at low k). The form this replaced, complex Q(k) in the stiffness,
    continues Q as the constant Q(i k): exact at zero damping too, but its first-order error has
    Q'(i k) instead (measured on the flutter mode at 0.8-0.99 of the flutter speed: 1.7-3.5 times
    p-k's on the default fin on the test grids, 1.0-1.8 times on the HA145E wing), its roots are
    not conjugate pairs, and its frequency is off at second order (one mode with Q = i k d:
    omega^2 = omega_0^2 + sigma^2 instead of - sigma^2), which shows at high damping (that fin's
    flutter mode at 202 m/s: 27 % low; p-k 1.7 % high).

    Per speed and mode: k is iterated (secant on Im(p(k)) b_R / V - k, from the previous speed's
    root, extrapolated linearly in speed) until the frequency matches to ``tol``; the root taken
    at each k is the one nearest the previous iterate (continuation, so a mode keeps its root
    through frequency crossings). A mode whose k leaves the table (k > k_max) or does not match
    in ``max_iter`` steps is NaN at that speed. The flutter speed is the first sign change of
    Re(p) of an oscillatory root, interpolated linearly in speed. ``cached``: kept in the cache
    under a digest of everything it reads.
    """
    if cached:
        gafs = (table.k, table.Q, table.Q0, table.b_ref)
        return _cached(
            "pk",
            PKResult,
            lambda: pk_solution(modal, table, air_density, speeds, max_iter, tol),
            *gafs,
            air_density,
            speeds,
            max_iter,
            tol,
            modal=modal,
        )
    n = modal.n_modes
    split = pk_aerodynamics(table, n)
    b, k_max = table.b_ref, float(table.k[-1])
    neg_Minv = -np.linalg.inv(modal.M)
    speeds = np.asarray(speeds, dtype=float)
    p_all = np.full((len(speeds), n), complex(np.nan, np.nan))
    last = [[] for _ in range(n)]  # (V, p) of each mode's last two converged speeds
    A = np.zeros((2 * n, 2 * n))  # first-order form; only its lower half depends on V and k
    A[:n, n:] = np.eye(n)
    for iv, V in enumerate(speeds):
        q = 0.5 * air_density * V**2
        q_tau = q * (b / V)

        def roots(k: float) -> np.ndarray:
            Q_R, Q_I_k = split(k)
            A[n:, :n] = neg_Minv @ (modal.K - q * Q_R)
            A[n:, n:] = neg_Minv @ (modal.C - q_tau * Q_I_k)
            lam = np.linalg.eigvals(A)
            return lam[lam.imag >= 0]

        for j in range(n):
            p_all[iv, j] = p = _match_frequency(
                roots, _predicted(last[j], V, modal.omega[j]), b / V, k_max, max_iter, tol
            )
            if np.isfinite(p):
                last[j] = (last[j] + [(V, p)])[-2:]
    flutter = mode = freq = None
    # Flutter is an oscillatory root crossing: an aperiodic one (k = 0 in p-k; |Im| below 1e-3
    # of the lowest natural frequency, as in stability_sweep) crossing zero is divergence, the
    # root of K - q_d Q0 that divergence_speed finds.
    oscillatory = np.isfinite(p_all) & (p_all.imag >= 1e-3 * modal.omega.min())
    real = np.where(oscillatory, p_all.real, -np.inf)
    crossing = np.argwhere(real > 0)
    if crossing.size:
        iv, mode = (int(v) for v in crossing[np.argmin(crossing[:, 0])])
        omega = abs(p_all[iv, mode].imag)
        if iv > 0 and np.isfinite(real[iv - 1, mode]):
            r0, r1 = real[iv - 1, mode], real[iv, mode]
            t = -r0 / (r1 - r0)  # linear in speed between the two sweep points
            flutter = float(speeds[iv - 1] + (speeds[iv] - speeds[iv - 1]) * t)
            omega = (1 - t) * abs(p_all[iv - 1, mode].imag) + t * omega
        else:
            flutter = float(speeds[iv])
        freq = float(omega / (2 * np.pi))
    return PKResult(
        speeds=speeds,
        p=p_all,
        flutter_speed=flutter,
        flutter_mode=mode,
        flutter_frequency_hz=freq,
    )


def _predicted(history: list, V: float, omega: float) -> complex:
    """A mode's root at ``V`` from its last converged ones: linear in speed, else the last, else
    the in-vacuo i omega."""
    if len(history) == 2:
        (V0, p0), (V1, p1) = history
        return p1 + (p1 - p0) * (V - V1) / (V1 - V0)
    return history[-1][1] if history else 1j * omega


def _match_frequency(
    roots: Callable[[float], np.ndarray],
    guess: complex,
    b_over_V: float,
    k_max: float,
    max_iter: int,
    tol: float,
) -> complex:
    """The root p with Im(p) b_R / V = k of the root family ``roots(k)`` nearest ``guess``.

    Secant iteration on r(k) = Im(p(k)) b_R / V - k (the first step a plain substitution); the
    root followed at each k is the one nearest the previous one. Converged when |r| <= tol
    max(k, tol); NaN when k exceeds ``k_max`` or after ``max_iter`` steps.
    """
    p_ref = guess
    k = abs(guess.imag) * b_over_V
    k_prev = r_prev = None
    for _ in range(max_iter):
        if k > k_max:
            return complex(np.nan, np.nan)
        lam = roots(k)
        p_ref = lam[np.argmin(np.abs(lam - p_ref))]
        r = p_ref.imag * b_over_V - k
        if abs(r) <= tol * max(k, tol):
            return complex(p_ref)
        if r_prev is not None and r != r_prev:
            k_next = k - r * (k - k_prev) / (r - r_prev)
        else:
            k_next = k + r
        k_prev, r_prev = k, r
        k = max(k_next, 0.0)
    return complex(np.nan, np.nan)
