"""The CLI imports what a subcommand uses when it runs: ``--help`` and argument errors load no
numerical library (issue 15: each took 2.6 s when every subcommand's dependencies loaded up
front). Judged by the modules loaded, not by the time (which depends on the machine)."""

from __future__ import annotations

import json
import subprocess
import sys

#: Libraries that only running a subcommand may load (numpy included: 0.26 s here alone).
HEAVY = (
    "numpy",
    "scipy",
    "control",
    "slycot",
    "matplotlib",
    "skfem",
    "panelaero",
    "mcap",
    "rclpy",
)

PROBE = """
import json, sys
from tail_buffet_ros.cli.main import build_parser, main
build_parser().format_help()
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def _loaded(*argv: str) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=HEAVY), *argv],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_help_loads_no_numerical_library():
    assert _loaded("--help") == []
    assert _loaded("design", "--help") == []
    assert _loaded("study", "--help") == []
    assert _loaded("report", "--help") == []


def test_an_argument_error_loads_no_numerical_library():
    assert _loaded("design", "--controller", "pid") == []
    assert _loaded("sil", "--namespace", "no-slash") == []
    assert _loaded("study", "--spec", "s.yaml", "--scheduler", "http://host:1") == []
