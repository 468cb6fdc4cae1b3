"""Benchmark: messages per second ``recorder_node`` writes to MCAP vs a plain counting subscriber.

Run: ``python bench/recorder_throughput.py [--rate R] [--duration S] [--rounds N] [--json]``.
Side by side, in interleaved rounds (never at the same time: two cores), each on its own random
ROS domain with loopback discovery, the same publisher process (``bench/ros_peers.py burst``:
Float64MultiArray of 4 values, paced at R/s for S s once the subscriber has matched and 1 s more,
the nodes' reliable QoS ``DATA_QOS``) sends into

- ``recorder_node`` recording that one topic (``-p topics:=['/bench/x']``); stopped with SIGINT
  1 s after the publisher has all its messages acknowledged, then the MCAP is read back: messages
  recorded, their rate over the span of their log (DDS reception) times, the file finalised
  (summary with statistics present);
- the baseline: a plain rclpy subscriber (``ros_peers.py count``, SingleThreadedExecutor) that
  only counts, its rate over the span of its DDS reception times.

Target: >= 10,000 msg/s recorded with nothing lost. PASS/MISS; exit code 0 either way.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import peer_result, ros_env, start_peer, stop, venv_command, verdict
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

TOPIC = "/bench/x"
TARGET_RATE = 10_000.0
AFTER_SEND_S = 1.0  # before SIGINT: the subscriber takes what it holds


def read_mcap(path: Path) -> dict:
    """Messages, their log-time rate and whether the summary was written."""
    n, first, last = 0, None, None
    with open(path, "rb") as f:  # streaming: also counts an unfinished file
        for record in StreamReader(f, skip_magic=False).records:
            if isinstance(record, Message):
                first = record.log_time if first is None else first
                last = record.log_time
                n += 1
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        finalised = summary is not None and summary.statistics is not None
    except Exception:  # a truncated file has no readable summary
        finalised = False
    span = 1e-9 * (last - first) if n > 1 else 0.0
    return {"recorded": n, "rate_hz": (n - 1) / span if span > 0 else None, "finalised": finalised}


def burst_into(env: dict, rate: float, duration: float) -> dict:
    """Run the publisher (its subscriber already started); its result."""
    pub = start_peer(
        "burst", env, "--topic", TOPIC, "--rate", str(rate), "--duration", str(duration)
    )
    result = peer_result(pub, timeout=duration + 90)
    time.sleep(AFTER_SEND_S)
    return result


def run_recorder(rate: float, duration: float) -> dict:
    env = ros_env()
    with tempfile.TemporaryDirectory(prefix="bench_rec_") as tmp:
        path = Path(tmp) / "throughput.mcap"
        cmd = venv_command("recorder_node", "tail_buffet_ros.nodes.recorder_node") + [
            "--ros-args",
            "-p",
            f"output:={path}",
            "-p",
            f"topics:=['{TOPIC}']",  # a YAML list: a bare string is rejected
        ]
        with open(Path(tmp) / "recorder.log", "w") as log:
            rec = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
            try:
                sent = burst_into(env, rate, duration)
            finally:
                code = stop(rec)
        if code != 0:
            text = Path(log.name).read_text(errors="replace")
            raise RuntimeError(f"recorder_node ended with code {code}:\n{text[-2000:]}")
        recorded = read_mcap(path)
    return {**recorded, "sent": sent}


def run_counter(rate: float, duration: float) -> dict:
    env = ros_env()
    counter = start_peer("count", env, "--topic", TOPIC)
    try:
        sent = burst_into(env, rate, duration)
        counted = peer_result(counter, interrupt=True)
    finally:
        stop(counter)
    return {"recorded": counted["received"], "rate_hz": counted["rate_hz"], "sent": sent}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=TARGET_RATE, help="messages per second")
    parser.add_argument("--duration", type=float, default=5.0, help="seconds of sending")
    parser.add_argument("--rounds", type=int, default=1, help="interleaved rounds")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    rounds = []
    for i in range(args.rounds):
        print(f"round {i + 1}: recorder_node", file=sys.stderr)
        rec = run_recorder(args.rate, args.duration)
        print(f"round {i + 1}: counting subscriber (baseline)", file=sys.stderr)
        base = run_counter(args.rate, args.duration)
        for r in (rec, base):
            r["lost"] = r["sent"]["sent"] - r["recorded"]
        ratio = rec["rate_hz"] / base["rate_hz"] if rec["rate_hz"] and base["rate_hz"] else None
        ok = (
            rec["sent"]["rate_hz"] >= TARGET_RATE * 0.995
            and rec["rate_hz"] is not None
            and rec["rate_hz"] >= TARGET_RATE * 0.995
            and rec["lost"] == 0
            and rec["finalised"]
        )
        rounds.append({"recorder": rec, "baseline": base, "ratio": ratio, "target_met": ok})
    if args.json:
        print(json.dumps({"rounds": rounds, "target_met": all(r["target_met"] for r in rounds)}))
        return
    for i, r in enumerate(rounds, 1):
        print(f"round {i}: {args.rate:g} msg/s requested for {args.duration:g} s")
        for name, x in (("recorder_node", r["recorder"]), ("counting sub", r["baseline"])):
            s = x["sent"]
            extra = f", finalised {x['finalised']}" if "finalised" in x else ""
            rate = "n/a" if x["rate_hz"] is None else f"{x['rate_hz']:8.0f}"
            print(
                f"  {name:14s} sent {s['sent']:7d} at {s['rate_hz']:7.0f}/s (acked {s['acked']}), "
                f"received {x['recorded']:7d} at {rate}/s, lost {x['lost']}{extra}"
            )
        ratio = "n/a" if r["ratio"] is None else f"{r['ratio']:.2f}x"
        print(f"  recorded rate / counting-subscriber rate: {ratio}")
    ok = all(r["target_met"] for r in rounds)
    print(f"target >= {TARGET_RATE:,.0f} msg/s recorded, nothing lost: {verdict(ok)}")


if __name__ == "__main__":
    main()
