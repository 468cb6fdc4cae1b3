"""``tail-buffet sil``: the ROS 2 software-in-the-loop run, recorded and analysed.

The models are built (or read from the cache) here first, so the nodes start in about a second;
then plant, controller and recorder run as subprocesses on one ROS domain (``ROS_DOMAIN_ID`` if
set, else a random one of 1-101, so that two runs on a machine almost never meet), DDS discovery
on loopback. The record ``OUT/sil.mcap`` is analysed as ``tail-buffet analyze`` does, with its
plots in ``OUT``.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import tempfile
from pathlib import Path
from typing import Any

from ..exceptions import SilError
from ..config.tail import default_config_path
from ..nodes.ros_env import fifo_permitted, random_domain_id
from ..controllers import OUTPUT_CONTROLLER_NAMES
from .arguments import add_controller, add_namespace, add_tails
from .. import interface

log = logging.getLogger(__name__)
#: SCHED_FIFO priority of the loop nodes where permitted: above every normal task (the
#: recorder, the supervisor, whatever else runs), below the kernel's own real-time threads.
DEFAULT_PRIORITY = 50
#: The plant's final poll before each tick (us). Off: on two cores 200 us of polling cost the
#: plant 0.14 ms of CPU per sample and more late ticks (bench/loop_latency.py).
DEFAULT_SPIN_US = 0.0
#: Foxglove's default WebSocket port (what its app proposes for a new connection).
FOXGLOVE_PORT = 8765


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``sil``."""
    parser.add_argument(
        "--mode",
        choices=("lockstep", "realtime"),
        default="realtime",
        help="realtime: wall-clock rate; lockstep: the plant waits for every command",
    )
    parser.add_argument(
        "--open-loop-s", type=float, default=12.0, metavar="S", help="plant seconds, control off"
    )
    parser.add_argument(
        "--closed-loop-s", type=float, default=12.0, metavar="S", help="plant seconds, control on"
    )
    add_controller(parser, OUTPUT_CONTROLLER_NAMES, "output controller")
    parser.add_argument(
        "--seed", type=int, default=None, help="noise seed (default: simulation.seed)"
    )
    add_namespace(parser, "of the three nodes")
    add_tails(
        parser,
        "twin tails: a plant and a controller per fin, in /<name> (e.g. left,right), their "
        "buffet loads of coherence simulation.fin_coherence, one recorder",
    )
    parser.add_argument(
        "--foxglove",
        type=_port,
        nargs="?",
        const=FOXGLOVE_PORT,
        default=None,
        metavar="PORT",
        help="serve the run live to Foxglove over its WebSocket protocol on 127.0.0.1:PORT "
        f"(default port {FOXGLOVE_PORT}; 0: any free one); the run's layout in "
        "OUT/foxglove_layout.json",
    )
    parser.add_argument(
        "--sched-priority",
        type=int,
        default=None,
        metavar="P",
        help="SCHED_FIFO priority (1-99) of the plant and the controller; 0: normal scheduling "
        f"(default: {DEFAULT_PRIORITY} in realtime mode where this process may use real-time "
        "scheduling, else 0)",
    )
    # Defaults as measured by bench/loop_latency.py (docs/realtime-and-faults.md): what
    # helped on two cores is on, what did not is there to try on other machines.
    parser.add_argument(
        "--lock-memory",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="mlockall in the plant and the controller (default: off: no gain measured here, "
        "500 MB more resident memory per node)",
    )
    parser.add_argument(
        "--freeze-gc",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="gc.freeze() in the plant and the controller after start-up (default: on)",
    )
    parser.add_argument(
        "--tick-spin-us",
        type=float,
        default=DEFAULT_SPIN_US,
        metavar="US",
        help="the plant polls for its tick over this last part of each period instead of "
        f"sleeping (default: {DEFAULT_SPIN_US:g}; 0: sleep to the tick)",
    )
    for node in ("plant", "controller"):
        parser.add_argument(
            f"--{node}-cpus",
            type=_cpu_list,
            default=(),
            metavar="LIST",
            help=f"CPUs the {node} runs on, e.g. 1 or 0,1 (default: any)",
        )


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: a TCP port 0 to 65535")
    return port


