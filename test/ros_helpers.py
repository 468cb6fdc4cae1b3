"""Helpers of the ROS tests: private domains on loopback, node processes, a probe process.

Every process started here gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and its test's own
random ``ROS_DOMAIN_ID``, so tests never see each other (or anything else on the network).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tail_buffet_ros.config.tail import default_config_path
from tail_buffet_ros.nodes.ros_env import private_environment

PROBE = Path(__file__).with_name("ros_probe.py")


def ros_env() -> dict[str, str]:
    """The environment of one test's processes: a random domain, discovery on loopback."""
    return private_environment()


def start_node(
    name: str, params: dict[str, object], env: dict, log: Path, *ros_args: str
) -> subprocess.Popen:
    """``python -m tail_buffet_ros.nodes.<name> --ros-args [ros_args] -p k:=v ...``, output to
    ``log``."""
    args = [*ros_args] + [a for k, v in params.items() for a in ("-p", f"{k}:={_value(v)}")]
    cmd = [sys.executable, "-m", f"tail_buffet_ros.nodes.{name}", "--ros-args", *args]
    with open(log, "w") as out:
        return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env)


def _value(v: object) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
    """Signal a node and wait for it (killed if it does not end); its exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


def wait_for_log(
    log: Path, text: str, proc: subprocess.Popen | None = None, timeout_s: float = 60.0
) -> None:
    """Until ``text`` is in the node's ``log`` (bounded; fails if ``proc`` ends first)."""
    deadline = time.monotonic() + timeout_s
    while text not in (log.read_text() if log.exists() else ""):
        assert proc is None or proc.poll() is None, (
            f"ended ({proc.returncode}):\n{log.read_text()}"
        )
        assert time.monotonic() < deadline, f"no {text!r} in {timeout_s:g} s:\n{log.read_text()}"
        time.sleep(0.02)


