"""Closed-loop performance: the delay margin, analytic and against the sampled loop."""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.control_design.performance import delay_margin
from tail_buffet_ros.control_design.synthesis import design
from tail_buffet_ros.control_design.controller import static_controller
from tail_buffet_ros.control_design.sampled_loop import discretize_plant

from control_helpers import first_order_plant


@pytest.fixture(scope="module")
def problem(coarse_problem):
    return coarse_problem


def test_delay_margin_of_a_first_order_loop_is_analytic():
    a, k = 2.0, 10.0
    plant = first_order_plant(a)
    w_c = np.sqrt(k**2 - a**2)
    expected = (np.pi - np.arctan(w_c / a)) / w_c
    tau = delay_margin(
        plant, static_controller("k", np.array([[k]])), omega=np.linspace(0.1, 50.0, 20001)
    )
    assert tau == pytest.approx(expected, rel=1e-4)
    assert delay_margin(plant, static_controller("k", np.array([[0.5 * a]]))) == np.inf


def _loop_with_delay(p, K: np.ndarray, dt: float, d: int) -> np.ndarray:
    """Sampled static loop V_k = -K y_{k-d} (shift register of d commands); its Phi."""
    dp = discretize_plant(p, static_controller("k", K), dt)
    n, m = dp.Phi.shape[0], K.shape[0]
    size = n + d * m
    Phi = np.zeros((size, size))
    Phi[:n, :n] = dp.Phi
    Phi[:n, n + (d - 1) * m :] = dp.Gamma  # oldest command drives the plant
    Phi[n : n + m, :n] = -K @ p.C_y  # newest command
    for i in range(1, d):
        Phi[n + i * m : n + (i + 1) * m, n + (i - 1) * m : n + i * m] = np.eye(m)
    return Phi


def test_delay_margin_matches_the_sampled_loop_with_delayed_commands(problem):
    """The continuous delay margin brackets the largest stable whole-sample delay at 2 kHz."""
    p = problem.plant
    ctrl = design(p, "sof", 1e-11)
    tau = delay_margin(p, ctrl)
    dt = 5e-4
    stable = [
        np.max(np.abs(np.linalg.eigvals(_loop_with_delay(p, ctrl.K, dt, d)))) < 1
        for d in range(1, int(tau / dt) + 4)
    ]
    d_max = stable.index(False)  # first unstable delay in samples (1-based list offset)
    assert abs(d_max * dt - tau) <= 1.5 * dt
