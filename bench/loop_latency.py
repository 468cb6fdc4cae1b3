"""Benchmark: sensor-to-command round trip of the realtime SIL loop vs a plain rclpy ping-pong.

Run: ``python bench/loop_latency.py [--duration S] [--rounds N] [--json]``. Side by side, in
interleaved rounds (never at the same time: two cores), each on its own random ROS domain with
loopback discovery:

- the suite: ``tail-buffet sil --mode realtime --open-loop-s 0 --closed-loop-s S`` (plant at
  the tail's rate, controller on the whole time, recorder), its output in a temporary folder. The
  round trip is reported twice: the plant's own (publish of y_k to the DDS reception of the
  command answering it, last ``plant_node`` diagnostics) and the recorder's (log times of sample
  and command). Achieved rate: sensor samples over the span of their log times;
- the baseline: two processes (``bench/ros_peers.py ping`` / ``echo``), a stamped JointState at
  the same rate from a timer echoed back, SingleThreadedExecutor, the nodes' QoS (reliable,
  keep last); round trip from publish to DDS reception of the echo, as the plant measures it.

Targets: 1 kHz sustained (achieved >= 99.5 % of it and no deadline miss), p99 of the
round trip < 1.5 ms (the plant's measurement), zero lost commands (the recording's analysis).
PASS/MISS per target; the exit code is 0 either way.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from harness import peer_result, ros_env, start_peer, stop, venv_command, verdict
from mcap.reader import make_reader

RATE_HZ = 1000.0
P99_TARGET_S = 1.5e-3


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


def run_suite(duration: float, config: str | None) -> dict:
    """One realtime SIL run; the latency facts of its JSON summary."""
    with tempfile.TemporaryDirectory(prefix="bench_loop_") as tmp:
        out = Path(tmp) / "sil"
        cmd = venv_command("tail-buffet", "tail_buffet_ros.cli.main") + [
            "sil",
            "--mode",
            "realtime",
            "--open-loop-s",
            "0",
            "--closed-loop-s",
            str(duration),
            "--out",
            str(out),
            "--json",
        ]
        cmd += ["--config", config] if config else []
        proc = subprocess.run(cmd, capture_output=True, text=True, env=ros_env())
        if proc.returncode != 0:
            raise RuntimeError(f"tail-buffet sil failed ({proc.returncode}):\n{proc.stderr}")
        s = json.loads(proc.stdout)
        rate = achieved_rate(Path(s["mcap"]))
    plant = s["diagnostics"]["plant_node"]
    samples, commands = int(plant["samples"]), int(plant["commands"])
    return {
        "rate_hz": rate,
        "target_rate_hz": s["rate_hz"],
        "plant_p50_s": plant["round_trip_p50_s"],
        "plant_p99_s": plant["round_trip_p99_s"],
        "plant_max_s": plant["round_trip_max_s"],
        "recorder_p50_s": s["latency_p50_s"],
        "recorder_p99_s": s["latency_p99_s"],
        "recorder_max_s": s["latency_max_s"],
        "lost_commands": s["lost_commands"],
        "missed_commands": int(plant["missed_commands"]),
        "deadline_misses": int(plant["deadline_misses"]),
        "samples": samples,
        "commands_received_by_plant": commands,
        "messages": s["messages"],
        "wall_time_s": s["wall_time_s"],
    }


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


def targets(suite: dict) -> dict[str, bool]:
    rate_ok = suite["rate_hz"] is not None and suite["rate_hz"] >= 0.995 * RATE_HZ
    return {
        "1 kHz sustained": rate_ok and suite["deadline_misses"] == 0,
        "p99 < 1.5 ms": suite["plant_p99_s"] < P99_TARGET_S,
        "zero lost commands": suite["lost_commands"] == 0,
    }


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def times(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}x"


def ms(x: float | None) -> str:
    return "   n/a" if x is None else f"{1e3 * x:6.3f}"


def report(rounds: list[dict]) -> None:
    for i, r in enumerate(rounds, 1):
        s, b = r["suite"], r["baseline"]
        print(f"round {i}: suite {r['duration_s']:g} s realtime at {s['target_rate_hz']:g} Hz")
        print("                         p50 ms   p99 ms   max ms")
        print(
            f"  suite, plant side      {ms(s['plant_p50_s'])}   {ms(s['plant_p99_s'])}"
            f"   {ms(s['plant_max_s'])}"
        )
        print(
            f"  suite, recorder side   {ms(s['recorder_p50_s'])}   {ms(s['recorder_p99_s'])}"
            f"   {ms(s['recorder_max_s'])}"
        )
        print(
            f"  rclpy ping-pong        {ms(b['round_trip_p50_s'])}   "
            f"{ms(b['round_trip_p99_s'])}   {ms(b['round_trip_max_s'])}"
        )
        print(
            f"  ratio suite/ping-pong: plant p50 {times(r['ratio_plant_p50'])}, p99 "
            f"{times(r['ratio_plant_p99'])}; recorder p50 {times(r['ratio_recorder_p50'])}, "
            f"p99 {times(r['ratio_recorder_p99'])}"
        )
        print(
            f"  suite: achieved {s['rate_hz']:.1f} Hz, {s['samples']} samples, "
            f"{s['commands_received_by_plant']} commands at the plant, lost "
            f"{s['lost_commands']} (recording), missed {s['missed_commands']}, deadline misses "
            f"{s['deadline_misses']}"
        )
        print(
            f"  ping-pong: achieved {b['rate_hz']:.1f} Hz, sent {b['sent']}, "
            f"answered {b['received']}, lost {b['lost']}"
        )
    for name in rounds[0]["targets"]:
        ok = all(r["targets"][name] for r in rounds)
        print(f"target {name:20s} {verdict(ok)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0, help="seconds of each run")
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds")
    parser.add_argument("--config", default=None, help="tail config (default: packaged)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    rounds = []
    for i in range(args.rounds):
        print(f"round {i + 1}: ping-pong baseline ({args.duration:g} s)", file=sys.stderr)
        baseline = run_pingpong(args.duration, RATE_HZ)
        print(f"round {i + 1}: tail-buffet sil ({args.duration:g} s)", file=sys.stderr)
        suite = run_suite(args.duration, args.config)
        ratios = {
            f"ratio_{side}_{q}": _ratio(suite[f"{side}_{q}_s"], baseline[f"round_trip_{q}_s"])
            for side in ("plant", "recorder")
            for q in ("p50", "p99")
        }
        rounds.append(
            {
                "duration_s": args.duration,
                "suite": suite,
                "baseline": baseline,
                **ratios,
                "targets": targets(suite),
            }
        )
    if args.json:
        passed = {n: all(r["targets"][n] for r in rounds) for n in rounds[0]["targets"]}
        median = {
            k: statistics.median(r[k] for r in rounds)
            for k in ("ratio_plant_p50", "ratio_plant_p99")
            if all(r[k] is not None for r in rounds)
        }
        print(json.dumps({"rounds": rounds, "targets": passed, "median": median}, indent=2))
    else:
        report(rounds)


if __name__ == "__main__":
    main()
