"""Benchmark: ``tail-buffet study`` points per second, a serial loop against a 2-worker
LocalCluster (and a 1-worker one, whose difference from the serial loop is the scheduler's
overhead per point).

Run: ``python bench/study_scaling.py [--config PATH] [--points N]``. The shared inputs (FE model,
DLM influence matrices, the base point's design) are built once into a cache that each
measurement copies, so every measurement does the same work from the same start, in a fresh
child process: N points of a fixed-controller airspeed sweep (each point its own RFA fit and
buffet filters, no point cached). The serial loop runs one BLAS thread, as each worker does.
Cluster start-up is timed apart from the study.

Target (issue 16): the 2-worker cluster at least 1.7 x the serial loop's points per second on
the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from harness import child_main, run_child


def _spec(n_points: int) -> dict:
    import numpy as np

    speeds = [float(v) for v in np.round(np.linspace(42.0, 58.0, n_points), 6)]
    return {"study": {"controller": "fixed", "axes": {"airspeed": {"values": speeds}}}}


def _measure(kind: str, config: str | None) -> dict:
    """``kind``: prepare:N, serial:N, workers1:N or workers2:N."""
    from tail_buffet_ros.config.study import parse_study_spec
    from tail_buffet_ros.config.tail import load_config
    from tail_buffet_ros.study.run import prepare_inputs, run_study, study_client

    name, n = kind.split(":")
    study = parse_study_spec(_spec(int(n)))
    cfg = load_config(config)
    out = Path(tempfile.mkdtemp(prefix="study_bench_"))
    try:
        if name == "prepare":
            t0 = time.perf_counter()
            prepare_inputs(study, cfg)
            return {"seconds": time.perf_counter() - t0}
        if name == "serial":
            from threadpoolctl import threadpool_limits

            with threadpool_limits(1):
                t0 = time.perf_counter()
                r = run_study(study, cfg, out, resume=False)
                return {"seconds": time.perf_counter() - t0, "point_seconds": _point_s(r)}
        t0 = time.perf_counter()
        with study_client("local", int(name[-1])) as client:
            startup = time.perf_counter() - t0
            t1 = time.perf_counter()
            r = run_study(study, cfg, out, client=client, resume=False)
            seconds = time.perf_counter() - t1
        return {"seconds": seconds, "startup_s": startup, "point_seconds": _point_s(r)}
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _point_s(result) -> float:
    """Mean time a point took inside its worker (s)."""
    return sum(r["seconds"] for r in result.rows) / len(result.rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None)
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child_main(_measure, args.child, args.config)
        return
    n = args.points
    with tempfile.TemporaryDirectory(prefix="study_bench_cache_") as tmp:
        prepared = os.path.join(tmp, "prepared")
        prep = run_child(__file__, f"prepare:{n}", args.config, prepared)
        rows = {}
        for name in ("serial", "workers2", "workers1"):
            cache = os.path.join(tmp, name)
            shutil.copytree(prepared, cache)
            rows[name] = run_child(__file__, f"{name}:{n}", args.config, cache)
    with open("/proc/loadavg") as handle:
        load = handle.read().split()[:3]
    serial, two, one = rows["serial"], rows["workers2"], rows["workers1"]
    report = {
        "points": n,
        "prepare_s": prep["seconds"],
        "serial_points_per_s": n / serial["seconds"],
        "workers2_points_per_s": n / two["seconds"],
        "speedup_2_workers": serial["seconds"] / two["seconds"],
        "cost_per_point_s": serial["seconds"] / n,
        "point_seconds_serial": serial["point_seconds"],
        "point_seconds_2_workers": two["point_seconds"],
        "scheduler_overhead_per_point_s": (one["seconds"] - serial["seconds"]) / n,
        "cluster_startup_s": two["startup_s"],
        "loadavg_after": load,
    }
    for key, value in report.items():
        print(f"{key:32s} {value:.4g}" if isinstance(value, float) else f"{key:32s} {value}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
