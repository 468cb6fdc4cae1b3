"""Every shell block of the README and of docs/ runs, so the docs cannot drift from the code.

The blocks are read from the Markdown files (fenced ``bash``/``sh``/``shell``); each has an entry
in :data:`RUNS` saying how it runs here: as written, or with the small settings a test needs
(the substitutions are listed, and nothing else changes). A block without an entry fails
``test_every_shell_block_has_a_runner``, so a new command in the docs comes with its test.
``./run.sh test`` is the suite itself: it is what ``.ci/run`` runs, checked as such.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest
import yaml
from ros_helpers import ros_env

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
VENV_BIN = Path(sys.executable).parent


def shell_blocks() -> list[tuple[str, str]]:
    """(where, text) of every fenced shell block of :data:`PAGES`."""
    found = []
    for page in PAGES:
        text = page.read_text()
        for m in re.finditer(r"^```(bash|sh|shell)\n(.*?)^```", text, re.M | re.S):
            line = text[: m.start()].count("\n") + 1
            found.append((f"{page.relative_to(ROOT)}:{line}", m.group(2)))
    return found


def _first_command(block: str) -> str:
    return next(
        line.split("#")[0].strip()
        for line in block.splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    )


def _env() -> dict[str, str]:
    """The test's environment (its cache, a random ROS domain), this venv's commands first."""
    return {**ros_env(), "PATH": f"{VENV_BIN}{os.pathsep}{os.environ.get('PATH', '')}"}


def _bash(script: str, cwd: Path, timeout: float) -> subprocess.CompletedProcess:
    """``script`` under bash -e; background jobs it starts are killed when it ends."""
    wrapped = "set -euo pipefail\ntrap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n" + script
    return subprocess.run(
        ["bash", "-c", wrapped], cwd=cwd, env=_env(), capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip


def _ok(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 0, (done.stdout[-3000:], done.stderr[-3000:])
    return done.stdout


def _small_spec(tmp: Path, name: str, samples: int) -> Path:
    """The shipped spec ``name`` with ``samples`` draws (the small settings of a long study)."""
    spec = yaml.safe_load((ROOT / "config" / "studies" / name).read_text())
    spec["study"]["samples"] = samples
    path = tmp / name
    path.write_text(yaml.safe_dump(spec))
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- how each block runs ------------------------------------------------------------------------
def _quick_start(block: str, tmp: Path) -> None:
    """``./run.sh test`` is what CI runs (.ci/run's last command): the suite this test is in.
    ``./run.sh`` runs as written, in a copy of the checkout (its out/ there, the session's cache
    and this venv), and ends with the summary and the report."""
    assert [ln.split("#")[0].strip() for ln in block.splitlines() if ln.strip()] == [
        "./run.sh",
        "./run.sh test",
    ]
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines() if ln.strip()]
    assert ci[-1] == "./run.sh test"
    copy = tmp / "checkout"
    keep = ("run.sh", "requirements.txt", "setup.py", "setup.cfg", "package.xml")
    copy.mkdir()
    for name in keep:
        shutil.copy2(ROOT / name, copy / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for folder in ("resource", "config", "tail_buffet_ros"):
        shutil.copytree(ROOT / folder, copy / folder, ignore=ignore)
    script = f"export TAIL_BUFFET_VENV={VENV_BIN.parent}\n./run.sh\n"
    out = _ok(_bash(script, copy, timeout=900))
    lines = out.strip().splitlines()
    assert lines[-1] == "report: out/report.html"
    for stage in ("model", "aero", "buffet", "design", "simulate", "clearance", "sil"):
        assert any(ln.split()[0] == stage for ln in lines if ln.strip()), (stage, out)
    assert (copy / "out" / "report.html").stat().st_size > 1_000_000


def _envelope(block: str, tmp: Path) -> None:
    """As written, its --out in the test's folder."""
    script = block.replace("--out envelope", f"--out {tmp / 'envelope'}")
    _ok(_bash(script, ROOT, timeout=600))
    rows = (tmp / "envelope" / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 25


def _monte_carlo(block: str, tmp: Path) -> None:
    """6 draws instead of 200, its --out in the test's folder."""
    spec = _small_spec(tmp, "monte_carlo.yaml", 6)
    script = block.replace("config/studies/monte_carlo.yaml", str(spec))
    script = script.replace("--out monte_carlo", f"--out {tmp / 'mc'}")
    summary = json.loads(_ok(_bash(script, ROOT, timeout=600)))
    assert summary["n_points"] == 6 and summary["n_failed"] == 0


def _by_hand_cluster(block: str, tmp: Path) -> None:
    """On this machine: every address 127.0.0.1 (scheduler, worker, dashboard), a free port,
    4 draws of the shipped Monte Carlo spec, --out in the test's folder."""
    port, dash = _free_port(), _free_port()
    spec = _small_spec(tmp, "monte_carlo.yaml", 4)
    script = block.replace("10.0.0.1:8787", f"127.0.0.1:{dash}").replace(":8786", f":{port}")
    script = script.replace("10.0.0.1", "127.0.0.1").replace("10.0.0.2", "127.0.0.1")
    script = script.replace("--port 8786", f"--port {port}")
    script = script.replace("--spec monte_carlo.yaml", f"--spec {spec}")
    script = script.replace("--out mc", f"--out {tmp / 'mc'}")
    assert "10.0.0." not in script
    _ok(_bash(script, tmp, timeout=600))
    rows = (tmp / "mc" / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 4


#: The first command of each shell block of the docs -> how it runs here.
RUNS: dict[str, Callable[[str, Path], None]] = {
    "./run.sh": _quick_start,
    "tail-buffet study --spec config/studies/envelope.yaml --out envelope --workers 2": _envelope,
    (
        "tail-buffet study --spec config/studies/monte_carlo.yaml --out monte_carlo "
        "--workers 2 --json"
    ): _monte_carlo,
    "dask scheduler --host 10.0.0.1 --port 8786 --dashboard-address 10.0.0.1:8787 &": (
        _by_hand_cluster
    ),
}


def test_every_shell_block_has_a_runner():
    blocks = shell_blocks()
    assert len(blocks) >= 4
    missing = [(where, _first_command(b)) for where, b in blocks if _first_command(b) not in RUNS]
    assert not missing, f"shell blocks without a runner in test_docs.RUNS: {missing}"


@pytest.mark.slow
@pytest.mark.parametrize("where,block", shell_blocks(), ids=[w for w, _ in shell_blocks()])
def test_the_shell_block_runs(where, block, tmp_path):
    RUNS[_first_command(block)](block, tmp_path)
