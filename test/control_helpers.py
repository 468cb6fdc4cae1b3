"""What the control test files share: the weight, a first-order plant, batch-means errors."""

from __future__ import annotations

import dataclasses

import numpy as np

from tail_buffet_ros.control_design.plant import Plant
from tail_buffet_ros.nodes.parameters import ControllerParameters

RHO = 3e-11


def first_order_plant(a: float) -> Plant:
    """x' = -a x + u + w, y = x: G(s) = 1 / (s + a)."""
    one = np.ones((1, 1))
    return Plant(
        A=-a * one,
        B_u=one,
        B_w=one,
        C_y=one,
        C_A=one,
        C_acc=one,
        D_acc=0 * one,
        n_modes=1,
        n_aero_states=1,
        n_buffet_states=0,
        freq_hz=np.array([1.0]),
    )


def rms_and_error(x: np.ndarray, batches: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """rms of each column of ``x`` (samples along axis 0) and the standard error of that
    estimate, from the scatter of the rms of ``batches`` consecutive batches (each one far
    longer than the loops' correlation times, tenths of a second here, so nearly independent)."""
    n = len(x) // batches * batches
    batch_ms = np.mean(x[:n].reshape(batches, -1, x.shape[1]) ** 2, axis=1)
    se = np.std(np.sqrt(batch_ms), axis=0, ddof=1) / np.sqrt(batches)
    return np.sqrt(np.mean(x[:n] ** 2, axis=0)), se


def lockstep_loop(dplant, voltage_limit: float, n: int, command, draw):
    """The lockstep ROS loop's recursion, sample by sample, as the tests rebuild it offline:
    y_k and z_k from the plant, the command answering y_k (``command(k, y_k)``) applied over
    the next sample (the one-sample delay), the plant advanced with the increments
    ``draw(k)``; (z, applied V)."""
    from tail_buffet_ros.simulation.integrate import PlantStepper

    plant = PlantStepper(dplant, voltage_limit)
    held = np.zeros(dplant.Gamma.shape[1])
    z, V = np.empty(n), np.empty((n, held.size))
    for k in range(n):
        y, z[k] = plant.outputs()
        answer = command(k, y)
        V[k], _ = plant.advance(held, draw(k))
        held = answer
    return z, V


#: The controller node's ramp_in_s default.
RAMP_IN_S = next(
    f.default for f in dataclasses.fields(ControllerParameters) if f.name == "ramp_in_s"
)
RAMP_IN = round(RAMP_IN_S * 1000.0)  # its answers at the default tail's 1 kHz


def enabled_from(stepper, k_on: int, ramp: int = RAMP_IN):
    """The ``command`` of :func:`lockstep_loop` of a controller switched on from rest at
    sample ``k_on`` (zeros before: control off), its output ramped in from the zeros: scaled
    by j / (ramp + 1) on the j-th answer, j <= ``ramp`` (none at sample 0: the plant at rest)."""
    zeros = np.zeros(stepper.dctrl.Dd.shape[0])
    ramp = ramp if k_on > 0 else 0

    def command(k: int, y: np.ndarray) -> np.ndarray:
        if k < k_on:
            return zeros
        j = k - k_on + 1
        return stepper.command(y, j / (ramp + 1) if j <= ramp else 1.0)[0]

    return command
