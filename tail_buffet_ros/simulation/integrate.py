"""Time-stepping closed-loop simulation of the buffeted tail: the steppers the ROS nodes run
(:class:`PlantStepper`, :class:`ControllerStepper`, :class:`SwitchingController`), the limiter
of every command (:class:`VoltageLimiter`) and :func:`simulate`. The sampled plant and
controller they step (Phi, Gamma, L; A_d, B_d, C_d, D_d, H_d) are
:mod:`tail_buffet_ros.control_design.sampled_loop`'s:

    x_{k+1} = Phi x_k + Gamma V_k + L xi_k,   xi_k ~ N(0, I) from a seeded generator,
    raw_k = C_d x_c,k + D_d y_k,    V_k = limit(raw_k),
    x_c,k+1 = A_d x_c,k + B_d y_k + H_d (V_k - raw_k)

The controller limits its own command (:class:`VoltageLimiter`: the actuators' rating and slew
rate) and its state sees the voltage it commanded (anti-windup, ``Controller.Hc``). The applied
voltage is the command of the same sample, or of the previous one with ``delay_samples = 1`` (a
computation delay, as in the ROS loop); the plant clips again (never active in these loops).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control_design.sampled_loop import DiscreteController, DiscretePlant


@dataclass(frozen=True)
class SimulationResult:
    """Sampled histories: time (s), displacement at A (m), measurements, applied voltages (V)."""

    t: np.ndarray
    z_A: np.ndarray
    y: np.ndarray
    V: np.ndarray
    saturated_samples: int  # samples whose command the limiter changed


def white_noise(seed: int, n_steps: int, dim: int) -> np.ndarray:
    """Standard normal increments xi_k (n_steps, dim) of a seeded PCG64 generator."""
    return np.random.default_rng(seed).standard_normal((n_steps, dim))


class VoltageLimiter:
    """The actuators' rating on every command: |V| <= ``limit`` (V) and, when ``slew_rate`` (V/s)
    is finite, |V_k - V_k-1| <= slew_rate dt, as a piezo amplifier's current limit imposes.

    One instance per command stream: it remembers the last voltage it let through. A NaN
    command (a diverged controller) goes out as 0 V, never as NaN."""

    def __init__(
        self, limit: float = np.inf, slew_rate: float = np.inf, dt: float | None = None
    ) -> None:
        if np.isfinite(slew_rate) and dt is None:
            raise ValueError("a slew rate limit needs the sample period dt")
        self.limit = limit
        self.max_step = np.inf if not np.isfinite(slew_rate) else slew_rate * dt
        self.previous: np.ndarray | float = 0.0

    @property
    def active(self) -> bool:
        return bool(np.isfinite(self.limit) or np.isfinite(self.max_step))

    def bounds(self, previous: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) voltages allowed after ``previous``."""
        lo = np.maximum(-self.limit, previous - self.max_step)
        return lo, np.minimum(self.limit, previous + self.max_step)

    def apply(self, V: np.ndarray) -> np.ndarray:
        """The command let through (and remembered for the next slew step)."""
        if self.max_step == np.inf:  # scalar bounds: a third of the time at 1 kHz
            out = V.clip(-self.limit, self.limit)
        else:
            out = V.clip(*self.bounds(self.previous))
        if np.isnan(out).any():
            out = np.where(np.isnan(out), 0.0, out).clip(*self.bounds(self.previous))
        self.previous = out
        return out

    def reset(self) -> None:
        """The actuators are at zero (a resync after a gap, in which the plant applied zeros)."""
        self.previous = 0.0


class PlantStepper:
    """The sampled plant advanced one sample at a time (what the plant node runs).

    ``outputs()`` gives the measurements y_k and z_A,k of the current state; ``advance(V, xi)``
    applies the voltages V_k (clipped to the limit) with the unit increment xi_k. One product
    per sample for each (x_{k+1} = [Phi Gamma L] [x_k; V_k; xi_k]): each numpy call costs
    microseconds here, whatever its size.
    """

    def __init__(self, dplant: DiscretePlant, voltage_limit: float = np.inf) -> None:
        self.dplant, self.voltage_limit = dplant, voltage_limit
        n, m = dplant.Gamma.shape
        self._step = np.hstack([dplant.Phi, dplant.Gamma, dplant.L])
        self._outputs = np.vstack([dplant.C_meas, dplant.C_A[:1]])
        self._z = np.zeros(self._step.shape[1])
        self._n, self._m = n, m

    @property
    def x(self) -> np.ndarray:
        """The plant state x_k."""
        return self._z[: self._n]

    def outputs(self) -> tuple[np.ndarray, float]:
        """(y_k, z_A,k)."""
        out = self._outputs @ self.x
        return out[:-1], float(out[-1])

    def advance(self, V: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, bool]:
        """x_{k+1} = Phi x_k + Gamma clip(V_k) + L xi_k; returns (applied V, clipped?)."""
        applied = np.asarray(V, dtype=float).clip(-self.voltage_limit, self.voltage_limit)
        n, z = self._n, self._z
        z[n : n + self._m] = applied
        z[n + self._m :] = xi
        z[:n] = self._step @ z
        return applied, bool((applied != V).any())


