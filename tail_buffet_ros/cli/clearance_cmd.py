"""``tail-buffet clearance``: a design checked over the tail's uncertainty set on Dask."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..controllers import OUTPUT_CONTROLLER_NAMES
from ..quality import warn
from .arguments import add_controller
from .control_cmd import with_controller

#: Random draws of the set besides its 16 corners, and the workers, by default.
DEFAULT_POINTS = 240
DEFAULT_WORKERS = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``clearance``."""
    add_controller(parser, OUTPUT_CONTROLLER_NAMES)
    parser.add_argument(
        "--points",
        type=int,
        default=DEFAULT_POINTS,
        help=f"Latin-hypercube draws besides the 16 corners (default {DEFAULT_POINTS})",
    )
    parser.add_argument("--seed", type=int, default=1, help="the draws' seed (default 1)")
    parser.add_argument(
        "--workers",
        type=int,
        default=DEFAULT_WORKERS,
        help=f"Dask workers (a local cluster on 127.0.0.1; 1: in this process; default "
        f"{DEFAULT_WORKERS})",
    )


def _checked(args: argparse.Namespace) -> None:
    if not 0 <= args.points <= 100000:
        raise ValueError(f"--points {args.points} is invalid; allowed: 0 to 100000")
    if not 1 <= args.workers <= 64:
        raise ValueError(f"--workers {args.workers} is invalid; allowed: 1 to 64")
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed} is invalid; allowed: >= 0")


def run_clearance_command(args: argparse.Namespace) -> dict[str, Any]:
    """Tune (or load) the design, evaluate it at every point, summarise, plot."""
    _checked(args)
    import time

    from ..control_design.tail_design import control_problem, tuned_controller
    from ..study import clearance

    cfg = with_controller(args.tail, args.controller)
    tuned = tuned_controller(cfg, control_problem(cfg))
    points = clearance.clearance_points(cfg, args.points, args.seed)
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if done == total or done % max(1, total // 10) == 0:
            print(f"clearance: {done} / {total} points", file=sys.stderr, flush=True)

    if args.workers > 1:
        from ..study.cluster import study_client

        with study_client("local", args.workers) as client:
            result = clearance.run_clearance(
                cfg, tuned.controller, points, clearance.cluster_mapper(client), progress
            )
    else:
        result = clearance.run_clearance(cfg, tuned.controller, points, progress=progress)
    summary = clearance.summarize(cfg, tuned.controller.name, result)
    summary["seconds"] = time.perf_counter() - t0
    summary["workers"] = args.workers
    print(f"clearance: {summary['verdict']}", file=sys.stderr)
    if not summary["cleared"]:
        warn(f"clearance: {summary['verdict']}")
    if args.out is not None:
        from ..analysis.study_plots import plot_clearance

        args.out.mkdir(parents=True, exist_ok=True)
        clearance.write_table(args.out / "clearance.csv", result)
        (args.out / "clearance.json").write_text(json.dumps(summary, indent=2) + "\n")
        plot = plot_clearance(
            args.out / "clearance.png", points, result.rows, cfg.control.requirements
        )
        summary["artifacts"] = [
            str(args.out / "clearance.csv"),
            str(args.out / "clearance.json"),
            str(plot),
        ]
    return summary
