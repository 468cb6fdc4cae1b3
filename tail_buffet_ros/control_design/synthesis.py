"""Controllers from one plant: the paper's suboptimal output feedback and better designs.

All designs minimise (or approximate the minimiser of) the LQ cost
J = E[x^T Q x + V^T R V] under the plant's unit white-noise buffet input, with Q = C_A^T C_A
(the displacement at point A) and R = rho I:

- ``suboptimal`` (Eqs. 59-63): full-state LQR gain F* = R^-1 B_u^T P of the Riccati equation (62)
  (Eq. 61 as printed, R^-1 B^-1 P, is a typo: B_u is not square) projected onto the velocity
  outputs, K_con = F* C^T (C C^T)^-1 (Eq. 60). The projection does not guarantee stability.
- ``sof``: the optimal static output feedback on the same sensors by the Levine-Athans
  conditions (W. S. Levine and M. Athans, IEEE TAC 15, 1970), iterated from a stabilising gain
  (the suboptimal one where it stabilises) with a step that never increases J, so it is never
  worse than ``suboptimal``. Written by hand: python-control has no static output-feedback design.
- ``lqg``: steady Kalman filter on the sensors (process noise: the buffet input; sensor noise
  intensity from the config) with the LQR gain: a dynamic controller, reduced by balanced
  truncation (B. C. Moore, IEEE TAC 26, 1981; slycot) to the states whose Hankel singular values
  exceed ``hsv_tolerance`` of the largest (on the default tail 24 of 72, same rms to 0.1 %).
  Its anti-windup input is the Kalman filter's own: the estimator is driven by the voltage
  actually applied, not by its unclipped command (see :class:`Controller`).
- ``dlqg``: the LQG of the sampled loop that runs (``Sampling``: period and computation
  delay), designed in discrete time on the exact ZOH plant with the held voltage as a state
  (one-sample delay) and the sensors' noise per sample: a discrete Kalman filter in its
  filtered (current-measurement) form with the discrete LQR gain. Full order. A continuous design
  sampled with a one-sample delay at 1 kHz goes unstable at far lighter weights (one large
  layout: 49 % against 83 % for the continuous loop): this one is optimal for the loop as run.
- ``rdlqg``: the robust discrete LQG, the ``dlqg`` made to keep its margins over the tail's
  uncertainty set (:func:`robust_discrete_lqg_controller`): its Kalman filter carries the
  state-dependent noise of the uncertain parameters (the maximum-entropy / multiplicative-noise
  LQG of D. C. Hyland, ACC 1982, and D. S. Bernstein and S. W. Greeley, IEEE TAC 31, 1986, after
  W. M. Wonham, SIAM J. Control 5, 1967; the "sensitivity-weighted LQG" that S. C. O. Grocott,
  J. P. How and D. W. Miller, J. Guid. Control Dyn. 20, 1997, applied to uncertain structural
  modes), and its cost weights the voltages' low-frequency part (a frequency-shaped cost,
  N. K. Gupta, J. Guid. Control 3, 1980; B. D. O. Anderson and J. B. Moore, Optimal Control,
  1989, ch. 9), which the velocity sensors cannot see.
- ``lqr``: full-state feedback, the bound that no output feedback can beat; with a
  ``Sampling``, the discrete LQR of the sampled loop (the held voltage as a controller state).
- ``off``: no control.

Every controller is the LTI map from its measurement to the voltages,
x_c' = A_c x_c + B_c y, V = C_c x_c + D_c y (static gains: V = -K y, so D_c = -K), plus the
anti-windup input H_c: x_c' = A_c x_c + B_c y + H_c (V_applied - V), zero while nothing limits V.
A discrete-time design (``Controller.dt``) holds the same matrices of
x_c,k+1 = A x_c,k + B y_k + H (V_k - raw_k), raw_k = C x_c,k + D y_k.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .discretize import plant_dynamics
from .plant import Plant
from ..controllers import controller_kind

log = logging.getLogger(__name__)

#: Per-plant results by (ids of the plant's A, B_u, B_w, C_y; what else defines them) -> (those
#: arrays, result): a Kalman filter does not depend on rho, and the tuner designs tens of
#: controllers on one plant. The stored arrays keep their ids from being reused; a few are kept.
_FILTER_GAINS: dict[tuple, tuple[tuple, object]] = {}
_FILTER_PLANTS = 8


def _filter_gain(plant: Plant, key: tuple, solve):
    """``solve()`` of ``plant`` (a filter gain, a model's derivatives), once per plant and
    ``key``."""
    arrays = (plant.A, plant.B_u, plant.B_w, plant.C_y)
    k = (*map(id, arrays), *key)
    hit = _FILTER_GAINS.get(k)
    if hit is not None and all(a is b for a, b in zip(hit[0], arrays)):
        return hit[1]
    if len(_FILTER_GAINS) >= _FILTER_PLANTS:
        _FILTER_GAINS.pop(next(iter(_FILTER_GAINS)))
    gain = solve()
    _FILTER_GAINS[k] = (arrays, gain)
    return gain


@dataclass(frozen=True)
class Controller:
    """An LTI controller from a measurement (sensor velocities, or the full state) to V."""

    name: str
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    full_state: bool = False
    rho: float | None = None
    #: Per-patch voltage budgets: R = rho diag(r_scale) (None: R = rho I).
    r_scale: np.ndarray | None = None
    #: Anti-windup input (n_c, m): how V_applied - V enters the state. For the LQG controller
    #: the plant's B_u, so the estimator sees the voltage the plant got (the observer form of
    #: K. J. Astrom and L. Rundqwist, ACC 1989: x_c' = (A_c - H_c C_c) x_c + (B_c - H_c D_c) y
    #: + H_c V_applied); None: no state to protect, or none known (zeros).
    Hc: np.ndarray | None = None
    #: Designed in discrete time for this sample period (s); None: a continuous-time design.
    dt: float | None = None

    def __post_init__(self) -> None:
        if self.Hc is None:
            object.__setattr__(self, "Hc", np.zeros((self.Ac.shape[0], self.Cc.shape[0])))

    @property
    def is_static(self) -> bool:
        """True for a pure gain."""
        return self.Ac.shape[0] == 0

    @property
    def K(self) -> np.ndarray:
        """The static gain of V = -K y (static controllers only)."""
        if not self.is_static:
            raise ValueError(f"controller {self.name!r} is dynamic; it has no static gain")
        return -self.Dc


def static_controller(
    name: str, K: np.ndarray, full_state: bool = False, rho: float | None = None
) -> Controller:
    """V = -K y as a :class:`Controller`."""
    m, p = K.shape
    return Controller(
        name=name,
        Ac=np.zeros((0, 0)),
        Bc=np.zeros((0, p)),
        Cc=np.zeros((m, 0)),
        Dc=-K,
        full_state=full_state,
        rho=rho,
    )


def measurement(plant: Plant, controller: Controller) -> np.ndarray:
    """The rows the controller measures: the sensors, or the identity for full state."""
    return np.eye(plant.n_states) if controller.full_state else plant.C_y


def weights(plant: Plant, rho: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Q = C_A^T C_A and R = rho I, or R = diag(rho) for one weight per patch."""
    n_u = plant.B_u.shape[1]
    return plant.C_A.T @ plant.C_A, np.diag(np.broadcast_to(np.asarray(rho, float), (n_u,)))


def lqr_gain(plant: Plant, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Full-state LQR gain F* = R^-1 B_u^T P and the Riccati solution P (Eqs. 61-62)."""
    import control  # here, not at the top: 1-2 s that a cached run never needs

    Q, R = weights(plant, rho)
    K, P, _ = control.lqr(plant.A, plant.B_u, Q, R)
    return np.asarray(K), np.asarray(P)


#: Singular values of C_y below this fraction of the largest are taken as zero in Eq. (60).
PROJECTION_RCOND = 1e-10


def suboptimal_gain(plant: Plant, rho: float) -> np.ndarray:
    """K_con of Eq. (60): the LQR gain projected onto the velocity outputs, F C^+ with the
    Moore-Penrose inverse, which is F C^T (C C^T)^-1 where C has full row rank. Where it has
    not (more sensors than the retained modes can tell apart: four velocity sensors of three
    modes), C C^T is singular and its inverse amplifies rounding: a perturbation of 1e-9 in the
    airspeed moved the gain by 73 % and the tuned design from 31 to 18 %."""
    F, _ = lqr_gain(plant, rho)
    return F @ np.linalg.pinv(plant.C_y, rcond=PROJECTION_RCOND)


def _lyap(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Solution X of A X + X A^T + Q = 0."""
    X = scipy.linalg.solve_continuous_lyapunov(A, -Q)
    return 0.5 * (X + X.T)


def is_stable(A: np.ndarray) -> bool:
    """All eigenvalues in the open left half plane."""
    return bool(np.all(np.linalg.eigvals(A).real < 0))


def _stable_covariance(A: np.ndarray, Q: np.ndarray) -> np.ndarray | None:
    """X of A X + X A^T + Q = 0 if A is stable, else None, from one real Schur form.

    scipy's solve_continuous_lyapunov (Bartels-Stewart: Schur, then LAPACK's trsyl) written
    out so that the same Schur form also gives the stability test (its diagonal holds the
    eigenvalues' real parts) instead of a second eigenvalue solve: the sof iteration makes
    thousands of these."""
    T, U = scipy.linalg.schur(A, output="real")
    if not np.all(np.diag(T) < 0):
        return None
    (trsyl,) = scipy.linalg.get_lapack_funcs(("trsyl",), (T,))
    Y, scale, info = trsyl(T, T, -(U.T @ Q @ U), tranb="T")
    if info < 0:
        raise np.linalg.LinAlgError(f"trsyl: illegal argument {-info}")
    X = U @ (Y * scale) @ U.T
    return 0.5 * (X + X.T)


def _lq_cost(
    plant: Plant, K: np.ndarray, rho, C: np.ndarray | None = None
) -> tuple[float, np.ndarray | None]:
    """(J, X) of V = -K C x: J = trace(Q X) + trace(R K C X C^T K^T) with X the closed loop's
    state covariance under the buffet excitation; (inf, None) if unstable."""
    C = plant.C_y if C is None else C
    Q, R = weights(plant, rho)
    X = _stable_covariance(plant.A - plant.B_u @ K @ C, plant.B_w @ plant.B_w.T)
    if X is None:
        return np.inf, None
    return float(np.trace(Q @ X) + np.trace(R @ K @ C @ X @ C.T @ K.T)), X


def lq_cost(plant: Plant, K: np.ndarray, rho: float, C: np.ndarray | None = None) -> float:
    """J = trace(P B_w B_w^T) of V = -K C x (inf if unstable)."""
    return _lq_cost(plant, K, rho, C)[0]


def sof_gain(
    plant: Plant, rho: float, K0: np.ndarray, max_iter: int = 200, tol: float = 1e-7
) -> np.ndarray:
    """Levine-Athans optimal static output feedback from the stabilising gain ``K0``.

    Necessary conditions with X0 = B_w B_w^T (the buffet excitation):
      A_c^T P + P A_c + Q + C^T K^T R K C = 0,  A_c L + L A_c^T + X0 = 0,
      K = R^-1 B^T P L C^T (C L C^T)^-1,         A_c = A - B K C.
    Each step moves towards the K of the third condition by the largest fraction (halving from 1)
    that keeps A_c stable and lowers J; L is the covariance of the cost's own evaluation.
    """
    A, B, C = plant.A, plant.B_u, plant.C_y
    Q, R = weights(plant, rho)
    K = K0.copy()
    J, L = _lq_cost(plant, K, rho)
    if L is None:
        raise ValueError("sof: the starting gain does not stabilise the plant")
    Rinv = np.linalg.inv(R)
    for _ in range(max_iter):
        Ac = A - B @ K @ C
        P = _lyap(Ac.T, Q + C.T @ K.T @ R @ K @ C)
        target = Rinv @ B.T @ P @ L @ C.T @ np.linalg.inv(C @ L @ C.T)
        step, improved = 1.0, False
        while step > 1e-4:
            trial = K + step * (target - K)
            J_trial, L_trial = _lq_cost(plant, trial, rho)
            if J_trial < J:
                improved = True
                break
            step *= 0.5
        if not improved:
            break
        converged = (J - J_trial) < tol * J
        K, J, L = trial, J_trial, L_trial
        if converged:
            break
    return K


def balanced_projection(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, order: int
) -> tuple[np.ndarray, np.ndarray]:
    """(W, V) of the balanced truncation of a stable (A, B, C) to ``order`` states:
    A_r = W^T A V, B_r = W^T B, C_r = C V, W^T V = I (square-root method, A. J. Laub et al.,
    IEEE TAC 32, 1987, on slycot's Cholesky factors of the Gramians).

    Written out because ``control.balred`` returns only the reduced system, and the anti-windup
    input of the reduced LQG controller needs the projection itself (W^T B_u)."""
    import control

    sys = control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])))
    Lc = np.asarray(control.gram(sys, "cf")).T  # W_c = Lc Lc^T
    Lo = np.asarray(control.gram(sys, "of")).T  # W_o = Lo Lo^T
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    scale = s[:order] ** -0.5
    return Lo @ U[:, :order] * scale, Lc @ Vt[:order].T * scale


