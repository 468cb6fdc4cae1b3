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