def _cpu_list(text: str) -> tuple[int, ...]:
    try:
        cpus = tuple(int(c) for c in text.split(",") if c.strip())
    except ValueError:
        cpus = (-1,)
    if not cpus or min(cpus) < 0:
        raise argparse.ArgumentTypeError(f"{text!r}; allowed: CPU numbers, e.g. 1 or 0,1")
    return cpus


def real_time_text(plan) -> str:
    """The levers a run asked for, e.g. ``SCHED_FIFO 50, memory locked, GC frozen``."""
    parts = [f"SCHED_FIFO {plan.sched_priority}" if plan.sched_priority else "SCHED_OTHER"]
    parts += ["memory locked"] * plan.lock_memory + ["GC frozen"] * plan.freeze_gc
    parts += [f"tick spin {plan.tick_spin_s * 1e6:g} us"] * (plan.tick_spin_s > 0)
    parts += [f"{n} CPUs {','.join(map(str, c))}" for n, c in plan.cpus.items() if c]
    return ", ".join(parts)


def _check(args: argparse.Namespace) -> None:
    if args.no_cache:
        raise ValueError(
            "sil runs its nodes on the cached models; --no-cache is not available here (the "
            "cache key already covers every input: a changed config builds new models)"
        )
    if args.out is None:
        raise ValueError("sil needs --out DIR (the recording, logs and plots go there)")
    if not (args.open_loop_s >= 0 and args.closed_loop_s >= 0):
        raise ValueError("--open-loop-s and --closed-loop-s must be >= 0")
    if args.open_loop_s + args.closed_loop_s <= 0:
        raise ValueError("--open-loop-s + --closed-loop-s must be > 0")
    if args.sched_priority is not None and not 0 <= args.sched_priority <= 99:
        raise ValueError(f"--sched-priority = {args.sched_priority}; allowed: 0 to 99")
    if not 0 <= args.tick_spin_us <= 10_000:
        raise ValueError(f"--tick-spin-us = {args.tick_spin_us:g}; allowed: 0 to 10000")
    if args.tails and args.namespace != interface.NAMESPACE:
        raise ValueError("--tails puts each fin in /<name>; leave out --namespace")