def lqg_controller(plant: Plant, rho: float, options: DesignOptions) -> Controller:
    """Kalman filter on the sensors (``options.sensor_noise``) plus the LQR gain, as
    x_c' = A_c x_c + B_c y, V = C_c x_c, with the anti-windup input H_c = B_u (the filter fed
    the applied voltage).

    With ``options.hsv_tolerance`` > 0 (and a stable A_c) the controller is balanced and
    truncated, its anti-windup input projected the same way; kept only if the reduced observer
    form A_c - H_c C_c stays stable (else H_c = 0, no anti-windup, with a warning).
    """
    import control

    sensor_noise, hsv_tolerance = options.sensor_noise, options.hsv_tolerance
    F, _ = lqr_gain(plant, rho)
    n_y = plant.C_y.shape[0]
    L = _filter_gain(
        plant,
        ("lqe", sensor_noise),
        lambda: np.asarray(
            control.lqe(
                plant.A,
                plant.B_w,
                plant.C_y,
                np.eye(plant.B_w.shape[1]),
                sensor_noise * np.eye(n_y),
            )[0]
        ),
    )
    Ac = plant.A - plant.B_u @ F - L @ plant.C_y
    Dc = np.zeros((F.shape[0], n_y))
    if hsv_tolerance > 0 and is_stable(Ac):
        hsv = np.real(control.hankel_singular_values(control.ss(Ac, L, -F, Dc)))
        order = int(np.sum(hsv > hsv_tolerance * hsv[0]))
        if order < Ac.shape[0]:
            W, V = balanced_projection(Ac, L, -F, order)
            Ar, Cr, Hr = W.T @ Ac @ V, -F @ V, W.T @ plant.B_u
            if not is_stable(Ar - Hr @ Cr):
                log.warning(
                    "lqg: the reduced controller's observer form is unstable at rho %.3g; "
                    "no anti-windup (the estimator sees its unclipped commands)",
                    float(np.exp(np.mean(np.log(np.atleast_1d(rho))))),
                )
                Hr = None
            return Controller(name="lqg", Ac=Ar, Bc=W.T @ L, Cc=Cr, Dc=Dc, rho=rho, Hc=Hr)
    return Controller(name="lqg", Ac=Ac, Bc=L, Cc=-F, Dc=Dc, rho=rho, Hc=plant.B_u)


