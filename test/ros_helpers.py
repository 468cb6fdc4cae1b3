"""Helpers of the ROS tests: private domains on loopback, node processes, a probe process.

Every process started here gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and its test's own
random ``ROS_DOMAIN_ID``, so tests never see each other (or anything else on the network).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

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
