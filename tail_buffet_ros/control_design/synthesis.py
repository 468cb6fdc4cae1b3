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

Every controller is the LTI map of :mod:`.controller` (with its anti-windup input); the
sampled loop's designs (``dlqg``, ``rdlqg``, the discrete ``lqr``) are in
:mod:`.sampled_synthesis`.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import scipy.linalg

from ..controllers import controller_kind
from .controller import (
    Controller,
    DesignOptions,
    RobustWeights,
    Sampling,
    per_plant,
    static_controller,
    weights,
)
from .plant import Plant
from .sampled_synthesis import (  # noqa: F401  (named by the registry: design() finds them here)
    discrete_lqg_controller,
    discrete_lqr_controller,
    robust_discrete_lqg_controller,
)

log = logging.getLogger(__name__)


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
    L = per_plant(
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
