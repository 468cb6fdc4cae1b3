"""``tail-buffet analyze FILE.mcap``: statistics and plots of a recorded SIL run (no ROS)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, TYPE_CHECKING

from .arguments import add_namespace, add_tails

if TYPE_CHECKING:
    from ..analysis.replay import Analysis


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``analyze``."""
    parser.add_argument("mcap", type=Path, help="recording (.mcap) of the recorder node")
    parser.add_argument(
        "--settle",
        type=float,
        default=None,
        metavar="S",
        help="seconds left out after the start and after the switch "
        "(default: simulation.settle_s of the config)",
    )
    parser.add_argument(
        "--switch-time",
        type=float,
        default=None,
        metavar="S",
        help="plant time of the switch to closed loop (default: the first nonzero applied "
        "voltage)",
    )
    add_namespace(parser, "the suite ran in")
    add_tails(
        parser,
        "a twin-tail run (sil --tails): each fin in /<name>, and how their responses correlate",
    )


def run_analyze(args: argparse.Namespace) -> dict[str, Any]:
    """Read and analyse the recording; plots in ``--out``."""
    from ..analysis.replay import analyze
    from ..analysis.recording import read_recording

    settle = args.settle if args.settle is not None else args.tail.simulation.settle_s
    if args.tails:
        return analyze_tails(args.mcap, args.tails, settle, args.switch_time, args.out)
    result = analyze(read_recording(args.mcap, args.namespace), settle, args.switch_time)
    summary = result.summary
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        summary["artifacts"] = [str(p) for p in replay_plots(args.out, result)]
    return summary


def analyze_tails(
    mcap: Path, tails: tuple[str, ...], settle: float, switch: float | None, out: Path | None
) -> dict[str, Any]:
    """A twin-tail recording: each fin's analysis (``fins``; plots in ``out``/<fin>) and how
    the first two fins' responses correlate (``inter_fin``, ``inter_fin.png``)."""
    from ..analysis.loop_plots import plot_inter_fin
    from ..analysis.replay import analyze, inter_fin
    from ..analysis.recording import read_recording

    results = {n: analyze(read_recording(mcap, f"/{n}"), settle, switch) for n in tails}
    first, second = (results[n] for n in tails[:2])
    pair = inter_fin(first, second)
    summary: dict[str, Any] = {
        "tails": list(tails),
        "fins": {n: r.summary for n, r in results.items()},
        "inter_fin": {k: v for k, v in pair.items() if k not in ("lags_s", "cross_correlation")},
    }
    if out is not None:
        artifacts = []
        for name, result in results.items():
            (out / name).mkdir(parents=True, exist_ok=True)
            artifacts += replay_plots(out / name, result)
        histories = {n: (r.monitor.t, r.monitor.z) for n, r in results.items()}
        artifacts.append(plot_inter_fin(out / "inter_fin.png", histories, pair))
        summary["artifacts"] = [str(p) for p in artifacts]
    return summary


def replay_plots(out: Path, result: Analysis) -> list[Path]:
    """Displacement and voltage histories, and when there are data for them, the PSDs of both
    segments and the latency histogram."""
    from ..analysis.loop_plots import (
        plot_latency_histogram,
        plot_replay_displacement,
        plot_replay_psd,
        plot_voltages,
    )

    m, s = result.monitor, result.summary
    paths = [
        plot_replay_displacement(
            out / "displacement_A.png", m.t, m.z, result.switch_s, result.settle_s
        ),
        plot_voltages(out / "voltages.png", m.t, m.V),
    ]
    if result.psd is not None:
        f, g_open, g_closed = result.psd
        spectra = {"open loop": g_open, "closed loop": g_closed}
        paths.append(plot_replay_psd(out / "psd_A.png", f, spectra, result.first_mode_hz))
    if result.latencies_s.size:
        paths.append(
            plot_latency_histogram(
                out / "latency.png", result.latencies_s, s["latency_p50_s"], s["latency_p99_s"]
            )
        )
    return paths