@dataclass(frozen=True)
class Sampling:
    """The sampled loop a controller runs in: period ``dt`` (s), ``delay_samples`` (0 or 1)
    of computation delay (the command of sample k applied at sample k + 1)."""

    dt: float
    delay_samples: int


def _delayed_model(plant: Plant, sampling: Sampling):
    """(A, B, Q_w, Q) of the sampled plant in the state the controller must know: [x_k; V_k-1]
    with the one-sample delay (the held voltage: z_k+1 = [Phi x_k + Gamma V_k-1; V_k]), else x_k;
    Q_w the increments' covariance, Q the weight on z_A."""
    Phi, Gamma, L = plant_dynamics(plant, sampling.dt)
    Q = plant.C_A.T @ plant.C_A
    if not sampling.delay_samples:
        return Phi, Gamma, L @ L.T, Q
    n, m = Gamma.shape
    A = np.block([[Phi, Gamma], [np.zeros((m, n + m))]])
    B = np.vstack([np.zeros((n, m)), np.eye(m)])
    pad = np.zeros((m, m))
    return A, B, scipy.linalg.block_diag(L @ L.T, pad), scipy.linalg.block_diag(Q, pad)


def _dlqr(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray | None = None
) -> np.ndarray:
    """K = (R + B^T P B)^-1 (B^T P A + S^T) of the discrete Riccati equation with the cost's
    cross term 2 x^T S u (scipy's solver: slycot's SG02AD, under ``control.dlqr``, fails on the
    delay state's zero eigenvalues here)."""
    P = scipy.linalg.solve_discrete_are(A, B, Q, R, s=S)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + (0 if S is None else S.T))


