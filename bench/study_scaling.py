"""Benchmark: ``tail-buffet study`` points per second, a serial loop against a 2-worker
LocalCluster (and a 1-worker one, whose difference from the serial loop is the scheduler's
overhead per point).

Run: ``python bench/study_scaling.py [--config PATH] [--points N] [--rounds R]``. The shared
inputs (FE model, DLM influence matrices, the base point's design) are built once into a cache
that each measurement copies, so every measurement does the same work from the same start, in a
fresh child process: N points of a fixed-controller airspeed sweep (each point its own RFA fit and
buffet filters, no point cached). The serial loop runs one BLAS thread, as each worker does.
Cluster start-up is timed apart from the study. With ``--rounds R`` the serial loop and the
clusters alternate R times and the speedup is the median of the rounds' ratios.

Target (issue 16): the 2-worker cluster at least 1.7 x the serial loop's points per second on
the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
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
    from tail_buffet_ros.study.run import prepare_inputs, run_study
    from tail_buffet_ros.study.cluster import study_client

    name, n = kind.split(":")
    study = parse_study_spec(_spec(int(n)))
    cfg = load_config(config)
    out = Path(tempfile.mkdtemp(prefix="study_bench_"))
    try:
        if name == "prepare":
            import pickle

            from tail_buffet_ros.config.study import study_points

            t0 = time.perf_counter()
            inputs = prepare_inputs(study, cfg)
            seconds = time.perf_counter() - t0
            # What a cluster ships: the scattered inputs once per worker, a point's values to it.
            shared = [inputs.base, inputs.fe, inputs.fixed]
            return {
                "seconds": seconds,
                "shared_bytes": len(pickle.dumps(shared)),
                "point_bytes": len(pickle.dumps(study_points(study)[0])),
            }
        if name == "serial":
            from threadpoolctl import threadpool_limits

            from tail_buffet_ros.study.point import warm_up

            warm_up()  # as every worker does as it starts (study_worker_plugin)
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
            rss = client.run(_peak_rss_mb)
        return {
            "seconds": seconds,
            "startup_s": startup,
            "point_seconds": _point_s(r),
            "row_bytes": len(json.dumps(r.rows[0])),
            "worker_peak_rss_mb": max(rss.values()),
        }
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _point_s(result) -> float:
    """Mean time a point took inside its worker (s)."""
    return sum(r["seconds"] for r in result.rows) / len(result.rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None)
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=1, help="paired rounds (the median speedup)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child_main(_measure, args.child, args.config)
        return
    n = args.points
    rounds: dict[str, list[dict]] = {"serial": [], "workers2": [], "workers1": []}
    with tempfile.TemporaryDirectory(prefix="study_bench_cache_") as tmp:
        prepared = os.path.join(tmp, "prepared")
        prep = run_child(__file__, f"prepare:{n}", args.config, prepared)
        # Paired rounds, serial then the clusters in each: the machine's drift hits both sides.
        for _ in range(args.rounds):
            for name, runs in rounds.items():
                cache = os.path.join(tmp, name)
                shutil.rmtree(cache, ignore_errors=True)
                shutil.copytree(prepared, cache)
                runs.append(run_child(__file__, f"{name}:{n}", args.config, cache))
    with open("/proc/loadavg") as handle:
        load = handle.read().split()[:3]
    speedups = [s["seconds"] / t["seconds"] for s, t in zip(rounds["serial"], rounds["workers2"])]
    overheads = [
        (o["seconds"] - s["seconds"]) / n for s, o in zip(rounds["serial"], rounds["workers1"])
    ]
    serial = min(rounds["serial"], key=lambda r: r["seconds"])
    two = min(rounds["workers2"], key=lambda r: r["seconds"])
    report = {
        "points": n,
        "rounds": args.rounds,
        "prepare_s": prep["seconds"],
        "serial_points_per_s": n / serial["seconds"],
        "workers2_points_per_s": n / two["seconds"],
        "speedup_2_workers": statistics.median(speedups),
        "speedup_2_workers_range": [min(speedups), max(speedups)],
        "cost_per_point_s": serial["seconds"] / n,
        "point_seconds_serial": serial["point_seconds"],
        "point_seconds_2_workers": two["point_seconds"],
        "scheduler_overhead_per_point_s": statistics.median(overheads),
        "cluster_startup_s": two["startup_s"],
        "shipped_once_per_worker_kb": prep["shared_bytes"] / 1024,
        "shipped_per_point_bytes": prep["point_bytes"] + two["row_bytes"],
        "worker_peak_rss_mb": two["worker_peak_rss_mb"],
        "loadavg_after": load,
    }
    for key, value in report.items():
        shown = f"{value:.4g}" if isinstance(value, float) else value
        print(f"{key:32s} {[round(v, 3) for v in value] if key.endswith('_range') else shown}")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
