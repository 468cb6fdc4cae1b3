"""The sampled loop's algebra: the plant and controller sampled at the loop's rate, the closed
loop they make, its stationary statistics and frequency responses (what a design is judged on,
``tuning``, ``requirements``; the time-stepping simulation that runs them is
:mod:`tail_buffet_ros.simulation.integrate`).

Plant: exact zero-order hold for the voltages, exact white-noise increments (Van Loan),
x_{k+1} = Phi x_k + Gamma V_k + L xi_k with xi_k ~ N(0, I). Controller: static gain or the ZOH
equivalent of a dynamic controller, with y_k = C_y x_k:

    raw_k = C_d x_c,k + D_d y_k,    V_k = limit(raw_k),
    x_c,k+1 = A_d x_c,k + B_d y_k + H_d (V_k - raw_k)

The applied voltage is the command of the same sample, or of the previous one with
``delay_samples = 1`` (a computation delay, as in the ROS loop).

Sensor noise: the measured rows carry the white noise the Kalman filter is designed for
(``control.sensor_noise``, intensity R in (m/s)^2 s), sampled as its mean over a sample, so
y_k = C_y x_k + v_k with v_k ~ N(0, R / dt). It is part of the sampled plant
(:func:`discretize_plant`), so every loop built from it sees it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from . import discretize
from .performance import Statistics
from .plant import Plant
from .controller import Controller, measurement


@dataclass(frozen=True)
class DiscretePlant:
    """The plant sampled at ``dt``."""

    Phi: np.ndarray
    Gamma: np.ndarray
    L: np.ndarray
    C_meas: np.ndarray
    C_A: np.ndarray
    dt: float
    #: The last columns of L (of xi_k) that are sensor noise, not buffet.
    n_sensor_noise: int = 0


@dataclass(frozen=True)
class DiscreteController:
    """The controller sampled at ``dt`` (A_d empty for a static gain); H_d: its anti-windup
    input (where V_k - raw_k enters the state)."""

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    Hd: np.ndarray


def sensor_noise_std(sensor_noise: float, dt: float) -> float:
    """Per-sample standard deviation (m/s) of white sensor noise of intensity ``sensor_noise``
    ((m/s)^2 s) averaged over a sample of ``dt``: sqrt(R / dt), the discrete equivalent of the
    continuous measurement noise the Kalman filter assumes."""
    return float(np.sqrt(sensor_noise / dt))


def discretize_plant(
    plant: Plant,
    controller: Controller,
    dt: float,
    sensor_noise: float = 0.0,
) -> DiscretePlant:
    """The plant sampled at ``dt`` (Phi, Gamma and the buffet increments' factor L,
    :func:`discretize.plant_dynamics`), with the rows the controller measures.

    ``sensor_noise`` > 0 (a controller of the sensors): the state gains a register of the next
    sample's sensor noise, [x; v] with v_k+1 = sigma eta_k and y_k = C_y x_k + v_k
    (:func:`sensor_noise_std`), its unit increments eta_k after the buffet's in xi_k. A
    full-state controller measures the state without noise (the ideal bound).
    """
    Phi, Gamma, L = discretize.plant_dynamics(plant, dt)
    C_meas, C_A = measurement(plant, controller), plant.C_A
    p = 0
    if sensor_noise > 0 and not controller.full_state:
        n, p = Phi.shape[0], C_meas.shape[0]
        sigma = sensor_noise_std(sensor_noise, dt)
        Phi = np.block([[Phi, np.zeros((n, p))], [np.zeros((p, n + p))]])
        Gamma = np.vstack([Gamma, np.zeros((p, Gamma.shape[1]))])
        L = np.block([[L, np.zeros((n, p))], [np.zeros((p, L.shape[1])), sigma * np.eye(p)]])
        C_meas = np.hstack([C_meas, np.eye(p)])
        C_A = np.hstack([C_A, np.zeros((C_A.shape[0], p))])
    return DiscretePlant(
        Phi=Phi, Gamma=Gamma, L=L, C_meas=C_meas, C_A=C_A, dt=dt, n_sensor_noise=p
    )


def discretize_controller(controller: Controller, dt: float) -> DiscreteController:
    """ZOH equivalent of the controller (exact for measurements held over a sample), the
    voltage difference of the anti-windup input held over the sample too; a controller designed
    in discrete time (``Controller.dt``) as it is, at its own period only."""
    c = controller
    if c.dt is not None:
        if not np.isclose(c.dt, dt, rtol=1e-9, atol=0):
            raise ValueError(
                f"controller {c.name!r} was designed for a {c.dt:g} s sample, not {dt:g} s"
            )
        return DiscreteController(Ad=c.Ac, Bd=c.Bc, Cd=c.Cc, Dd=c.Dc, Hd=c.Hc)
    if c.is_static:
        return DiscreteController(Ad=np.zeros((0, 0)), Bd=c.Bc, Cd=c.Cc, Dd=c.Dc, Hd=c.Hc)
    Ad, B = discretize.zoh(c.Ac, np.hstack([c.Bc, c.Hc]), dt)
    p = c.Bc.shape[1]
    return DiscreteController(Ad=Ad, Bd=B[:, :p], Cd=c.Cc, Dd=c.Dc, Hd=B[:, p:])


@dataclass(frozen=True)
class DiscreteLoop:
    """The sampled closed loop without limiting: s_{k+1} = Phi s_k + L xi_k.

    s = [x; x_c; V_held] (the held voltages only with a one-sample delay); z_A = C_A s,
    raw_k = C_V s (the controller's command before its limiter); G is where a change of the
    command by the limiter enters s (the plant, or the held voltages, and the controller's
    anti-windup input). The applied voltage is the limited command of the same sample, or of
    the previous one with ``delay_samples`` = 1.
    """

    Phi: np.ndarray
    L: np.ndarray
    C_A: np.ndarray
    C_V: np.ndarray
    G: np.ndarray
    dt: float
    delay_samples: int = 0


def discrete_loop(
    dplant: DiscretePlant, dctrl: DiscreteController, delay_samples: int
) -> DiscreteLoop:
    """Assemble the sampled closed loop of :func:`simulate` (linear part)."""
    n, nc, m = dplant.Phi.shape[0], dctrl.Ad.shape[0], dplant.Gamma.shape[1]
    C = dplant.C_meas
    K_x, K_c = dctrl.Dd @ C, dctrl.Cd  # command = K_x x + K_c x_c
    size = n + nc + (m if delay_samples else 0)
    Phi = np.zeros((size, size))
    Phi[n : n + nc, :n], Phi[n : n + nc, n : n + nc] = dctrl.Bd @ C, dctrl.Ad
    G = np.zeros((size, m))
    G[n : n + nc] = dctrl.Hd
    if delay_samples:
        Phi[:n, :n], Phi[:n, n + nc :] = dplant.Phi, dplant.Gamma
        Phi[n + nc :, :n], Phi[n + nc :, n : n + nc] = K_x, K_c
        G[n + nc :] = np.eye(m)
    else:
        Phi[:n, :n] = dplant.Phi + dplant.Gamma @ K_x
        Phi[:n, n : n + nc] = dplant.Gamma @ K_c
        G[:n] = dplant.Gamma
    C_V = np.hstack([K_x, K_c, np.zeros((m, size - n - nc))])
    L = np.zeros((size, dplant.L.shape[1]))
    L[:n] = dplant.L
    C_A = np.zeros((1, size))
    C_A[0, :n] = dplant.C_A[0]
    return DiscreteLoop(
        Phi=Phi, L=L, C_A=C_A, C_V=C_V, G=G, dt=dplant.dt, delay_samples=delay_samples
    )


def loop_statistics(loop: DiscreteLoop) -> Statistics:
    """Stationary statistics of the sampled loop, from the discrete Lyapunov equation."""
    if np.max(np.abs(np.linalg.eigvals(loop.Phi))) >= 1.0:
        return Statistics.unstable(loop.C_V.shape[0])
    X = scipy.linalg.solve_discrete_lyapunov(loop.Phi, loop.L @ loop.L.T)
    return Statistics.of_covariance(X, loop.C_A, loop.C_V)


class SampledEvaluation:
    """Stationary statistics of a design on the sampled loop that runs (the ``evaluate`` of
    :mod:`tail_buffet_ros.control_design.tuning`): the plant sampled at ``dt`` with its sensor
    noise, the controller's ZOH equivalent, ``delay_samples`` of computation delay, by the
    discrete Lyapunov equation (:func:`loop_statistics`). The plant's sampling is computed once
    for a sweep (:func:`discretize.plant_dynamics`)."""

    def __init__(self, dt: float, delay_samples: int, sensor_noise: float = 0.0) -> None:
        self.dt, self.delay_samples, self.sensor_noise = dt, delay_samples, sensor_noise

    def __call__(self, plant: Plant, controller: Controller) -> Statistics:
        dplant = discretize_plant(plant, controller, self.dt, self.sensor_noise)
        loop = discrete_loop(
            dplant, discretize_controller(controller, self.dt), self.delay_samples
        )
        return loop_statistics(loop)


def frequency_response(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, z: np.ndarray, D: np.ndarray | None = None
) -> np.ndarray:
    """C (z I - A)^-1 B + D at each z (n_z, p, m) of a discrete state space (no states: D).

    One complex Schur form A = Q T Q^H for the grid, then a triangular solve per frequency:
    n^2 work each instead of an LU's n^3 (which was 40 % of a cached simulate), and unitary,
    so no conditioning is lost (a modal form is not, for the loops' repeated eigenvalues)."""
    from scipy.linalg import schur, solve_triangular

    D = np.zeros((C.shape[0], B.shape[1])) if D is None else D
    if A.shape[0] == 0:
        return np.broadcast_to(D.astype(complex), (len(z), *D.shape)).copy()
    T, Q = schur(A, output="complex")
    CQ, QB, eye = C @ Q, Q.conj().T @ B, np.eye(A.shape[0])
    return np.array([CQ @ solve_triangular(zk * eye - T, QB) + D for zk in z])


def displacement_psd(loop: DiscreteLoop, freq_hz: np.ndarray, dt: float) -> np.ndarray:
    """Two-sided PSD of z_A (m^2 s/rad) of the sampled loop, dt |C_A (z I - Phi)^-1 L|^2.

    Scaled so that (1 / 2 pi) int S d omega over the Nyquist band is the sampled variance.
    """
    z = np.exp(2j * np.pi * np.asarray(freq_hz, dtype=float) * dt)
    h = frequency_response(loop.Phi, loop.L, loop.C_A, z)
    return dt * np.sum(np.abs(h) ** 2, axis=(1, 2))
