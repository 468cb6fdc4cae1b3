"""The designs of the sampled loop that runs (``Sampling``: period and computation delay): the
discrete LQR (the full-state bound), the discrete LQG (``dlqg``) and the robust discrete LQG
(``rdlqg``); the methods and references are in :mod:`.synthesis`'s docstring.

All are designed on the exact ZOH plant (:func:`.discretize.plant_dynamics`) with the held
voltage as a state (one-sample delay) and the sensors' noise per sample.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import scipy.linalg

from .controller import (
    Controller,
    DesignOptions,
    RobustWeights,
    Sampling,
    per_plant,
    static_controller,
    weights,
)
from .discretize import plant_dynamics
from .plant import Plant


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

    M = per_plant(plant, ("dlqe", sensor_noise, sampling), lambda: _kalman(A, C, Qw, Rv))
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
            per_plant(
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
