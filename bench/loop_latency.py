"""Benchmark: the realtime SIL loop's timing, per set of ``tail-buffet sil`` options, under load.

Run: ``python bench/loop_latency.py [--duration S] [--rounds N] [--variant NAME=OPTIONS ...]
[--busy N] [--pingpong] [--json]``. Each variant is one ``tail-buffet sil --mode realtime
--open-loop-s 0 --closed-loop-s S`` with OPTIONS appended (e.g. ``--variant
"no-fifo=--sched-priority 0"``; default: one variant ``default``, sil's defaults; ``NAME@DIR=...``
runs the package of the checkout DIR, first on PYTHONPATH, for an A/B of code). Variants run
in interleaved rounds, never at the same time (two cores), each on its own random ROS domain with
loopback discovery. With ``--busy N``, N CPU-bound Python processes (a busy loop each, normal
priority, bounded to the run's length plus a margin) run beside every sil run. With
``--pingpong`` each round also times a plain rclpy ping-pong at the same rate (two processes,
``bench/ros_peers.py``), the floor this machine sets for a round trip.

Per run, from the plant's last diagnostics and the recording:
- stale ticks: ticks that applied the previous command (``missed_commands`` / samples);
- deadline misses: ticks more than one period late, as a fraction of the samples;
- round trip p50/p99/max (publish of y_k to the DDS reception of its answer, plant side), tick
  lateness p99/max, the achieved sensor rate over the recording's log times;
- lost commands (samples without an answer in the recording), the largest |V| on
  ``/tail/voltage_cmd`` against the rating, and the 1-minute load average before the run;
- the resident memory of each node (sampled every 5 s from /proc): after ``--warmup-s`` and at
  the end, and the growth in between (a soak: ``--duration 600``); the CPU time each node used
  per plant sample, start-up included (so from runs of 30 s or more; a steadier figure than
  the timing ones on a shared machine).

Targets (issue 11): stale <= 0.1 %, deadline misses <= 0.05 %, round trip p99 <= 0.6 ms, zero
lost; with busy processes stale <= 0.5 %, zero lost, rate >= 99.5 % of 1 kHz; never |V| above
the rating. PASS/MISS per target (all rounds); the exit code is 0 either way.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from harness import peer_result, ros_env, start_peer, stop, venv_command, verdict
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages

from tail_buffet_ros.config.tail import load_config

RATE_HZ = 1000.0
FIGURES = (
    "stale_fraction",
    "deadline_miss_fraction",
    "round_trip_p50_s",
    "round_trip_p99_s",
    "round_trip_max_s",
    "lateness_p99_s",
    "lateness_max_s",
    "rate_hz",
    "lost_commands",
    "max_abs_command_V",
)
BUSY_LOOP = "import time\nend = time.monotonic() + {s}\nwhile time.monotonic() < end:\n    pass\n"


def achieved_rate(mcap: Path, topic: str = "/tail/sensors") -> float | None:
    """Messages of ``topic`` per second over the span of their log (reception) times."""
    first = last = None
    n = 0
    with open(mcap, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=[topic]):
            first = message.log_time if first is None else first
            last = message.log_time
            n += 1
    return (n - 1) / (1e-9 * (last - first)) if n > 1 and last > first else None


def max_abs_command(mcap: Path) -> float:
    """The largest |V| of any channel published on /tail/voltage_cmd."""
    peak = 0.0
    for m in read_ros2_messages(str(mcap), topics=["/tail/voltage_cmd"]):
        peak = max(peak, max((abs(v) for v in m.ros_msg.effort), default=0.0))
    return peak


NODES = ("plant_node", "controller_node", "recorder_node")


def _node_pids(domain: str) -> dict[str, int]:
    """The pids of the suite's nodes on ROS domain ``domain`` (their module in the command
    line, the domain in the environment)."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            env = (entry / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() not in env:
            continue
        for node in NODES:
            if f"tail_buffet_ros.nodes.{node}".encode() in argv:
                found[node] = int(entry.name)
    return found


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a process so far."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class NodeWatch(threading.Thread):
    """Every 5 s, the resident memory and CPU time of the nodes of one run (bounded by it)."""

    def __init__(self, domain: str) -> None:
        super().__init__(daemon=True)
        self.domain, self.samples = domain, []  # (seconds since start, {node: MB})
        self.cpu_s: dict[str, float] = {}  # node: CPU seconds used, at the last sample
        self.stopped = threading.Event()

    def run(self) -> None:
        start = time.monotonic()
        pids: dict[str, int] = {}
        while not self.stopped.wait(5.0):
            if len(pids) < len(NODES):
                pids = _node_pids(self.domain)
            rss = {n: _rss_mb(pid) for n, pid in pids.items()}
            self.samples.append((time.monotonic() - start, rss))
            for n, pid in pids.items():
                used = _cpu_s(pid)
                if used is not None:
                    self.cpu_s[n] = used

    def growth(self, warmup_s: float) -> dict[str, dict[str, float]]:
        """Per node: MB after the warm-up, at the last sample, and the difference."""
        out = {}
        for node in NODES:
            series = [(t, r[node]) for t, r in self.samples if r.get(node) is not None]
            later = [mb for t, mb in series if t >= warmup_s]
            if len(later) >= 2:
                out[node] = {"after_warmup_mb": later[0], "end_mb": later[-1],
                             "growth_mb": later[-1] - later[0]}  # fmt: skip
        return out


