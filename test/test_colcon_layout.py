"""``colcon build`` of a copy of the package gives the install layout ``ros2 run`` expects.

colcon (colcon-core, colcon-ros, colcon-python-setup-py; pinned in requirements.txt) builds the
ament_python package from a copy of its sources in a temporary folder; the test checks the
executables under ``lib/tail_buffet_ros``, the ament index marker, ``package.xml`` and the config
in ``share/tail_buffet_ros``, and that each executable is a Python script bound to the right
entry point. Nothing is run: no ROS process, no DDS traffic. About 2 s.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "tail_buffet_ros"
SOURCES = ["package.xml", "setup.py", "setup.cfg", "resource", "config", PACKAGE]  # no README
EXECUTABLES = {
    "tail-buffet": "tail_buffet_ros.cli.main:main",
    "plant_node": "tail_buffet_ros.nodes.plant_node:main",
    "controller_node": "tail_buffet_ros.nodes.controller_node:main",
    "recorder_node": "tail_buffet_ros.nodes.recorder_node:main",
    "foxglove_node": "tail_buffet_ros.nodes.foxglove_node:main",
}

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("colcon_core") is None
    or importlib.util.find_spec("colcon_ros") is None,
    reason="colcon is not importable (colcon-core and colcon-ros, pinned in requirements.txt)",
)


def _colcon() -> list[str]:
    beside = Path(sys.executable).parent / "colcon"  # the running venv's console script
    if beside.exists():
        return [str(beside)]
    return [
        sys.executable,
        "-c",
        "import sys; from colcon_core.command import main; sys.exit(main())",
    ]


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    """``colcon build`` of a copy of the sources; the package's install prefix."""
    tmp = tmp_path_factory.mktemp("colcon")
    src = tmp / "src" / PACKAGE
    src.mkdir(parents=True)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=skip)
        else:
            shutil.copy2(path, src / name)
    # A private COLCON_HOME: no user defaults.yaml or mixins change the build.
    env = dict(os.environ, COLCON_HOME=str(tmp / "colcon_home"))
    cmd = _colcon() + [
        "--log-base",
        str(tmp / "log"),
        "build",
        "--base-paths",
        str(tmp / "src"),
        "--build-base",
        str(tmp / "build"),
        "--install-base",
        str(tmp / "install"),
    ]
    proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return tmp / "install" / PACKAGE


def test_executables_where_ros2_run_looks(install):
    lib = install / "lib" / PACKAGE
    for exe in EXECUTABLES:
        script = lib / exe
        assert script.is_file(), f"{script} missing; {sorted(p.name for p in lib.iterdir())}"
        assert os.access(script, os.X_OK), f"{script} is not executable"
        assert (
            script.read_text().startswith("#!") and "python" in script.read_text().splitlines()[0]
        )


def test_executables_bound_to_their_entry_points(install):
    """Each script names its module (newer setuptools) or its console_scripts entry (older
    ones' entry-point scripts), and the installed metadata maps that entry to the module."""
    site = next((install / "lib").glob("python3*/site-packages"))
    assert (site / PACKAGE / "nodes" / "plant_node.py").is_file()
    (dist,) = [
        d
        for d in importlib.metadata.distributions(path=[str(site)])
        if d.metadata["Name"].replace("-", "_") == PACKAGE
    ]
    entries = {e.name: e.value for e in dist.entry_points if e.group == "console_scripts"}
    assert entries == EXECUTABLES
    for exe, target in EXECUTABLES.items():
        text = (install / "lib" / PACKAGE / exe).read_text()
        module = target.split(":")[0]
        assert module in text or f"'console_scripts', '{exe}'" in text, text


def test_ament_index_package_xml_and_config(install):
    share = install / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    assert (share / PACKAGE / "package.xml").read_text() == (ROOT / "package.xml").read_text()
    installed = sorted(p.name for p in (share / PACKAGE / "config").glob("*.yaml"))
    assert installed == sorted(p.name for p in (ROOT / "config").glob("*.yaml"))
    assert installed, "no config/*.yaml installed"