class NoiseStream:
    """The unit increments xi_k of :func:`white_noise`, one sample at a time, drawn in blocks
    (one generator call per ``block`` samples; the same numbers as one block draw)."""

    def __init__(self, seed: int, dim: int, block: int = 1024) -> None:
        self._rng = np.random.default_rng(seed)
        self._dim, self._block = dim, block
        self._rows = np.zeros((0, dim))
        self._next = 0

    def draw(self) -> np.ndarray:
        """xi_k, then xi_k+1 at the next call."""
        if self._next == len(self._rows):
            self._rows = self._rng.standard_normal((self._block, self._dim))
            self._next = 0
        self._next += 1
        return self._rows[self._next - 1]


class FinNoise:
    """The unit increments xi_k of one fin of several buffeted by the same flow (twin tails):
    the buffet part a s_k + sqrt(1 - a^2) o_k of a stream s shared by every fin (``seed``) and
    the fin's own stream o (``fin_seed``); the sensor noise (the last ``n_sensor_noise``
    entries) is the fin's own. Two fins' buffet increments then correlate by rho = a^2, and
    with a^2 = sqrt(``coherence``) their cross-covariance is rho L L^T (x_k+1 = ... + L xi_k):
    the continuous buffet noises correlated by rho, so two identical fins' buffet loads have
    coherence rho^2 = ``coherence`` at every frequency and their open-loop responses the
    correlation coefficient rho."""

    def __init__(
        self, seed: int, fin_seed: int, dim: int, n_sensor_noise: int, coherence: float
    ) -> None:
        if not 0.0 <= coherence <= 1.0:
            raise ValueError(f"coherence = {coherence:g}; allowed: 0 to 1")
        self._shared, self._own = NoiseStream(seed, dim), NoiseStream(fin_seed, dim)
        self._n_buffet = dim - n_sensor_noise
        rho = float(np.sqrt(coherence))
        self._a, self._rest = float(np.sqrt(rho)), float(np.sqrt(1.0 - rho))
        self._xi = np.empty(dim)

    def draw(self) -> np.ndarray:
        """xi_k, then xi_k+1 at the next call."""
        shared, own, nb, xi = self._shared.draw(), self._own.draw(), self._n_buffet, self._xi
        xi[:nb] = self._a * shared[:nb] + self._rest * own[:nb]
        xi[nb:] = own[nb:]
        return xi


class ControllerStepper:
    """The sampled controller with its limiter: raw_k = C_d x_c,k + D_d y_k, V_k =
    limit(scale raw_k), x_c,k+1 = A_d x_c,k + B_d y_k + H_d (V_k - raw_k)."""

    def __init__(self, dctrl: DiscreteController, limiter: VoltageLimiter | None = None) -> None:
        self.dctrl = dctrl
        self.limiter = limiter or VoltageLimiter()
        nc = dctrl.Ad.shape[0]
        # One product per row block on z = [x_c; y_k] (each numpy call costs about a
        # microsecond here, whatever its size).
        self._z = np.zeros(nc + dctrl.Dd.shape[1])
        self._output = np.hstack([dctrl.Cd, dctrl.Dd])
        self._update = np.hstack([dctrl.Ad, dctrl.Bd])

    @property
    def xc(self) -> np.ndarray:
        """The controller state x_c,k."""
        return self._z[: self.dctrl.Ad.shape[0]]

    def command(self, y: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, bool]:
        """(V_k, limited?) answering measurement y_k, the output scaled by ``scale`` (a ramp)
        before the limiter; the state update sees V_k."""
        raw = self.raw(y)
        wanted = raw * scale if scale != 1.0 else raw
        V = self.limiter.apply(wanted)
        limited = bool((V != wanted).any())
        self.update(V, raw, limited or scale != 1.0)
        return V, limited

    def raw(self, y: np.ndarray) -> np.ndarray:
        """raw_k = C_d x_c,k + D_d y_k (y_k kept for :meth:`update`)."""
        z = self._z
        z[self.dctrl.Ad.shape[0] :] = y
        return self._output @ z

    def update(self, V: np.ndarray, raw: np.ndarray, differs: bool = True) -> None:
        """x_c,k+1 from the voltage V_k commanded (``differs``: V_k may differ from raw_k)."""
        nc = self.dctrl.Ad.shape[0]
        if nc:
            update = self._update @ self._z
            if differs:
                update += self.dctrl.Hd @ (V - raw)
            self._z[:nc] = update