def run_suite(
    duration: float,
    options: list[str],
    busy: int,
    config: str | None,
    warmup_s: float,
    code: str | None = None,
) -> dict:
    """One realtime SIL run with ``options`` (and ``busy`` busy loops beside it; ``code``: a
    checkout to run instead of the installed package)."""
    load = float(Path("/proc/loadavg").read_text().split()[0])
    env = ros_env()
    if code:
        env["PYTHONPATH"] = code
    watch = NodeWatch(env["ROS_DOMAIN_ID"])
    watch.start()
    hogs = [
        subprocess.Popen([sys.executable, "-c", BUSY_LOOP.format(s=duration + 120)])
        for _ in range(busy)
    ]
    tmp = tempfile.mkdtemp(prefix="bench_loop_")  # kept where the run fails (its logs)
    cmd = venv_command("tail-buffet", "tail_buffet_ros.cli.main") + [
        "sil",
        "--mode",
        "realtime",
        "--open-loop-s",
        "0",
        "--closed-loop-s",
        str(duration),
        "--out",
        str(Path(tmp) / "sil"),
        "--json",
        "-q",
        *options,
    ]
    cmd += ["--config", config] if config else []
    try:
        # cwd: not a checkout (``python -m`` puts it ahead of PYTHONPATH).
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp)
    finally:
        watch.stopped.set()
        for h in hogs:
            h.kill()
            h.wait()
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        return {"failed": last, "kept": tmp, "load_1min_before": load}
    s = json.loads(proc.stdout)
    rate = achieved_rate(Path(s["mcap"]))
    peak = max_abs_command(Path(s["mcap"]))
    shutil.rmtree(tmp)
    plant = {k: _number(v) for k, v in s["diagnostics"]["plant_node"].items()}
    n = plant["samples"]
    return {
        "stale_fraction": plant["missed_commands"] / n,
        "deadline_miss_fraction": plant["deadline_misses"] / n,
        "round_trip_p50_s": plant["round_trip_p50_s"],
        "round_trip_p99_s": plant["round_trip_p99_s"],
        "round_trip_max_s": plant["round_trip_max_s"],
        "lateness_p99_s": plant["lateness_p99_s"],
        "lateness_max_s": plant["lateness_max_s"],
        "rate_hz": rate,
        "lost_commands": float(s["lost_commands"]),
        # Of those, the samples the controller stepped but did not answer by design (a newer
        # one had come, or it came too late to matter); the rest got no answer at all.
        "unanswered_by_design": sum(
            float(s["diagnostics"]["controller_node"].get(k, 0))
            for k in ("skipped_samples", "late_samples")
        ),
        "max_abs_command_V": peak,
        "voltage_limit_V": load_config(config).control.voltage_limit,
        "samples": n,
        "scheduling": {
            node: s["diagnostics"][node].get("scheduling", "?")
            for node in ("plant_node", "controller_node")
        },
        "load_1min_before": load,
        "busy_processes": busy,
        "memory": watch.growth(warmup_s),
        "cpu_ms_per_sample": {k: 1e3 * v / n for k, v in watch.cpu_s.items()},
    }


def _number(v: object) -> object:
    try:
        return float(v)
    except (TypeError, ValueError):
        return v


def run_pingpong(duration: float, rate: float) -> dict:
    """The two-process rclpy ping-pong at ``rate``."""
    env = ros_env()  # one domain for the pair
    echo = start_peer("echo", env)
    try:
        ping = start_peer("ping", env, "--duration", str(duration), "--rate", str(rate))
        result = peer_result(ping, timeout=3 * duration + 60)
        result["echoed"] = peer_result(echo, interrupt=True)["echoed"]
    finally:
        stop(echo)
    return result


def targets(run: dict) -> dict[str, bool]:
    """The issue's targets for one run (the busy ones when processes ran beside it)."""
    rate_ok = run["rate_hz"] is not None and run["rate_hz"] >= 0.995 * RATE_HZ
    safe = {
        "|V| <= rating": run["max_abs_command_V"] <= run["voltage_limit_V"],
        "memory growth < 5 MB": all(m["growth_mb"] < 5.0 for m in run["memory"].values()),
    }
    if run["busy_processes"]:
        return {
            "stale <= 0.5 %": run["stale_fraction"] <= 0.005,
            "zero lost": run["lost_commands"] == 0,
            "1 kHz held": rate_ok,
            **safe,
        }
    return {
        "stale <= 0.1 %": run["stale_fraction"] <= 0.001,
        "deadline misses <= 0.05 %": run["deadline_miss_fraction"] <= 0.0005,
        "round trip p99 <= 0.6 ms": run["round_trip_p99_s"] <= 0.6e-3,
        "zero lost": run["lost_commands"] == 0,
        **safe,
    }