def run_script(script: Path, env: dict, *args: str, timeout: float = 60.0) -> dict:
    """Run a test script (a probe, an attacker) with ``args``; its JSON output."""
    out = subprocess.run(
        [sys.executable, str(script), *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def probe(env: dict, *args: str, timeout: float = 60.0) -> dict:
    """Run ``ros_probe.py`` with ``args``; its JSON output."""
    return run_script(PROBE, env, *args, timeout=timeout)


# -- the loop rate this machine sustains -------------------------------------------------------
#: Rates tried, highest first: the default tail's 1 kHz, then divisors of it, down to one any
#: machine holds (100 Hz), so that the fault tests run everywhere.
RATES_HZ = (1000.0, 500.0, 250.0, 100.0)
#: A healthy loop: at most this fraction of stale ticks and of deadline misses in a short run
#: (at 5 % and 2 %, a 500 Hz loop here answered 79.8 % of the last second after a paused plant).
HEALTHY = {"stale_tick_fraction": 0.01, "deadline_miss_fraction": 0.005}
CALIBRATION_S = 3.0


@dataclass(frozen=True)
class LoopRate:
    """The highest rate of :data:`RATES_HZ` at which a short realtime run of the default tail
    (``tail-buffet sil``, its scheduling) was healthy on this machine, and what each try
    measured. The realtime fault tests run at it: they test what a fault does to a loop that
    holds its rate, not whether this machine holds 1 kHz (``bench/loop_latency.py`` measures
    that, with the load stated)."""

    rate_hz: float
    tail_config: str  # the node parameter: "default", or a YAML file at ``rate_hz``
    tries: tuple[tuple[float, dict], ...]
    healthy: bool = True  # False: not even the lowest rate was

    def samples(self, seconds: float) -> int:
        return int(round(seconds * self.rate_hz))

    def sil_args(self) -> list[str]:
        return config_args(self.tail_config)

    def node_params(self) -> dict[str, object]:
        """The loop nodes' parameters at this rate, scheduled as ``tail-buffet sil`` schedules
        them (SCHED_FIFO where permitted): the loop the calibration measured. At normal
        priority beside two busy processes the watchdog test's loop skipped 11 % of its
        samples at a rate the calibration, under SCHED_FIFO, had found healthy."""
        from tail_buffet_ros.cli.sil_cmd import DEFAULT_PRIORITY
        from tail_buffet_ros.nodes.ros_env import fifo_permitted

        return {
            "tail_config": self.tail_config,
            "sched_priority": DEFAULT_PRIORITY * fifo_permitted(),
        }

    def describe(self) -> str:
        tried = "; ".join(
            f"{r:g} Hz: " + ", ".join(f"{k} {v:.3g}" for k, v in m.items()) for r, m in self.tries
        )
        if not self.healthy:
            return f"realtime ROS fault tests failed: no loop rate was healthy here ({tried})"
        return f"realtime ROS tests run at {self.rate_hz:g} Hz ({tried})"


def config_args(tail_config: str) -> list[str]:
    """The ``tail-buffet sil`` options of a ``tail_config`` node parameter."""
    return [] if tail_config == "default" else ["--config", tail_config]


def rate_config(out: Path, rate_hz: float) -> str:
    """The default tail at ``rate_hz``, as the ``tail_config`` node parameter."""
    if rate_hz == RATES_HZ[0]:
        return "default"
    text = default_config_path().read_text()
    line = re.search(r"^(\s*rate_hz:\s*)1000\.0\b", text, re.M)
    assert line, "simulation.rate_hz: 1000.0 not found in the default config"
    path = out / f"tail_{rate_hz:g}hz.yaml"
    path.write_text(text[: line.start()] + f"{line.group(1)}{rate_hz}" + text[line.end() :])
    return str(path)


def _tuned_at(tail_config: str) -> None:
    """Build the models and tune the controller of ``tail_config`` in this session's cache.
    Designs are keyed by the rate: the node processes of a test at a rate not tried (or
    given) would otherwise each tune it at start-up, tens of seconds beside the loop."""
    from tail_buffet_ros.config.tail import load_config
    from tail_buffet_ros.simulation.sampled_tail import sampled_controller, sampled_plant

    cfg = load_config(None if tail_config == "default" else tail_config)
    problem, _ = sampled_plant(cfg)
    sampled_controller(cfg, problem=problem)


def sustained_rate(out: Path) -> LoopRate:
    """Try :data:`RATES_HZ` in turn (a few seconds of ``tail-buffet sil`` each);
    ``TAIL_BUFFET_TEST_RATE_HZ`` set to one of them takes it untried. The chosen rate's design
    is tuned before the tests start their nodes (:func:`_tuned_at`)."""
    rate = _sustained_rate(out)
    _tuned_at(rate.tail_config)
    return rate


def _sustained_rate(out: Path) -> LoopRate:
    given = os.environ.get("TAIL_BUFFET_TEST_RATE_HZ")
    if given:
        rate = float(given)
        assert rate in RATES_HZ, f"TAIL_BUFFET_TEST_RATE_HZ = {given}; allowed: {RATES_HZ}"
        return LoopRate(rate, rate_config(out, rate), ((rate, {"given": 1.0}),))
    tries = []
    for rate in RATES_HZ:
        config = rate_config(out, rate)
        args = config_args(config)
        cmd = [sys.executable, "-m", "tail_buffet_ros.cli.main", "sil", "--json", "-q"]
        cmd += ["--out", str(out / f"{rate:g}"), "--mode", "realtime", "--open-loop-s", "0"]
        cmd += ["--closed-loop-s", str(CALIBRATION_S), *args]
        run = subprocess.run(cmd, env=ros_env(), capture_output=True, text=True, timeout=300)
        if run.returncode != 0:
            tries.append((rate, {"failed": 1.0}))
            continue
        s = json.loads(run.stdout)
        measured = {k: float(s[k]) for k in HEALTHY}
        tries.append((rate, measured))
        if all(measured[k] <= limit for k, limit in HEALTHY.items()):
            # One step lower still below the default rate, or at it without a margin of
            # four: this machine's load drifts over a suite (500 Hz healthy here at the start
            # of one run lost 29 % of its commands 15 minutes later; 1 kHz at 0.5 % stale
            # ticks and 0.27 % deadline misses lost 3.7 % of a later run's commands, and at
            # 0.43 % and 0.23 %, inside a margin of two, 3.2 %).
            lower = [r for r in RATES_HZ if r < rate]
            margin = all(measured[k] <= limit / 4 for k, limit in HEALTHY.items())
            if (rate < RATES_HZ[0] or not margin) and lower:
                tries.append((lower[0], {"headroom": 1.0}))
                rate, config = lower[0], rate_config(out, lower[0])
            return LoopRate(rate, config, tuple(tries))
    return LoopRate(RATES_HZ[-1], rate_config(out, RATES_HZ[-1]), tuple(tries), healthy=False)