def discrete_lqr_controller(plant: Plant, rho, sampling: Sampling) -> Controller:
    """The full-state discrete LQR of the sampled loop, J = sum z_A,k^2 + V_k^T R V_k: V_k = -K_x
    x_k - K_u V_k-1 with the one-sample delay, the held voltage V_k-1 the controller's own state
    (anti-windup: it holds the voltage applied)."""
    A, B, _, Q = _delayed_model(plant, sampling)
    _, R = weights(plant, rho)
    K = _dlqr(A, B, Q, R)
    n, m = plant.n_states, B.shape[1]
    if not sampling.delay_samples:
        return dataclasses.replace(
            static_controller("lqr", K, full_state=True, rho=rho), dt=sampling.dt
        )
    K_x, K_u = K[:, :n], K[:, n:]
    return Controller(
        name="lqr",
        Ac=-K_u,
        Bc=-K_x,
        Cc=-K_u,
        Dc=-K_x,
        full_state=True,
        rho=rho,
        Hc=np.eye(m),
        dt=sampling.dt,
    )


def discrete_lqg_controller(plant: Plant, rho, options: DesignOptions) -> Controller:
    """The discrete LQG of the sampled loop ``options.sampling`` (module docstring): with the
    predicted state zbar_k of :func:`_delayed_model`'s model, zhat_k = zbar_k + M (y_k - C zbar_k),
    V_k = -K zhat_k, zbar_k+1 = A zhat_k + B V_k, M = P C^T (C P C^T + R_v)^-1 from the filter's
    Riccati equation (R_v = sensor_noise / dt per sample); anti-windup H = B (the model fed the
    applied voltage)."""
    sensor_noise, sampling = options.sensor_noise, options.sampling
    A, B, Qw, Q = _delayed_model(plant, sampling)
    _, R = weights(plant, rho)
    K = _dlqr(A, B, Q, R)
    C = np.hstack([plant.C_y, np.zeros((plant.C_y.shape[0], A.shape[0] - plant.n_states))])
    Rv = (sensor_noise / sampling.dt) * np.eye(C.shape[0])

    M = _filter_gain(plant, ("dlqe", sensor_noise, sampling), lambda: _kalman(A, C, Qw, Rv))
    return _filtered_lqg("dlqg", A, B, C, K, M, rho, sampling.dt)