def _row(name: str, r: dict) -> str:
    if "failed" in r:
        return f"{name:18s} FAILED: {r['failed']} (kept: {r['kept']})"
    return (
        f"{name:18s} stale {100 * r['stale_fraction']:6.3f} %  deadline "
        f"{100 * r['deadline_miss_fraction']:6.3f} %  rt p50/p99/max "
        f"{1e3 * r['round_trip_p50_s']:.3f}/{1e3 * r['round_trip_p99_s']:.3f}/"
        f"{1e3 * r['round_trip_max_s']:.1f} ms  late p99/max {1e3 * r['lateness_p99_s']:.3f}/"
        f"{1e3 * r['lateness_max_s']:.1f} ms  {r['rate_hz'] or 0:.1f} Hz  lost "
        f"{r['lost_commands']:.0f} ({r.get('unanswered_by_design', 0):.0f} skipped or late)  "
        f"max|V| {r['max_abs_command_V']:.0f} V  cpu/sample plant/controller/recorder "
        + "/".join(f"{r.get('cpu_ms_per_sample', {}).get(n, float('nan')):.2f}" for n in NODES)
        + f" ms  (load {r['load_1min_before']:.2f})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of each run")
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds")
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=OPTIONS",
        help="a named set of extra sil options (repeatable; default: default=)",
    )
    parser.add_argument("--busy", type=int, default=0, help="busy processes beside each run")
    parser.add_argument("--pingpong", action="store_true", help="also the rclpy ping-pong")
    parser.add_argument(
        "--warmup-s", type=float, default=30.0, help="memory growth counted from here on"
    )
    parser.add_argument("--config", default=None, help="tail config (default: packaged)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    variants, code = {}, {}
    for text in args.variant or ["default="]:
        name, _, options = text.partition("=")
        name, _, code[name] = name.partition("@")
        variants[name] = shlex.split(options)
    runs: dict[str, list[dict]] = {name: [] for name in variants}
    pingpong = []
    for i in range(args.rounds):
        if args.pingpong:
            print(f"round {i + 1}: ping-pong ({args.duration:g} s)", file=sys.stderr)
            pingpong.append(run_pingpong(args.duration, RATE_HZ))
        for name, options in variants.items():
            print(f"round {i + 1}: {name} ({args.duration:g} s)", file=sys.stderr, flush=True)
            started = time.monotonic()
            runs[name].append(
                run_suite(
                    args.duration, options, args.busy, args.config, args.warmup_s, code[name]
                )
            )
            print(
                f"  {_row(name, runs[name][-1])}  [{time.monotonic() - started:.0f} s]",
                file=sys.stderr,
            )
    done = {n: [r for r in rs if "failed" not in r] for n, rs in runs.items()}
    result = {
        "duration_s": args.duration,
        "busy_processes": args.busy,
        "variants": {n: " ".join(o) for n, o in variants.items()},
        "runs": runs,
        "failed_runs": {n: len(runs[n]) - len(rs) for n, rs in done.items()},
        "median": {
            n: {k: statistics.median(r[k] or 0.0 for r in rs) for k in FIGURES}
            for n, rs in done.items()
            if rs
        },
        "targets": {
            n: {t: all(targets(r)[t] for r in rs) for t in targets(rs[0])}
            for n, rs in done.items()
            if rs
        },
        "pingpong": pingpong,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(
        f"{args.duration:g} s realtime runs, {args.rounds} round(s), {args.busy} busy process(es)"
    )
    for name in variants:
        for r in runs[name]:
            if "failed" in r:
                print(_row(name, r))
        if not done[name]:
            continue
        print(_row(f"{name} (median)", {**done[name][0], **result["median"][name]}))
        for t, ok in result["targets"][name].items():
            print(f"    {t:28s} {verdict(ok)}")
        for i, r in enumerate(done[name], 1):
            grown = ", ".join(
                f"{n} {m['after_warmup_mb']:.1f} -> {m['end_mb']:.1f} MB"
                for n, m in r["memory"].items()
            )
            print(f"    run {i} resident memory after {args.warmup_s:g} s: {grown or 'n/a'}")
    for i, b in enumerate(pingpong, 1):
        print(
            f"ping-pong round {i}: p50 {1e3 * b['round_trip_p50_s']:.3f} ms, p99 "
            f"{1e3 * b['round_trip_p99_s']:.3f} ms, over one period "
            f"{100 * b['over_period_fraction']:.3f} %, lost {b['lost']}"
        )


if __name__ == "__main__":
    main()
