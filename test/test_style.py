"""Style: ruff lint (pyflakes, pycodestyle at 99 columns, as ament_flake8) and ruff format."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["tail_buffet_ros", "test", "bench", "setup.py"]


def _ruff(*args: str) -> subprocess.CompletedProcess:
    beside = Path(sys.executable).with_name("ruff")  # the venv's own ruff first
    exe = str(beside) if beside.exists() else shutil.which("ruff")
    if exe is None:
        pytest.fail("ruff is not installed (it is pinned in requirements.txt)")
    return subprocess.run([exe, *args, *PATHS], cwd=ROOT, capture_output=True, text=True)


def test_lint_clean():
    proc = _ruff("check", "--output-format", "concise")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_formatted():
    proc = _ruff("format", "--check")
    assert proc.returncode == 0, proc.stdout + proc.stderr