def _kalman(A: np.ndarray, C: np.ndarray, Qw: np.ndarray, Rv: np.ndarray) -> np.ndarray:
    """The discrete Kalman filter's gain in its filtered form, M = P C^T (C P C^T + R_v)^-1."""
    P = scipy.linalg.solve_discrete_are(A.T, C.T, Qw, Rv)
    return np.linalg.solve(C @ P @ C.T + Rv, C @ P).T


def _filtered_lqg(name, A, B, C, K, M, rho, dt) -> Controller:
    """The discrete LQG of model (A, B, C) in its filtered form: zhat = zbar + M (y - C zbar),
    V = -K zhat, zbar+ = A zhat + B V; the anti-windup input H = B (the model fed the applied
    voltage)."""
    closed = A - B @ K
    filtered = np.eye(A.shape[0]) - M @ C
    return Controller(
        name=name,
        Ac=closed @ filtered,
        Bc=closed @ M,
        Cc=-K @ filtered,
        Dc=-K @ M,
        rho=rho,
        Hc=B,
        dt=dt,
    )


@dataclass(frozen=True, eq=False)
class RobustWeights:
    """What the robust discrete LQG (:func:`robust_discrete_lqg_controller`) needs beyond the
    dlqg's: the uncertain parameters' directions dA/ds of the continuous plant with their rms
    errors over the set, the per-patch gains' rms error, the errors' persistence tau (s), and
    the frequency-shaped control weight (corner, Hz; weight relative to R)."""

    directions: tuple[tuple[np.ndarray, float], ...] = ()
    patch_error: float = 0.0
    correlation_time: float = 0.45
    shaping_hz: float = 1.0
    shaping_weight: float = 0.0
    #: Roll-off: the voltages above this corner (Hz; V minus its first-order low-pass) weighted
    #: ``rolloff_weight`` times R (0: none), to keep the loop's gain off the modes left out.
    rolloff_hz: float = 100.0
    rolloff_weight: float = 0.0
    iterations: int = 2  # redesigns with the last design's own state covariance
    #: Loop-transfer recovery at the plant input (Doyle and Stein, IEEE TAC 26, 1981): the
    #: variance (V^2 per sample) of fictitious voltage noise the filter assumes (0: none).
    input_noise: float = 0.0


