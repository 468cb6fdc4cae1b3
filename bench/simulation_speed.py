"""Benchmark: closed-loop simulation speed of the project's integrator vs control.forced_response.

Run: ``python bench/simulation_speed.py [--controller NAME] [--seconds S]``. On the default tail's
sampled closed loop (1 kHz, one-sample delay, the configured controller) and the same seeded
white-noise input, it times (interleaved rounds, best of each; inputs prepared beforehand):

- ``WindowedLoop.run`` (tail_buffet_ros.simulation.windowed), linear and with +-600 V saturation;
- the sample-by-sample reference loop ``simulate`` (the plant node's integrator);
- ``control.forced_response`` on the same discrete state space (linear only),

checks that the outputs agree to 1e-9 (relative to their peak) and reports ratios and the
real-time factor. Targets (issue 5): >= 10x faster than forced_response, >= 1000x real time.
"""

from __future__ import annotations

import argparse
import time

import control
import numpy as np

from tail_buffet_ros.control_design.tail_design import control_problem, tuned_controller
from tail_buffet_ros.config.tail import load_config
from tail_buffet_ros.simulation.windowed import WindowedLoop
from tail_buffet_ros.simulation.integrate import simulate, white_noise
from tail_buffet_ros.control_design.sampled_loop import (
    discrete_loop,
    discretize_controller,
    discretize_plant,
)


def best_of(fn, repeat: int = 3) -> tuple[float, object]:
    """Smallest wall time of ``repeat`` calls and the last result."""
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None)
    parser.add_argument("--controller", default=None)
    parser.add_argument("--seconds", type=float, default=100.0)
    parser.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds")
    args = parser.parse_args()
    cfg = load_config(args.config)
    problem = control_problem(cfg)
    tuned = tuned_controller(cfg, problem, args.controller)
    dt = 1.0 / cfg.simulation.rate_hz
    delay = cfg.simulation.delay_samples
    dp = discretize_plant(problem.plant, tuned.controller, dt)
    dc = discretize_controller(tuned.controller, dt)
    loop = discrete_loop(dp, dc, delay)
    n = int(args.seconds / dt)
    xi = white_noise(cfg.simulation.seed, n, dp.L.shape[1])
    limit = cfg.control.voltage_limit
    t_setup, fast = best_of(lambda: WindowedLoop(loop), 1)
    sys = control.ss(loop.Phi, loop.L, np.vstack([loop.C_A, loop.C_V]), 0, dt)
    # Interleaved rounds, best of each: this machine is shared and its speed drifts.
    times: dict[str, list[float]] = {"fast": [], "fast_sat": [], "fr": []}
    for _ in range(args.rounds):
        t, res_fast = best_of(lambda: fast.run(xi), 1)
        times["fast"].append(t)
        t, res_fast_sat = best_of(lambda: fast.run(xi, limit), 1)
        times["fast_sat"].append(t)
        t, res_fr = best_of(lambda: control.forced_response(sys, T=np.arange(n) * dt, U=xi.T), 1)
        times["fr"].append(t)
    t_fast, t_fast_sat, t_fr = (min(times[k]) for k in ("fast", "fast_sat", "fr"))
    t_ref, res_ref = best_of(lambda: simulate(dp, dc, xi, np.inf, delay), 1)
    _, res_ref_sat = best_of(lambda: simulate(dp, dc, xi, limit, delay), 1)
    y_fr = np.asarray(res_fr.outputs)

    def rel(a, b):
        return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))

    print(
        f"closed loop: {tuned.controller.name}, {loop.Phi.shape[0]} states, {n} steps at "
        f"{1 / dt:.0f} Hz ({args.seconds:g} s), delay {delay}"
    )
    print(f"WindowedLoop set-up           {t_setup:8.3f} s")
    print(
        f"WindowedLoop linear           {t_fast:8.3f} s  {args.seconds / t_fast:7.0f}x real time"
    )
    print(
        f"WindowedLoop +-{limit:.0f} V         {t_fast_sat:8.3f} s  "
        f"{args.seconds / t_fast_sat:7.0f}x real time  ({res_fast_sat.saturated_samples} clipped)"
    )
    print(f"reference loop (simulate)     {t_ref:8.3f} s  {args.seconds / t_ref:7.0f}x real time")
    print(f"control.forced_response       {t_fr:8.3f} s  {args.seconds / t_fr:7.0f}x real time")
    print(
        f"speed-up vs forced_response: {t_fr / t_fast:.1f}x (target >= 10x); vs reference loop "
        f"{t_ref / t_fast:.1f}x"
    )
    print(
        f"agreement: forced_response {rel(res_fast.z_A, y_fr[0]):.1e}, reference "
        f"{rel(res_fast.z_A, res_ref.z_A):.1e}, saturated reference "
        f"{rel(res_fast_sat.z_A, res_ref_sat.z_A):.1e} (required <= 1e-9)"
    )


if __name__ == "__main__":
    main()
