"""Where a result came from: the command, the config and its hash, the package and its commit, the
libraries, the machine and its load, the dates. Written with every stage's ``summary.json`` (one
place, :func:`tail_buffet_ros.cli.main.main`) and shown by ``tail-buffet report``.
"""

from __future__ import annotations

import datetime
import hashlib
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any, Sequence

#: The distributions whose versions define a result (numerics, ROS client, recording).
LIBRARIES = (
    "numpy",
    "scipy",
    "scikit-fem",
    "panelaero",
    "control",
    "slycot",
    "matplotlib",
    "dask",
    "distributed",
    "mcap",
    "mcap-ros2-support",
    "ros-jazzy-rclpy",
    "plotly",
)


def now() -> str:
    """The UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def library_versions() -> dict[str, str | None]:
    """Installed versions of :data:`LIBRARIES` (None: not installed), read without importing."""
    out: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def source_commit() -> str | None:
    """The git commit of the package's checkout (``-dirty`` with uncommitted changes); for an
    installed copy, ``TAIL_BUFFET_COMMIT`` (``run.sh`` sets it from the checkout it installs);
    None when neither says."""
    here = Path(__file__).resolve().parents[2]
    if not (here / ".git").exists():
        return os.environ.get("TAIL_BUFFET_COMMIT") or None
    return checkout_commit(here)


def checkout_commit(folder: Path) -> str | None:
    """``git rev-parse HEAD`` of ``folder`` with ``-dirty`` when tracked files changed."""
    git = ["git", "-C", str(folder)]
    try:
        head = subprocess.run(
            [*git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
        dirty = subprocess.run(
            [*git, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def config_digest(path: Path) -> str:
    """SHA-256 of the config file's bytes (what a reviewer compares two runs by)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def provenance(
    command: str, argv: Sequence[str], config_path: Path, started: str
) -> dict[str, Any]:
    """The provenance block of one stage's summary."""
    from .. import __version__

    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {
        "command": command,
        "argv": ["tail-buffet", *argv],
        "config": str(config_path),
        "config_sha256": config_digest(config_path),
        "package_version": __version__,
        "commit": source_commit(),
        "python": platform.python_version(),
        "libraries": library_versions(),
        "machine": {
            "system": f"{platform.system()} {platform.release()}",
            "cpu": platform.machine(),
            "cpus": os.cpu_count(),
            "load_average": None if load is None else [round(x, 2) for x in load],
        },
        "started": started,
        "finished": now(),
        "executable": sys.executable,
    }