def _model_derivatives(plant: Plant, dA: np.ndarray, dt: float) -> np.ndarray:
    """d/ds of the sampled plant's [Phi, Gamma] for A + s dA: the upper right block of the
    exponential of [[M, dM], [0, M]] dt with M = [[A, B_u], [0, 0]] (the ZOH's augmented matrix;
    R. M. Wilcox, J. Math. Phys. 8, 1967), exact where a finite difference would lose digits."""
    n, m = plant.B_u.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = plant.A, plant.B_u
    dM = np.zeros_like(M)
    dM[:n, :n] = dA
    E = scipy.linalg.expm(np.block([[M, dM], [np.zeros_like(M), M]]) * dt)
    return E[:n, n + m : 2 * n + m + m]


def _model_covariance(A, B, C, Qw, Rv, ctrl: "Controller") -> np.ndarray:
    """Stationary covariance of the design model's state z (z+ = A z + B V + w, y = C z + v)
    in closed loop with ``ctrl`` (x_c+ = A_c x_c + B_c y, V = C_c x_c + D_c y), by the
    discrete Lyapunov equation."""
    N, nc = A.shape[0], ctrl.Ac.shape[0]
    Phi = np.block([[A + B @ ctrl.Dc @ C, B @ ctrl.Cc], [ctrl.Bc @ C, ctrl.Ac]])
    G = np.block([[np.eye(N), B @ ctrl.Dc], [np.zeros((nc, N)), ctrl.Bc]])
    W = G @ scipy.linalg.block_diag(Qw, Rv) @ G.T
    if np.max(np.abs(np.linalg.eigvals(Phi))) >= 1.0:
        raise np.linalg.LinAlgError(
            "rdlqg: a design of the iteration does not stabilise its model"
        )
    X = scipy.linalg.solve_discrete_lyapunov(Phi, 0.5 * (W + W.T))[:N, :N]
    return 0.5 * (X + X.T)


