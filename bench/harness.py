"""Shared plumbing of the benchmarks: each measurement runs in a fresh child process."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from typing import Callable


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
