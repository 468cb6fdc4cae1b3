"""Benchmark: ``tail-buffet clearance`` of the packaged design on a local Dask cluster of two
workers against the serial loop (the baseline), interleaved rounds in fresh subprocesses sharing
one cache (the models and the design built once first, not timed).

Run: ``python bench/clearance_speed.py [--config PATH] [--rounds N] [--points N]``.

Target (issue 25): the default design's clearance, a few hundred points, in at most 2 min on
two workers here. Both runs must give the same verdict and the same worst spectral radius.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from harness import child_main, run_child


def _measure(kind: str, config: str | None) -> dict:
    """``kind``: prepare, or WORKERS:POINTS (the seconds of the clearance itself)."""
    from tail_buffet_ros.config.tail import load_config
    from tail_buffet_ros.control_design.tail_design import control_problem, tuned_controller
    from tail_buffet_ros.study import clearance

    cfg = load_config(config)
    problem = control_problem(cfg)
    tuned = tuned_controller(cfg, problem)
    if kind == "prepare":
        # Every airspeed level's buffet model and the spillover plant into the cache.
        clearance.run_clearance(cfg, tuned.controller, clearance.clearance_points(cfg, 40, 1))
        return {"seconds": 0.0}
    workers, n = (int(x) for x in kind.split(":"))
    points = clearance.clearance_points(cfg, n, 1)
    t0 = time.perf_counter()
    if workers > 1:
        from tail_buffet_ros.study.cluster import study_client

        with study_client("local", workers) as client:
            result = clearance.run_clearance(
                cfg, tuned.controller, points, clearance.cluster_mapper(client)
            )
    else:
        result = clearance.run_clearance(cfg, tuned.controller, points)
    seconds = time.perf_counter() - t0
    s = clearance.summarize(cfg, tuned.controller.name, result)
    return {
        "seconds": seconds,
        "points": len(points),
        "cleared": float(s["cleared"]),
        "worst": s["worst_spectral_radius"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=None)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--points", type=int, default=240, help="draws besides the 16 corners")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child_main(_measure, args.child, args.config)
        return
    # One BLAS thread in every process, as the command runs (two spin-waiting threads made a
    # serial run 4.9x slower than two workers here instead of about 2x).
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    runs: dict[int, list[dict]] = {2: [], 1: []}
    with tempfile.TemporaryDirectory() as cache:
        run_child(__file__, "prepare", args.config, cache)
        for _ in range(args.rounds):
            for workers in runs:  # interleaved: both see the same machine load
                runs[workers].append(
                    run_child(__file__, f"{workers}:{args.points}", args.config, cache)
                )
    med = {}
    for workers, rs in runs.items():
        secs = sorted(x["seconds"] for x in rs)
        med[workers] = secs[len(secs) // 2]
        print(
            f"{workers} worker(s): median {med[workers]:6.1f} s (range {secs[0]:.1f}-"
            f"{secs[-1]:.1f}) for {rs[0]['points']:.0f} points, cleared "
            f"{[bool(x['cleared']) for x in rs]}, worst radius {rs[0]['worst']:.6f}"
        )
    same = {(x["cleared"], round(x["worst"], 9)) for rs in runs.values() for x in rs}
    load = " ".join(open("/proc/loadavg").read().split()[:3])
    print(
        f"clearance on 2 workers: {med[2]:.1f} s (target <= 120 s), {med[1] / med[2]:.2f}x the "
        f"serial loop; the same verdict and worst radius in every run: {len(same) == 1}; "
        f"loadavg {load}"
    )


if __name__ == "__main__":
    main()