def robust_discrete_lqg_controller(plant: Plant, rho, options: DesignOptions) -> Controller:
    """The robust discrete LQG (module docstring) on :func:`_delayed_model`'s model
    z = [x_k; V_k-1]:

    - **Frequency-shaped cost**: J = sum z_A^2 + V^T R V + w^T (c R) w with w the voltages'
      first-order low-pass at ``shaping_hz`` (w_k+1 = a w_k + (1 - a) V_k, a = exp(-2 pi f dt)),
      a controller state it knows exactly: the quasi-static loop, which velocity sensors do not
      see and which limited the dlqg's margins (a pole pair at 0.8 Hz), costs c R more; with a
      roll-off, the voltages above ``rolloff_hz`` (V minus its low-pass there) cost c_r R more,
      which keeps the loop's gain off the structural modes the model leaves out (spillover).
    - **Sensitivity-weighted filter**: for each uncertain parameter s_i of rms error sigma_i
      over the set, the model error (dF/ds_i) z delta_i, with F = [Phi, Gamma] and delta_i white
      of intensity 2 sigma_i^2 tau (an error of persistence tau), is process noise of covariance
      (2 sigma_i^2 tau / dt) (dF/ds_i) X (dF/ds_i)^T per sample, X the design's own state
      covariance (the per-patch gains: Gamma diag(X_VV) Gamma^T); the filter then trusts the
      model's modes no more than the set warrants. X depends on the design: it starts from the
      shaped design with the nominal filter and is updated ``iterations`` times.

    ``options.robust`` None: no shaping, no state-dependent noise (the ``dlqg``, augmented)."""
    weights_ = options.robust or RobustWeights()
    sampling, sensor_noise = options.sampling, options.sensor_noise
    A, B, Qw, Q = _delayed_model(plant, sampling)
    n, N, m = plant.n_states, A.shape[0], B.shape[1]
    dt = sampling.dt
    _, R = weights(plant, rho)
    # The shaping states (controller states, noise-free): w, the low-pass at shaping_hz,
    # weighted by c R; with a roll-off, h, the low-pass at rolloff_hz, and V - h (what is above
    # it) weighted by c_r R, so J gains V^T c_r R V - 2 V^T c_r R h + h^T c_r R h.
    lows = [(weights_.shaping_hz, weights_.shaping_weight)]
    if weights_.rolloff_weight:
        lows.append((weights_.rolloff_hz, 0.0))
    poles = [float(np.exp(-2 * np.pi * f * dt)) for f, _ in lows]
    Aa = scipy.linalg.block_diag(A, *(p * np.eye(m) for p in poles))
    Ba = np.vstack([B, *((1 - p) * np.eye(m) for p in poles)])
    Qa = scipy.linalg.block_diag(Q, *(c * R for _, c in lows))
    R_total, cross = R, None
    if weights_.rolloff_weight:
        Wr = weights_.rolloff_weight * R
        Qa[-m:, -m:] += Wr
        R_total = R + Wr
        cross = np.zeros((Aa.shape[0], m))
        cross[-m:] = -Wr
    K = _dlqr(Aa, Ba, Qa, R_total, cross)
    n_shaping = Aa.shape[0] - N
    C = np.hstack([plant.C_y, np.zeros((plant.C_y.shape[0], N - n))])
    Ca = np.hstack([C, np.zeros((C.shape[0], n_shaping))])
    Rv = (sensor_noise / dt) * np.eye(C.shape[0])
    _, Gamma, _ = plant_dynamics(plant, dt)
    delay = bool(sampling.delay_samples)

    def derivative(dA: np.ndarray) -> np.ndarray:
        dF = _model_derivatives(plant, dA, dt)  # d[Phi, Gamma] / ds
        D = np.zeros((N, N))
        if delay:
            D[:n, :] = dF
        else:  # z = x: Gamma multiplies V_k, the controller's own output, not a state
            D[:n, :n] = dF[:, :n]
        return D

    # Keyed by the direction's bytes, not its id: a freed array's id can be reused by another
    # direction (stiffness and damping) of the same plant.
    terms = [
        (
            _filter_gain(
                plant,
                ("rdlqg-dF", hashlib.sha1(np.ascontiguousarray(dA)).hexdigest(), dt, delay),
                lambda dA=dA: derivative(dA),
            ),
            sigma,
        )
        for dA, sigma in weights_.directions
    ]

    def controller(X: np.ndarray | None) -> Controller:
        Qf = Qw.copy()
        if weights_.input_noise:
            Qf[:n, :n] += weights_.input_noise * Gamma @ Gamma.T
        if X is not None:
            scale = 2 * weights_.correlation_time / dt
            for D, sigma in terms:
                Qf += scale * sigma**2 * D @ X @ D.T
            if weights_.patch_error and delay:
                Qf[:n, :n] += scale * weights_.patch_error**2 * (Gamma * np.diag(X)[n:]) @ Gamma.T
        Qf_a = scipy.linalg.block_diag(0.5 * (Qf + Qf.T), np.zeros((n_shaping, n_shaping)))
        return _filtered_lqg("rdlqg", Aa, Ba, Ca, K, _kalman(Aa, Ca, Qf_a, Rv), rho, dt)

    ctrl = controller(None)
    if not terms and not weights_.patch_error:
        return ctrl
    for _ in range(weights_.iterations):
        ctrl = controller(_model_covariance(A, B, C, Qw, Rv, ctrl))
    return ctrl