def run_sil_command(args: argparse.Namespace) -> dict[str, Any]:
    """Warm the cache, run the nodes, analyse the recording."""
    from ..analysis.replay import analyze
    from ..analysis.recording import read_recording
    from ..nodes.message_auth import write_key
    from ..simulation.sampled_tail import sampled_controller, sampled_plant
    from .analyze_cmd import replay_plots

    _check(args)
    cfg = args.tail
    controller = args.controller or cfg.control.controller
    log.info("sil: models for the nodes (cached after the first run)")
    problem, _ = sampled_plant(cfg)
    tuned, _ = sampled_controller(cfg, controller, problem=problem)
    os.environ.setdefault("ROS_DOMAIN_ID", random_domain_id())
    from ..nodes.supervisor import run_sil  # ROS starts here, not at import

    plan = _plan(args, controller)
    # The layout of this run's channels and namespaces, for the live view and for opening the
    # recording in Foxglove afterwards.
    from ..analysis.foxglove_layout import layout_json

    layout = args.out / "foxglove_layout.json"
    args.out.mkdir(parents=True, exist_ok=True)
    layout.write_text(layout_json(cfg, [f.namespace for f in plan.fins]))
    log.info("sil: Foxglove layout of this run: %s", layout)
    wall_limit = 120.0 + (5.0 if args.mode == "realtime" else 60.0) * plan.duration_s
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM as Ctrl-C
    # A fresh key per run, in a folder only this user can enter, gone with the run: no other
    # process on the domain can command the plant, nor replay an earlier run's commands.
    with tempfile.TemporaryDirectory(prefix="tail_buffet_key_") as key_dir:
        plan.auth_key_file = write_key(Path(key_dir) / "loop.key")
        try:
            run = run_sil(plan, wall_limit)
        finally:
            signal.signal(signal.SIGTERM, previous)
    planned = int(round(plan.duration_s * cfg.simulation.rate_hz))
    design = {
        "design_rms_open": tuned.rms_open,
        "design_rms_closed": tuned.stats.rms_A,
        "design_reduction_pct": 100 * tuned.reduction,
    }
    if plan.tails:
        from .analyze_cmd import analyze_tails

        summary = analyze_tails(plan.mcap, plan.tails, cfg.simulation.settle_s, None, args.out)
        for name, fin in summary["fins"].items():
            _check_samples(fin["n_samples"], planned, f"/{name}: ", plan.mcap, run["logs"])
        return {"mode": args.mode, "controller": controller, **design, **run, **summary}
    result = analyze(read_recording(plan.mcap, plan.namespace), cfg.simulation.settle_s)
    _check_samples(result.summary["n_samples"], planned, "", plan.mcap, run["logs"])
    summary: dict[str, Any] = {
        "mode": args.mode,
        "controller": controller,
        "sched_priority": plan.sched_priority,
        "real_time": plan.metadata["real_time"],
        # What the design stage predicts (the sampled loop's Lyapunov statistics), for
        # comparison with the record.
        **design,
        **run,
        **result.summary,
    }
    summary["artifacts"] = [str(p) for p in replay_plots(args.out, result)]
    return summary  # written to OUT/summary.json by the command line, with the provenance


def _check_samples(n: int, planned: int, fin: str, mcap: Path, logs: str) -> None:
    if n < planned:  # e.g. the plant was stopped from outside
        raise SilError(
            f"the recording has {fin}{n} of the {planned} planned samples ({mcap}); see {logs}"
        )


def _plan(args: argparse.Namespace, controller: str):
    """The supervisor's plan of the run the arguments ask for, its metadata for the
    recording included."""
    from ..nodes.supervisor import SilPlan

    cfg = args.tail
    plan = SilPlan(
        tail_config=(args.config or default_config_path()).resolve(),
        out=args.out,
        mode=args.mode,
        open_loop_s=args.open_loop_s,
        closed_loop_s=args.closed_loop_s,
        controller=controller,
        seed=args.seed if args.seed is not None else cfg.simulation.seed,
        # Lockstep has no deadline, and a loop running flat out under SCHED_FIFO starved the
        # recorder (11,477 of 12,000 samples recorded): real-time priority in realtime only.
        sched_priority=(
            args.sched_priority
            if args.sched_priority is not None
            else DEFAULT_PRIORITY * (fifo_permitted() and args.mode == "realtime")
        ),
        lock_memory=args.lock_memory,
        freeze_gc=args.freeze_gc,
        tick_spin_s=1e-6 * args.tick_spin_us,
        cpus={
            interface.PLANT_NODE: args.plant_cpus,
            interface.CONTROLLER_NODE: args.controller_cpus,
        },
        namespace=args.namespace,
        foxglove_port=args.foxglove,
        tails=args.tails,
        metadata={
            "namespace": ",".join(f"/{t}" for t in args.tails) or args.namespace,
            "tails": ",".join(args.tails),
            "fin_coherence": str(cfg.simulation.fin_coherence),
            "rate_hz": str(cfg.simulation.rate_hz),
            "settle_s": str(cfg.simulation.settle_s),
            "controller": controller,
            "open_loop_s": str(args.open_loop_s),
            "closed_loop_s": str(args.closed_loop_s),
            "config": str(args.config or default_config_path()),
        },
    )
    plan.metadata["sched_priority"] = str(plan.sched_priority)
    plan.metadata["real_time"] = real_time_text(plan)
    return plan
