"""The ``tail-buffet`` command: one subcommand per stage, each reading the same tail config.

Every subcommand takes ``--config PATH`` (default: the packaged ``config/tail_buffet.yaml``),
``--out DIR`` for artifacts and ``--json`` for a one-object machine-readable summary on stdout;
with ``--out`` that summary is also ``DIR/summary.json``, with the warnings and the provenance
(:mod:`..io.provenance`), which ``tail-buffet report`` reads.
Progress and diagnostics go to stderr. Results that may be unreliable (:mod:`..quality`) are
printed there as ``WARNING:`` lines and listed under ``warnings`` in the summary; ``--strict``
makes them exit with :data:`EXIT_WARNINGS`.

A subcommand module imports at its top only what its options need (argparse, the registries, the
config's names); what it runs is imported inside its functions. So ``--help`` and argument
errors load no numerical library (``test_cli_imports``): 0.22 s here, against 2.6 s when every
subcommand's dependencies loaded up front.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from ..exceptions import ConfigError, DataFileError, DimensionError, SilError
from ..io import cache, provenance
from ..config.tail import default_config_path, load_config
from ..quality import collected
from . import (
    aero_cmd,
    analyze_cmd,
    buffet_cmd,
    clearance_cmd,
    control_cmd,
    layout_cmd,
    model_cmd,
    placement_cmd,
    recover_cmd,
    report_cmd,
    sil_cmd,
    study_cmd,
)

#: The variables by which a user sets the BLAS threads; with none set a run uses one.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

#: Exit codes: bad input or a failed run; a run that completed with warnings under --strict.
EXIT_ERROR, EXIT_WARNINGS = 2, 3

Runner = Callable[[argparse.Namespace], dict[str, Any]]
#: name -> (help, runner, function adding the command's own options or None)
COMMANDS: dict[str, tuple[str, Runner, Callable[[argparse.ArgumentParser], None] | None]] = {
    "model": (
        "structural FE model with piezo patches and its modal reduction (Eqs. 1-17)",
        model_cmd.run_model,
        None,
    ),
    "aero": (
        "doublet-lattice GAFs, minimum-state fit, aeroelastic state space, flutter (Eqs. 18-30)",
        aero_cmd.run_aero,
        aero_cmd.add_arguments,
    ),
    "buffet": (
        "buffet cross-PSD, POD and colorizing filters as a white-noise state space (Eqs. 31-53)",
        buffet_cmd.run_buffet,
        buffet_cmd.add_arguments,
    ),
    "design": (
        "tune a controller to the voltage limit; eigenvalues, delay margin, export (Eqs. 54-63)",
        control_cmd.run_design,
        control_cmd.add_design_arguments,
    ),
    "simulate": (
        "open- and closed-loop simulation with the same buffet noise (Figs. 8-11)",
        control_cmd.run_simulate,
        control_cmd.add_simulate_arguments,
    ),
    "clearance": (
        "a design checked over the uncertainty set on Dask: stability, margins, alleviation",
        clearance_cmd.run_clearance_command,
        clearance_cmd.add_arguments,
    ),
    "placement": (
        "greedy velocity-sensor placement for the best static output feedback",
        placement_cmd.run_placement,
        placement_cmd.add_arguments,
    ),
    "layout": (
        "actuator layout study: patch grids within an added-mass budget, screened and verified",
        layout_cmd.run_layout,
        layout_cmd.add_arguments,
    ),
    "study": (
        "design study on Dask: flight envelope, robustness and Monte Carlo over a spec's axes",
        study_cmd.run_study_command,
        study_cmd.add_arguments,
    ),
    "sil": (
        "ROS 2 software-in-the-loop run: plant, controller and recorder nodes, then analysis",
        sil_cmd.run_sil_command,
        sil_cmd.add_arguments,
    ),
    "analyze": (
        "statistics and plots of a recorded SIL run (MCAP): rms reduction, latency, losses",
        analyze_cmd.run_analyze,
        analyze_cmd.add_arguments,
    ),
    "recover": (
        "rewrite a truncated recording (recorder killed, disk full) as a complete MCAP file",
        recover_cmd.run_recover,
        recover_cmd.add_arguments,
    ),
    "report": (
        "one self-contained HTML report of a run's folder (figures, targets, plots, provenance)",
        report_cmd.run_report,
        report_cmd.add_arguments,
    ),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``tail-buffet``."""
    parser = argparse.ArgumentParser(prog="tail-buffet", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (help_text, _, add_arguments) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument(
            "--config",
            type=Path,
            default=None,
            help="tail YAML (default: the packaged config/tail_buffet.yaml)",
        )
        p.add_argument("--out", type=Path, default=None, help="folder for artifacts (npz, png)")
        p.add_argument(
            "--json",
            action="store_true",
            help="print one JSON summary object on stdout (and nothing else)",
        )
        p.add_argument("--no-cache", action="store_true", help="rebuild, ignoring cached models")
        p.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
        p.add_argument(
            "--strict",
            action="store_true",
            help=f"exit with {EXIT_WARNINGS} when a result comes with warnings (scripted studies)",
        )
        if add_arguments is not None:
            add_arguments(p)
    return parser


@contextlib.contextmanager
def one_blas_thread():
    """One BLAS thread unless the user chose (:data:`BLAS_THREAD_VARIABLES`), for this run and
    the processes it starts. The dense algebra here is small (a few hundred states at most, the
    DLM split over processes already), where a second thread gained nothing in the largest
    solve (the FE model: 4.5-5.5 s either way, four alternating runs at load 4.3) and its
    spin-waiting on a busy machine costs a factor of 3-8 (a cached ``simulate`` 3.0-3.1 s with
    one thread, 19.5-23.6 s with two, at load 4 here)."""
    if any(v in os.environ for v in BLAS_THREAD_VARIABLES):
        yield
        return
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # read when numpy loads, here and in children
    if "numpy" not in sys.modules:
        yield
        return
    from threadpoolctl import threadpool_limits  # numpy already loaded (main called in-process)

    with threadpool_limits(1, user_api="blas"):
        yield


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``tail-buffet``; returns the process exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    started = provenance.now()
    logging.basicConfig(
        level=logging.WARNING if args.quiet else logging.INFO,
        stream=sys.stderr,
        format="%(message)s",
    )
    logging.getLogger("skfem").setLevel(logging.WARNING)
    logging.getLogger("matplotlib").setLevel(logging.WARNING)
    cache.set_enabled(not args.no_cache)  # the one switch every builder reads
    with collected() as warned, one_blas_thread():
        try:
            args.tail = load_config(args.config)
            summary = COMMANDS[args.command][1](args)
        except (ConfigError, DataFileError, DimensionError, SilError, ValueError) as err:
            failed: BaseException | None = err
        except KeyboardInterrupt as err:
            failed = err
        else:
            failed = None
    for message in warned:
        print(f"tail-buffet: WARNING: {message}", file=sys.stderr)
    if isinstance(failed, KeyboardInterrupt):
        print("tail-buffet: interrupted", file=sys.stderr)
        return 130
    if failed is not None:
        print(f"tail-buffet: error: {failed}", file=sys.stderr)
        return EXIT_ERROR
    summary["warnings"] = warned
    if args.out is not None and args.command != "report":  # what `tail-buffet report` reads
        config_path = args.config if args.config is not None else default_config_path()
        summary["provenance"] = provenance.provenance(args.command, argv, config_path, started)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif args.command == "report":
        print(f"report: {summary['report']}")
    else:
        for key, value in summary.items():
            print(f"{key}: {value}")
    return EXIT_WARNINGS if args.strict and warned else 0


if __name__ == "__main__":
    sys.exit(main())
