"""Shared plumbing of the benchmarks: each measurement runs in a fresh child process."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path
from typing import Callable

from tail_buffet_ros.nodes.ros_env import private_environment

BENCH = Path(__file__).resolve().parent


def run_child(script: str, kind: str, config: str | None, cache: str) -> dict:
    """Run ``script --child kind`` with its own cache folder; returns its JSON result."""
    env = dict(os.environ, TAIL_BUFFET_CACHE=cache)
    cmd = [sys.executable, script, "--child", kind] + (["--config", config] if config else [])
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def child_main(measure: Callable[[str, str | None], dict], kind: str, config: str | None) -> None:
    """In the child: measure, add the peak resident memory, print one JSON line."""
    result = measure(kind, config)
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(result))


def print_table(rows: dict[str, dict]) -> None:
    """One line per measurement: seconds, peak RSS, and the fit error where there is one."""
    for kind, r in rows.items():
        extra = f"   rel_error {r['rel_error']:.5f}" if "rel_error" in r else ""
        print(f"{kind:16s} {r['seconds']:8.3f} s   peak RSS {r['peak_rss_mb']:7.1f} MB{extra}")


# -- ROS benchmarks: processes on loopback discovery and a private random domain -----------------


def ros_env() -> dict[str, str]:
    """This environment with DDS discovery on loopback and a random ROS domain, so a benchmark
    never multicasts and never meets another run."""
    return private_environment()


def venv_command(script: str, module: str) -> list[str]:
    """The console script beside this interpreter, else ``python -m module``."""
    beside = Path(sys.executable).with_name(script)
    return [str(beside)] if beside.exists() else [sys.executable, "-m", module]


def start_peer(role: str, env: dict, *args: str) -> subprocess.Popen:
    """``bench/ros_peers.py role args`` in the background (JSON result on its stdout)."""
    cmd = [sys.executable, str(BENCH / "ros_peers.py"), role, *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env)


def peer_result(proc: subprocess.Popen, timeout: float = 60.0, interrupt: bool = False) -> dict:
    """Wait for a peer (after SIGINT with ``interrupt``) and return its JSON line."""
    if interrupt and proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill(proc)
        raise
    if proc.returncode != 0:
        raise RuntimeError(f"{proc.args} exited with code {proc.returncode}")
    return json.loads(out.strip().splitlines()[-1])


def stop(proc: subprocess.Popen, wait_s: float = 20.0) -> int:
    """SIGINT, then SIGKILL after ``wait_s``; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            _kill(proc)
    return proc.returncode


def _kill(proc: subprocess.Popen) -> None:
    """SIGKILL and remove the FastDDS shared-memory segments it leaves behind."""
    proc.kill()
    proc.communicate()
    fastdds = Path(sys.executable).with_name("fastdds")
    if fastdds.exists():
        subprocess.run([str(fastdds), "shm", "clean"], capture_output=True)


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"
