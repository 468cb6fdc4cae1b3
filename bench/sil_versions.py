"""Benchmark: the realtime SIL loop of this checkout against another checkout of the package.

Run: ``python bench/sil_versions.py --baseline DIR [--duration S] [--rounds N] [--json]``, with
DIR a checkout (e.g. ``git worktree add /tmp/base <commit>``). In interleaved rounds (never at
the same time: two cores) each runs ``tail-buffet sil --mode realtime --open-loop-s 0
--closed-loop-s S`` with its own code first on ``PYTHONPATH``, on its own random ROS domain
with loopback discovery, the same venv and model cache. Per run: the plant's missed commands
(a tick that applied the previous command) and deadline misses as fractions of the samples,
its round trip p50/p99, the recording's samples without an answer, and /proc/loadavg before the
run. The medians over the rounds are printed side by side with their ratio (this / baseline).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from harness import ros_env

FIGURES = (
    "missed_fraction",
    "deadline_miss_fraction",
    "round_trip_p50_s",
    "round_trip_p99_s",
    "unanswered_samples",
)
HERE = Path(__file__).resolve().parents[1]


def one_run(code: Path, duration: float) -> dict[str, float]:
    env = ros_env()
    env["PYTHONPATH"] = str(code)
    load = Path("/proc/loadavg").read_text().split()[0]
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "tail_buffet_ros.cli.main", "sil", "--mode", "realtime"]
        cmd += ["--open-loop-s", "0", "--closed-loop-s", str(duration), "--out", out]
        # cwd: not a checkout, since ``python -m`` puts the working directory ahead of
        # PYTHONPATH (run from one, both sides would run that checkout's code).
        done = subprocess.run(
            [*cmd, "--json", "-q"], env=env, cwd=out, capture_output=True, text=True, timeout=600
        )
    if done.returncode != 0:
        raise SystemExit(f"{code}: sil failed:\n{done.stderr[-2000:]}")
    s = json.loads(done.stdout)
    p = {k: float(v) for k, v in s["diagnostics"]["plant_node"].items() if _number(v)}
    n = p["samples"]
    return {
        "missed_fraction": p["missed_commands"] / n,
        "deadline_miss_fraction": p["deadline_misses"] / n,
        "round_trip_p50_s": p["round_trip_p50_s"],
        "round_trip_p99_s": p["round_trip_p99_s"],
        "unanswered_samples": float(s["lost_commands"]),
        "load_1min": float(load),
    }


def _number(value: object) -> bool:
    try:
        float(value)
    except (TypeError, ValueError):
        return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the other checkout")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of each run")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {"this": [], "baseline": []}
    for r in range(args.rounds):
        for name, code in (("this", HERE), ("baseline", args.baseline.resolve())):
            runs[name].append(one_run(code, args.duration))
            print(f"round {r + 1} {name}: {runs[name][-1]}", file=sys.stderr)
    med = {
        name: {k: statistics.median(run[k] for run in rs) for k in (*FIGURES, "load_1min")}
        for name, rs in runs.items()
    }
    ratio = {
        k: (med["this"][k] / med["baseline"][k] if med["baseline"][k] else None) for k in FIGURES
    }
    result = {
        "median": med,
        "ratio_this_over_baseline": ratio,
        "runs": runs,
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{'figure':26s} {'this':>12s} {'baseline':>12s} {'ratio':>8s}")
    for k in (*FIGURES, "load_1min"):
        r = ratio.get(k)
        print(
            f"{k:26s} {med['this'][k]:12.4g} {med['baseline'][k]:12.4g} "
            + (f"{r:8.3f}" if r is not None else f"{'-':>8s}")
        )


if __name__ == "__main__":
    main()