@dataclass(frozen=True)
class DesignOptions:
    """What a design function may use beyond the plant and the weight."""

    sensor_noise: float = 1e-7  # sensor noise intensity (m/s)^2 / Hz
    start: np.ndarray | None = None  # warm start (``ControllerKind.warm_start``): a gain
    hsv_tolerance: float = 0.0  # lqg: balanced truncation (relative Hankel singular value)
    sampling: Sampling | None = None  # the loop the design is for
    robust: RobustWeights | None = None  # rdlqg: its robustness weights


def design(
    plant: Plant,
    name: str,
    rho: float,
    sensor_noise: float = 1e-7,
    start: np.ndarray | None = None,
    hsv_tolerance: float = 0.0,
    r_scale: np.ndarray | None = None,
    sampling: Sampling | None = None,
    robust: RobustWeights | None = None,
) -> Controller:
    """One controller of the registry (``controllers.CONTROLLERS``) at weight ``rho`` (R =
    rho I, or rho diag(r_scale) with per-patch budgets); ``start``: a warm-start gain;
    ``sampling``: the loop it will run in (needed by the sampled-only designs; ``lqr`` is then
    the discrete bound); ``robust``: the robust design's weights (``rdlqg``; none: those of a
    nominal model, no shaping)."""
    kind = controller_kind(name)
    if kind.sampled_only and sampling is None:
        raise ValueError(f"controller {name!r} is designed for a sampled loop; give sampling")
    options = DesignOptions(sensor_noise, start, hsv_tolerance, sampling, robust)
    design_function = globals()[kind.design_function]  # named by the registry
    if r_scale is None or not kind.weighted:
        return design_function(plant, rho, options)
    ctrl = design_function(plant, rho * np.asarray(r_scale), options)
    return dataclasses.replace(ctrl, rho=rho, r_scale=np.asarray(r_scale, float))


# The design functions of the registry: f(plant, rho, DesignOptions) -> Controller.


def off_controller(plant: Plant, rho, options: DesignOptions) -> Controller:
    """No control: a zero gain on the sensors."""
    return static_controller("off", np.zeros((plant.B_u.shape[1], plant.C_y.shape[0])))


def lqr_controller(plant: Plant, rho, options: DesignOptions) -> Controller:
    """The full-state LQR (Eqs. 61-62), or with ``options.sampling`` the sampled loop's
    (:func:`discrete_lqr_controller`)."""
    if options.sampling is not None:
        return discrete_lqr_controller(plant, rho, options.sampling)
    return static_controller("lqr", lqr_gain(plant, rho)[0], full_state=True, rho=rho)


def suboptimal_controller(plant: Plant, rho, options: DesignOptions) -> Controller:
    """The paper's K_con (Eq. 60)."""
    return static_controller("suboptimal", suboptimal_gain(plant, rho), rho=rho)


def sof_controller(plant: Plant, rho, options: DesignOptions) -> Controller:
    """Levine-Athans from ``options.start``, else from the suboptimal gain where it
    stabilises, else from zero (the open loop is stable: zero gain stabilises)."""
    start = options.start
    if start is None:
        start = suboptimal_gain(plant, rho)
        if not np.isfinite(lq_cost(plant, start, rho)):
            start = np.zeros_like(start)
    return static_controller("sof", sof_gain(plant, rho, start), rho=rho)
