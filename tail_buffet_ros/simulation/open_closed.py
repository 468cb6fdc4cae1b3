"""The open- and closed-loop comparison of ``tail-buffet simulate`` (Figs. 9-11 of [1]): both
sampled loops run on the same noise sequence, with the exact (Lyapunov, PSD) figures of the
same loops beside the simulated ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control_design.performance import Statistics
from ..control_design.tail_design import ControlProblem
from ..control_design.tuning import Tuned
from ..config.tail import TailConfig
from ..metrics import first_mode_band, peak_reduction_pct, reduction_pct, rms
from ..quality import warn
from .windowed import FastResult, WindowedLoop
from .integrate import white_noise
from ..control_design.sampled_loop import (
    DiscreteLoop,
    discrete_loop,
    discretize_controller,
    discretize_plant,
    displacement_psd,
    loop_statistics,
)
from .sampled_tail import actuator_rating


@dataclass(frozen=True)
class LoopComparison:
    """Both loops of one run ("open", "closed"), simulated and exact."""

    dt: float
    settle_samples: int
    loops: dict[str, DiscreteLoop]
    runs: dict[str, FastResult]
    exact: dict[str, Statistics]  # Lyapunov statistics of the sampled loops
    rms: dict[str, float]  # simulated rms at A after the settling time
    peak_reduction_pct: float  # first-mode PSD peak, exact PSDs of the loops

    @property
    def reduction_pct(self) -> float:
        return reduction_pct(self.rms["open"], self.rms["closed"])

    @property
    def exact_reduction_pct(self) -> float:
        return reduction_pct(self.exact["open"].rms_A, self.exact["closed"].rms_A)

    @property
    def closed_rms_voltage(self) -> np.ndarray:
        """Simulated rms voltage of each patch after the settling time (V)."""
        return rms(self.runs["closed"].V[self.settle_samples :], axis=0)


def compare_loops(
    cfg: TailConfig,
    problem: ControlProblem,
    open_loop: Tuned,
    closed_loop: Tuned,
    duration_s: float,
    seed: int,
) -> LoopComparison:
    """Simulate both loops for ``duration_s`` on seed ``seed``'s noise, limited to the rating;
    warns when the sampled closed loop is unstable (its figures are the limiter's then)."""
    s = cfg.simulation
    dt = 1.0 / s.rate_hz
    n_steps = int(round(duration_s * s.rate_hz))
    settle = int(round(s.settle_s * s.rate_hz))
    tuned = {"open": open_loop, "closed": closed_loop}
    dplants = {
        k: discretize_plant(problem.plant, t.controller, dt, cfg.control.sensor_noise)
        for k, t in tuned.items()
    }
    # The same sequence for both loops: the buffet's increments, then the sensors' (a
    # full-state loop has no sensor noise and takes the first columns only).
    xi = white_noise(seed, n_steps, max(d.L.shape[1] for d in dplants.values()))
    loops, runs = {}, {}
    for k, t in tuned.items():
        dplant = dplants[k]
        loops[k] = discrete_loop(dplant, discretize_controller(t.controller, dt), s.delay_samples)
        runs[k] = WindowedLoop(loops[k]).run(xi[:, : dplant.L.shape[1]], *actuator_rating(cfg))
    exact = {k: loop_statistics(loop) for k, loop in loops.items()}
    f1 = problem.plant.freq_hz[0]
    band = first_mode_band(f1)
    psd = {k: displacement_psd(loop, band, dt) for k, loop in loops.items()}
    if not exact["closed"].stable:
        warn(
            f"simulate: the sampled {closed_loop.controller.name} loop ({s.rate_hz:g} Hz, "
            f"{s.delay_samples} sample(s) of delay) is unstable; only the voltage limit bounds "
            f"it ({100 * runs['closed'].saturated_samples / n_steps:.0f} % of samples clipped), "
            "so its reduction is not a controller's"
        )
    return LoopComparison(
        dt=dt,
        settle_samples=settle,
        loops=loops,
        runs=runs,
        exact=exact,
        rms={k: float(rms(r.z_A[settle:])) for k, r in runs.items()},
        peak_reduction_pct=peak_reduction_pct(band, psd["open"], psd["closed"], f1),
    )
