"""Benchmark: the model-to-controller chain, each command as a process (issue 15's targets).

Run: ``python bench/pipeline.py [--baseline DIR] [--rounds N] [--config FILE] [--json]``, with
DIR another checkout (e.g. ``git worktree add /tmp/base <commit>``). Per round and code (this
checkout, then DIR's: interleaved, never at the same time on two cores), with the code first on
``PYTHONPATH``, the same interpreter and a fresh empty cache folder:

- cold: ``model``, ``aero``, ``buffet``, ``design``, ``simulate`` in turn, each
  ``python -m tail_buffet_ros.cli.main CMD --json -q``; each builds what it needs and leaves it
  in the cache for the next, as a user's first run does;
- cached: the same five again on that cache;
- ``--help`` and an argument error (a negative ``--duration``).

Both packages are byte-compiled first (:func:`byte_compile`). Printed: the median seconds of
each over the rounds, the cold chain's sum, the ratio this / baseline, the targets (cold chain
<= 15 s, each cached command <= 1 s, ``--help`` <= 0.3 s) with PASS/MISS, and /proc/loadavg
before each round.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import verdict

HERE = Path(__file__).resolve().parents[1]
STAGES = ("model", "aero", "buffet", "design", "simulate")
COLD_CHAIN_TARGET_S = 15.0
CACHED_TARGET_S = 1.0
HELP_TARGET_S = 0.3


def timed(code: Path, cache: str, args: list[str], ok: tuple[int, ...] = (0,)) -> float:
    """Seconds of one ``tail-buffet`` process with ``code`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(code), TAIL_BUFFET_CACHE=cache)
    cmd = [sys.executable, "-m", "tail_buffet_ros.cli.main", *args]
    t0 = time.perf_counter()
    # cwd: the cache folder, since ``python -m`` puts the working directory first on the
    # path, ahead of PYTHONPATH (run from a checkout, both sides would run that checkout).
    done = subprocess.run(cmd, env=env, cwd=cache, capture_output=True, text=True, timeout=900)
    seconds = time.perf_counter() - t0
    if done.returncode not in ok:
        raise SystemExit(
            f"{code}: {' '.join(args)} exited {done.returncode}:\n{done.stderr[-2000:]}"
        )
    return seconds


def one_round(code: Path, config: str | None) -> dict[str, float]:
    """Cold and cached seconds of every stage, the help and the argument error."""
    extra = ["--config", config] if config else []
    row = {"load_1min": float(Path("/proc/loadavg").read_text().split()[0])}
    with tempfile.TemporaryDirectory(prefix="tail-buffet-bench-") as cache:
        for when in ("cold", "cached"):
            for stage in STAGES:
                row[f"{when}_{stage}"] = timed(code, cache, [stage, *extra, "--json", "-q"])
        row["help"] = timed(code, cache, ["--help"])
        row["argument_error"] = timed(code, cache, ["simulate", "--duration", "-1"], ok=(2,))
    row["cold_chain"] = sum(row[f"cold_{s}"] for s in STAGES)
    return row


def byte_compile(code: Path) -> None:
    """Byte-compile the package of ``code``, as ``pip install`` does for the installed command:
    with PYTHONDONTWRITEBYTECODE set (as here) a checkout on PYTHONPATH otherwise compiles
    every changed module in every process (0.06 s a command for this session's changes, all
    of the baseline's modules in a fresh worktree)."""
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", str(code / "tail_buffet_ros")], check=True
    )


def medians(rows: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, help="another checkout to time side by side")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--config", help="tail YAML (default: the packaged one)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    codes = {"this": HERE} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    for code in codes.values():
        byte_compile(code)
    runs: dict[str, list] = {name: [] for name in codes}
    for k in range(args.rounds):
        for name, code in codes.items():
            runs[name].append(one_round(code, args.config))
            print(f"round {k + 1}/{args.rounds} {name} done", file=sys.stderr, flush=True)
    result = {name: {"median": medians(rows), "rounds": rows} for name, rows in runs.items()}
    this = result["this"]["median"]
    result["targets"] = {
        "cold_chain": this["cold_chain"] <= COLD_CHAIN_TARGET_S,
        "cached_each": all(this[f"cached_{s}"] <= CACHED_TARGET_S for s in STAGES),
        "help": this["help"] <= HELP_TARGET_S,
    }
    if args.json:
        print(json.dumps(result))
        return
    base = result.get("baseline", {}).get("median")
    keys = [f"{w}_{s}" for w in ("cold", "cached") for s in STAGES]
    keys += ["cold_chain", "help", "argument_error", "load_1min"]
    print(f"{'':18s} {'this':>9s}" + (f" {'baseline':>9s} {'ratio':>7s}" if base else ""))
    for k in keys:
        line = f"{k:18s} {this[k]:9.2f}"
        if base:
            line += f" {base[k]:9.2f} {this[k] / base[k]:7.2f}"
        print(line)
    t = result["targets"]
    print(f"cold chain <= {COLD_CHAIN_TARGET_S:g} s: {verdict(t['cold_chain'])}")
    print(f"each cached command <= {CACHED_TARGET_S:g} s: {verdict(t['cached_each'])}")
    print(f"--help <= {HELP_TARGET_S:g} s: {verdict(t['help'])}")


if __name__ == "__main__":
    main()
