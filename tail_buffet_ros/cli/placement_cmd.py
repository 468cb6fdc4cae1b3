"""``tail-buffet placement``: greedy velocity-sensor placement for the best ``sof`` design."""

from __future__ import annotations

import argparse
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``placement``."""
    parser.add_argument("--n-sensors", type=int, default=4, help="sensors to place (default 4)")
    parser.add_argument(
        "--chord-fractions",
        type=float,
        nargs="+",
        default=[0.15, 0.5, 0.85],
        help="candidate chord fractions (default 0.15 0.5 0.85)",
    )
    parser.add_argument(
        "--span-fractions",
        type=float,
        nargs="+",
        default=[0.4, 0.6, 0.8, 1.0],
        help="candidate span fractions (default 0.4 0.6 0.8 1.0)",
    )


def run_placement(args: argparse.Namespace) -> dict[str, Any]:
    """Run the greedy study and compare with the config's sensors."""
    import numpy as np

    from ..control_design.placement import candidate_points, greedy_placement, reduction_with
    from ..control_design.tail_design import control_problem
    from ..structure.mesh import patch_corners
    from .model_cmd import planform_outline

    cfg = args.tail
    for name, values in (
        ("--chord-fractions", args.chord_fractions),
        ("--span-fractions", args.span_fractions),
    ):
        if not all(0.0 <= v <= 1.0 for v in values):
            raise ValueError(f"{name} {values}; allowed: fractions from 0 to 1")
    candidates = candidate_points(cfg, tuple(args.chord_fractions), tuple(args.span_fractions))
    if not 1 <= args.n_sensors <= len(candidates):
        raise ValueError(
            f"--n-sensors {args.n_sensors}; allowed: 1 to {len(candidates)} "
            f"(the number of candidates)"
        )
    problem = control_problem(cfg)
    steps = greedy_placement(problem, cfg, candidates, args.n_sensors)
    current = np.array([[p.x, p.y] for p in cfg.sensors])
    current_red = reduction_with(problem, cfg, current, np.geomspace(1e-12, 1e-9, 7))
    summary: dict[str, Any] = {
        "candidates": candidates.tolist(),
        "greedy": [{"point": list(s.point), "reduction_pct": 100 * s.reduction} for s in steps],
        "config_sensors": current.tolist(),
        "config_sensors_reduction_pct": 100 * current_red,
    }
    if args.out is not None:
        from ..analysis.loop_plots import plot_placement

        args.out.mkdir(parents=True, exist_ok=True)
        first = np.array([r for _, r in steps[0].candidates])
        path = plot_placement(
            args.out / "placement.png",
            planform_outline(cfg),
            [patch_corners(cfg, j) for j in range(len(cfg.patches))],
            candidates,
            first,
            [s.point for s in steps],
            [s.reduction for s in steps],
            current,
        )
        summary["artifacts"] = [str(path)]
    return summary
