"""Sensor placement study: greedy choice of velocity-sensor points for the best ``sof`` design.

[1] leaves its four sensor points open (its figure of them did not survive). Candidates are a grid
of planform points; sensors are added one at a time, each time the candidate whose addition gives
the largest rms reduction at A of the ``sof`` design tuned to the voltage limit (forward greedy
selection: the full search over all sets of four is C(n, 4) tunings).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

from ..config.tail import TailConfig
from .tail_design import ControlProblem
from .plant import Plant
from .tuning import tune_to

log = logging.getLogger(__name__)


def candidate_points(
    config: TailConfig, chord_fractions=(0.15, 0.5, 0.85), span_fractions=(0.4, 0.6, 0.8, 1.0)
) -> np.ndarray:
    """(n, 2) planform points on a (chord fraction, span fraction) grid."""
    g = config.geometry
    pts = []
    for eta in span_fractions:
        y = eta * g.span
        for xi in chord_fractions:
            pts.append((g.x_leading_edge(y) + xi * g.chord(y), y))
    return np.array(pts)


def with_sensors(problem: ControlProblem, xy: np.ndarray) -> Plant:
    """The plant with its velocity outputs at the points ``xy`` (n, 2)."""
    n = problem.plant.n_modes
    w, _ = problem.aero.structure.mode_shapes_at(xy, n)
    C_y = np.zeros((len(xy), problem.plant.n_states))
    C_y[:, n : 2 * n] = w
    return dataclasses.replace(problem.plant, C_y=C_y)


@dataclass(frozen=True)
class PlacementStep:
    """One greedy round: the chosen point and the reduction with the sensors chosen so far."""

    point: tuple[float, float]
    reduction: float
    candidates: list[tuple[tuple[float, float], float]]


#: The voltage boundary to 1 %: enough to rank sensor positions.
PLACEMENT_TOLERANCE = 1e-2


def reduction_with(
    problem: ControlProblem, config: TailConfig, xy: np.ndarray, rho_grid: np.ndarray
) -> float:
    """Tuned ``sof`` rms reduction at A with sensors at ``xy``."""
    plant = with_sensors(problem, xy)
    tuned = tune_to(
        config.control, plant, "sof", problem.rms_open, rho_grid, tolerance=PLACEMENT_TOLERANCE
    )
    return float(tuned.reduction) if tuned.feasible else float("nan")


def greedy_placement(
    problem: ControlProblem,
    config: TailConfig,
    candidates: np.ndarray,
    n_sensors: int = 4,
    rho_grid: np.ndarray | None = None,
) -> list[PlacementStep]:
    """Forward greedy selection of ``n_sensors`` candidate points."""
    rho_grid = np.geomspace(1e-12, 1e-9, 7) if rho_grid is None else rho_grid
    chosen: list[int] = []
    steps = []
    for round_ in range(n_sensors):
        scores = []
        for i in range(len(candidates)):
            if i in chosen:
                continue
            red = reduction_with(problem, config, candidates[chosen + [i]], rho_grid)
            scores.append((i, red))
        best_i, best_red = max(scores, key=lambda s: -np.inf if np.isnan(s[1]) else s[1])
        chosen.append(best_i)
        steps.append(
            PlacementStep(
                point=tuple(map(float, candidates[best_i])),
                reduction=best_red,
                candidates=[(tuple(map(float, candidates[i])), r) for i, r in scores],
            )
        )
        log.info(
            "placement: sensor %d at (%.3f, %.3f) m: sof reduction %.1f %%",
            round_ + 1,
            *candidates[best_i],
            100 * best_red,
        )
    return steps