class SwitchingController:
    """The controller of a loop that can be changed while it runs, without a bump (bumpless
    transfer): from the sample after :meth:`switch`, the running and the new controller both
    answer the same measurements for ``ramp`` samples and the command is their crossfade,
    V_k = limit((1 - a_j) raw_old + a_j raw_new) with a_j = j / (ramp + 1) on the j-th; then the
    new one runs alone. Both states are updated with the V_k commanded (their anti-windup terms,
    as in :class:`ControllerStepper`), so the new controller's estimator follows the loop from
    its first sample and neither winds up. ``ramp`` = 0: the new controller at once.
    One limiter for the whole stream: the rating and slew rate hold across the switch."""

    def __init__(self, dctrl: DiscreteController, limiter: VoltageLimiter, ramp: int) -> None:
        if ramp < 0:
            raise ValueError(f"ramp = {ramp}; allowed: >= 0 samples")
        self.limiter, self.ramp = limiter, ramp
        self.active = ControllerStepper(dctrl, limiter)
        self.incoming: ControllerStepper | None = None
        self._j = 0

    @property
    def dctrl(self) -> DiscreteController:
        """The controller the loop ends up with (the new one during a crossfade)."""
        return (self.incoming or self.active).dctrl

    @property
    def switching(self) -> bool:
        return self.incoming is not None

    def switch(self, dctrl: DiscreteController) -> None:
        """Change to ``dctrl`` (from rest) over the next ``ramp`` commands."""
        self.incoming, self._j = ControllerStepper(dctrl, self.limiter), 0
        if self.ramp == 0:
            self.active, self.incoming = self.incoming, None

    def restart(self) -> None:
        """The controller (the new one, a crossfade cut short) from rest."""
        self.active, self.incoming = ControllerStepper(self.dctrl, self.limiter), None

    def command(self, y: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, bool]:
        """(V_k, limited?) as :meth:`ControllerStepper.command`, crossfaded while switching."""
        if self.incoming is None:
            return self.active.command(y, scale)
        self._j += 1
        a = self._j / (self.ramp + 1)
        old, new = self.active.raw(y), self.incoming.raw(y)
        wanted = ((1.0 - a) * old + a * new) * scale
        V = self.limiter.apply(wanted)
        self.active.update(V, old)
        self.incoming.update(V, new)
        if self._j >= self.ramp:
            self.active, self.incoming = self.incoming, None
        return V, bool((V != wanted).any())


def simulate(
    dplant: DiscretePlant,
    dctrl: DiscreteController,
    xi: np.ndarray,
    voltage_limit: float = np.inf,
    delay_samples: int = 0,
    slew_rate: float = np.inf,
) -> SimulationResult:
    """Run the closed loop over the increments ``xi`` (n_steps, n_states) from rest, sample by
    sample with the same steppers as the ROS nodes (``slew_rate`` in V/s)."""
    if delay_samples not in (0, 1):
        raise ValueError(f"delay_samples = {delay_samples}; allowed: 0 or 1")
    n_steps = xi.shape[0]
    limiter = VoltageLimiter(voltage_limit, slew_rate, dplant.dt)
    plant, ctrl = PlantStepper(dplant, voltage_limit), ControllerStepper(dctrl, limiter)
    m = dplant.Gamma.shape[1]
    held = np.zeros(m)
    z_A = np.empty(n_steps)
    y_out = np.empty((n_steps, dplant.C_meas.shape[0]))
    V_out = np.empty((n_steps, m))
    saturated = 0
    for k in range(n_steps):
        y, z_A[k] = plant.outputs()
        command, limited = ctrl.command(y)
        saturated += int(limited)
        applied = held if delay_samples else command
        held = command
        y_out[k] = y
        V_out[k], _ = plant.advance(applied, xi[k])
    t = np.arange(n_steps) * dplant.dt
    return SimulationResult(t=t, z_A=z_A, y=y_out, V=V_out, saturated_samples=saturated)
