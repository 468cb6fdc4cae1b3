"""Discrete-time closed-loop simulation of the buffeted tail (the integrator the plant node uses).

Plant: exact zero-order hold for the voltages, exact white-noise increments (Van Loan),
x_{k+1} = Phi x_k + Gamma V_k + L xi_k with xi_k ~ N(0, I) from a seeded generator. Controller:
static gain or the ZOH equivalent of a dynamic controller, V_cmd,k = C_d x_c,k + D_d y_k,
x_c,k+1 = A_d x_c,k + B_d y_k, with y_k = C_y x_k. The applied voltage is the command of the same
sample, or of the previous one with ``delay_samples = 1`` (a computation delay, as in the ROS
loop), clipped to the voltage limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..control_design.plant import Plant
from ..control_design.synthesis import Controller, measurement
from .discretize import noise_covariance, noise_factor, zoh


@dataclass(frozen=True)
class DiscretePlant:
    """The plant sampled at ``dt``."""

    Phi: np.ndarray
    Gamma: np.ndarray
    L: np.ndarray
    C_meas: np.ndarray
    C_A: np.ndarray
    dt: float


@dataclass(frozen=True)
class DiscreteController:
    """The controller sampled at ``dt`` (A_d empty for a static gain)."""

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray


def discretize_plant(plant: Plant, controller: Controller, dt: float) -> DiscretePlant:
    """Phi, Gamma (ZOH) and the noise factor L (Van Loan) of the plant, with the measured rows."""
    Phi, Gamma = zoh(plant.A, plant.B_u, dt)
    _, Qd = noise_covariance(plant.A, plant.B_w, dt)
    return DiscretePlant(
        Phi=Phi,
        Gamma=Gamma,
        L=noise_factor(Qd),
        C_meas=measurement(plant, controller),
        C_A=plant.C_A,
        dt=dt,
    )


def discretize_controller(controller: Controller, dt: float) -> DiscreteController:
    """ZOH equivalent of the controller (exact for measurements held over a sample)."""
    if controller.is_static:
        return DiscreteController(
            Ad=np.zeros((0, 0)), Bd=controller.Bc, Cd=controller.Cc, Dd=controller.Dc
        )
    Ad, Bd = zoh(controller.Ac, controller.Bc, dt)
    return DiscreteController(Ad=Ad, Bd=Bd, Cd=controller.Cc, Dd=controller.Dc)


@dataclass(frozen=True)
class SimulationResult:
    """Sampled histories: time (s), displacement at A (m), measurements, applied voltages (V)."""

    t: np.ndarray
    z_A: np.ndarray
    y: np.ndarray
    V: np.ndarray
    saturated_samples: int


def white_noise(seed: int, n_steps: int, dim: int) -> np.ndarray:
    """Standard normal increments xi_k (n_steps, dim) of a seeded PCG64 generator."""
    return np.random.default_rng(seed).standard_normal((n_steps, dim))


class PlantStepper:
    """The sampled plant advanced one sample at a time (what the plant node runs).

    ``outputs()`` gives the measurements y_k and z_A,k of the current state; ``advance(V, xi)``
    applies the voltages V_k (clipped to the limit) with the unit increment xi_k.
    """

    def __init__(self, dplant: DiscretePlant, voltage_limit: float = np.inf) -> None:
        self.dplant, self.voltage_limit = dplant, voltage_limit
        self.x = np.zeros(dplant.Phi.shape[0])

    def outputs(self) -> tuple[np.ndarray, float]:
        """(y_k, z_A,k)."""
        return self.dplant.C_meas @ self.x, float(self.dplant.C_A[0] @ self.x)

    def advance(self, V: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, bool]:
        """x_{k+1} = Phi x_k + Gamma clip(V_k) + L xi_k; returns (applied V, clipped?)."""
        applied = np.clip(V, -self.voltage_limit, self.voltage_limit)
        d = self.dplant
        self.x = d.Phi @ self.x + d.Gamma @ applied + d.L @ xi
        return applied, bool(np.any(applied != V))


class ControllerStepper:
    """The sampled controller: V_cmd,k = C_d x_c,k + D_d y_k, x_c,k+1 = A_d x_c,k + B_d y_k."""

    def __init__(self, dctrl: DiscreteController) -> None:
        self.dctrl = dctrl
        self.xc = np.zeros(dctrl.Ad.shape[0])

    def command(self, y: np.ndarray) -> np.ndarray:
        """The voltages answering measurement y_k (and the controller state update)."""
        c = self.dctrl
        if c.Ad.shape[0] == 0:
            return c.Dd @ y
        V = c.Dd @ y + c.Cd @ self.xc
        self.xc = c.Ad @ self.xc + c.Bd @ y
        return V


def simulate(
    dplant: DiscretePlant,
    dctrl: DiscreteController,
    xi: np.ndarray,
    voltage_limit: float = np.inf,
    delay_samples: int = 0,
) -> SimulationResult:
    """Run the closed loop over the increments ``xi`` (n_steps, n_states) from rest, sample by
    sample with the same steppers as the ROS nodes."""
    if delay_samples not in (0, 1):
        raise ValueError(f"delay_samples = {delay_samples}; allowed: 0 or 1")
    n_steps = xi.shape[0]
    plant, ctrl = PlantStepper(dplant, voltage_limit), ControllerStepper(dctrl)
    m = dplant.Gamma.shape[1]
    held = np.zeros(m)
    z_A = np.empty(n_steps)
    y_out = np.empty((n_steps, dplant.C_meas.shape[0]))
    V_out = np.empty((n_steps, m))
    saturated = 0
    for k in range(n_steps):
        y, z_A[k] = plant.outputs()
        command = ctrl.command(y)
        applied = held if delay_samples else command
        held = command
        y_out[k] = y
        V_out[k], clipped = plant.advance(applied, xi[k])
        saturated += int(clipped)
    t = np.arange(n_steps) * dplant.dt
    return SimulationResult(t=t, z_A=z_A, y=y_out, V=V_out, saturated_samples=saturated)


@dataclass(frozen=True)
class DiscreteLoop:
    """The sampled closed loop without saturation: s_{k+1} = Phi s_k + L xi_k.

    s = [x; x_c; V_held] (the held voltages only with a one-sample delay); z_A = C_A s, V = C_V s
    (the voltage before clipping); G is where a change of the applied voltage enters s.
    """

    Phi: np.ndarray
    L: np.ndarray
    C_A: np.ndarray
    C_V: np.ndarray
    G: np.ndarray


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
    if delay_samples:
        Phi[:n, :n], Phi[:n, n + nc :] = dplant.Phi, dplant.Gamma
        Phi[n + nc :, :n], Phi[n + nc :, n : n + nc] = K_x, K_c
        C_V = np.hstack([np.zeros((m, n + nc)), np.eye(m)])
    else:
        Phi[:n, :n] = dplant.Phi + dplant.Gamma @ K_x
        Phi[:n, n : n + nc] = dplant.Gamma @ K_c
        C_V = np.hstack([K_x, K_c])
    L = np.zeros((size, dplant.L.shape[1]))
    L[:n] = dplant.L
    C_A = np.zeros((1, size))
    C_A[0, :n] = dplant.C_A[0]
    G = np.zeros((size, m))
    G[:n] = dplant.Gamma
    return DiscreteLoop(Phi=Phi, L=L, C_A=C_A, C_V=C_V, G=G)


def loop_statistics(loop: DiscreteLoop) -> tuple[bool, float, np.ndarray]:
    """(stable, rms z_A, rms V per patch) of the sampled loop, discrete Lyapunov equation."""
    if np.max(np.abs(np.linalg.eigvals(loop.Phi))) >= 1.0:
        return False, np.inf, np.full(loop.C_V.shape[0], np.inf)
    X = scipy.linalg.solve_discrete_lyapunov(loop.Phi, loop.L @ loop.L.T)
    rms_A = float(np.sqrt(max((loop.C_A @ X @ loop.C_A.T)[0, 0], 0.0)))
    rms_V = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", loop.C_V, X, loop.C_V), 0.0))
    return True, rms_A, rms_V


def displacement_psd(loop: DiscreteLoop, freq_hz: np.ndarray, dt: float) -> np.ndarray:
    """Two-sided PSD of z_A (m^2 s/rad) of the sampled loop, dt |C_A (z I - Phi)^-1 L|^2.

    Scaled so that (1 / 2 pi) int S d omega over the Nyquist band is the sampled variance.
    """
    n = loop.Phi.shape[0]
    out = np.empty(len(freq_hz))
    for i, f in enumerate(freq_hz):
        z = np.exp(2j * np.pi * f * dt)
        h = loop.C_A @ np.linalg.solve(z * np.eye(n) - loop.Phi, loop.L)
        out[i] = dt * float(np.sum(np.abs(h) ** 2))
    return out
