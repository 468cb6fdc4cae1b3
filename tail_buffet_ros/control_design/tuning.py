"""Weight tuning: the largest rms reduction at A whose 3-sigma voltage stays within the limit.

The paper chose R-bar and Q-bar by trial and error. Here Q = C_A^T C_A and R = rho I, and rho is
swept on a log grid from light to heavy control: each design is evaluated exactly (Lyapunov), the
trade-off curve (reduction against rms voltage) is kept, and the feasible design (stable, 3 sigma
of every patch voltage <= the limit) with the largest reduction is refined by bisection on log rho
towards the voltage boundary. The ``sof`` iteration is continued from the previous, lighter design.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .performance import Statistics, close_loop, statistics
from .plant import Plant
from .synthesis import Controller, design

SIGMA = 3.0


@dataclass(frozen=True)
class TradeoffPoint:
    """One design of the sweep."""

    rho: float
    stable: bool
    reduction: float  # 1 - rms_A(closed) / rms_A(open)
    max_rms_V: float


@dataclass(frozen=True)
class Tuned:
    """The chosen design of one controller kind and its sweep."""

    controller: Controller
    stats: Statistics
    reduction: float
    curve: list[TradeoffPoint] = field(default_factory=list)
    feasible: bool = True


def tune(
    plant: Plant,
    name: str,
    voltage_limit: float,
    rho_grid: np.ndarray,
    sensor_noise: float,
    rms_open: float,
    refine: int = 12,
    hsv_tolerance: float = 0.0,
) -> Tuned:
    """Sweep ``rho_grid`` (descending = more control) and refine the best feasible design."""
    curve, best = [], None
    previous = None
    rhos = np.sort(rho_grid)[::-1]
    for rho in rhos:
        try:
            ctrl = design(
                plant,
                name,
                float(rho),
                sensor_noise,
                sof_start=previous.K if (name == "sof" and previous is not None) else None,
                hsv_tolerance=hsv_tolerance,
            )
        except (ValueError, np.linalg.LinAlgError):
            curve.append(TradeoffPoint(float(rho), False, np.nan, np.nan))
            continue
        st = statistics(close_loop(plant, ctrl))
        red = 1 - st.rms_A / rms_open if st.stable else np.nan
        curve.append(TradeoffPoint(float(rho), st.stable, red, st.max_rms_V))
        if st.stable and name == "sof":
            previous = ctrl
        if st.stable and SIGMA * st.max_rms_V <= voltage_limit and (best is None or red > best[2]):
            best = (ctrl, st, red)
    if best is None:
        ctrl = design(plant, name, float(rhos[0]), sensor_noise, hsv_tolerance=hsv_tolerance)
        st = statistics(close_loop(plant, ctrl))
        return Tuned(ctrl, st, 1 - st.rms_A / rms_open if st.stable else np.nan, curve, False)
    # Bisection between the best feasible rho and the next heavier-control grid point.
    ctrl, st, red = best
    lo = ctrl.rho
    heavier = [r for r in rhos if r < lo]
    if heavier and name != "off":
        hi = heavier[0]
        for _ in range(refine):
            mid = float(np.sqrt(lo * hi))
            try:
                trial = design(
                    plant,
                    name,
                    mid,
                    sensor_noise,
                    sof_start=ctrl.K if name == "sof" else None,
                    hsv_tolerance=hsv_tolerance,
                )
            except (ValueError, np.linalg.LinAlgError):
                hi = mid
                continue
            st_t = statistics(close_loop(plant, trial))
            red_t = 1 - st_t.rms_A / rms_open if st_t.stable else -np.inf
            if st_t.stable and SIGMA * st_t.max_rms_V <= voltage_limit and red_t >= red:
                ctrl, st, red, lo = trial, st_t, red_t, mid
            else:
                hi = mid
    return Tuned(ctrl, st, red, curve, True)
