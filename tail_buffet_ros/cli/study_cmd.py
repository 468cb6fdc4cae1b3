"""``tail-buffet study``: a design study on Dask (:mod:`..study.run`)."""

from __future__ import annotations

import argparse
import logging
import re
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

MAX_WORKERS = 256
_TCP = re.compile(r"^tcp://[A-Za-z0-9.\-\[\]:]+:\d{1,5}$")


def scheduler_argument(text: str) -> str:
    """``--scheduler``: ``local`` or ``tcp://HOST:PORT``."""
    if text == "local" or _TCP.match(text):
        return text
    raise argparse.ArgumentTypeError(f"{text!r}; allowed: local or tcp://HOST:PORT")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``study``."""
    parser.add_argument(
        "--spec",
        type=Path,
        required=True,
        metavar="FILE.yaml",
        help="the study spec (shipped: config/studies/envelope.yaml, monte_carlo.yaml)",
    )
    parser.add_argument(
        "--scheduler",
        type=scheduler_argument,
        default="local",
        help="local (a LocalCluster on 127.0.0.1) or tcp://HOST:PORT of a running scheduler",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        help=f"worker processes of the local cluster, 1 to {MAX_WORKERS} (default 2)",
    )
    parser.add_argument(
        "--restart", action="store_true", help="recompute every point (ignore cached points)"
    )


def run_study_command(args: argparse.Namespace) -> dict[str, Any]:
    """Run the study; results.csv, summary.json and plots in --out."""
    from ..config.study import load_study_spec
    from ..config.tail import load_config
    from ..study.run import run_study, summarize
    from ..study.cluster import study_client

    if args.out is None:
        raise ValueError("study: --out DIR is required (results.csv, summary.json, plots)")
    if not 1 <= args.workers <= MAX_WORKERS:
        raise ValueError(f"--workers {args.workers}; allowed: 1 to {MAX_WORKERS}")
    study = load_study_spec(args.spec)
    config = load_config(study.base) if study.base is not None else args.tail
    log.info("study: %d points, %s controller", study.n_points, study.controller)
    with study_client(args.scheduler, args.workers) as client:
        result = run_study(
            study,
            config,
            args.out,
            client=client,
            resume=not args.restart,
            progress=not args.quiet,
        )
    summary = {"spec": str(args.spec), "scheduler": args.scheduler, **summarize(study, result)}
    artifacts = [args.out / "results.csv", args.out / "summary.json"]
    artifacts += study_plots(study, result.rows, args.out)
    summary["artifacts"] = [str(p) for p in artifacts]
    return summary  # written to OUT/summary.json by the command line, with the provenance


def study_plots(study, rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """Heat maps over the spec's two axes, histograms of the Monte Carlo metrics, fixed against
    redesigned (when the rows have both)."""
    from ..analysis.study_plots import (
        STUDY_MAPS,
        plot_fixed_vs_redesigned,
        plot_study_heatmaps,
        plot_study_histograms,
    )
    from ..study.run import PERCENTILES, heatmap_grid

    ok = [r for r in rows if not r.get("error")]
    paths = []
    if study.plots.heatmap_axes is not None and ok:
        x, y = study.plots.heatmap_axes
        grids = {name: heatmap_grid(ok, x, y, name) for name in STUDY_MAPS}
        paths.append(plot_study_heatmaps(out / "heatmaps.png", x, y, grids))
    if study.samples and ok:
        values = {
            name: [r[name] for r in ok if isinstance(r.get(name), (int, float))]
            for name in study.plots.histograms
        }
        values = {k: v for k, v in values.items() if v}
        if values:
            paths.append(plot_study_histograms(out / "histograms.png", values, PERCENTILES))
    pairs = [
        (r["reduction_pct"], r["redesign_reduction_pct"])
        for r in ok
        if r.get("reduction_pct") is not None and r.get("redesign_reduction_pct") is not None
    ]
    if pairs:
        fixed, redesigned = zip(*pairs)
        paths.append(
            plot_fixed_vs_redesigned(
                out / "fixed_vs_redesigned.png", fixed, redesigned, "rms reduction at A (%)"
            )
        )
    return paths
