"""config/nodes.yaml documents exactly the parameters the nodes declare (no DDS traffic)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tail_buffet_ros.config.schema import build
from tail_buffet_ros.nodes.parameters import NODES, describe, nodes_yaml

FILE = Path(__file__).resolve().parents[1] / "config" / "nodes.yaml"


def test_nodes_yaml_is_the_generated_text():
    assert FILE.read_text() == nodes_yaml()


@pytest.mark.parametrize("node", NODES)
def test_nodes_yaml_lists_every_parameter_with_its_default(node):
    documented = yaml.safe_load(FILE.read_text())[node]["ros__parameters"]
    declared = {name: default for name, default, _ in describe(NODES[node])}
    assert list(documented) == list(declared)
    for name, default in declared.items():
        value = documented[name]
        assert (tuple(value) if isinstance(value, list) else value) == default, name


@pytest.mark.parametrize(
    "node, values, expected",
    [
        ("plant_node", {"mode": "fast"}, "one of 'lockstep', 'realtime'"),
        ("plant_node", {"duration_s": -1}, "0 <= value (s)"),
        ("plant_node", {"seed": 1.5}, "an integer"),
        ("controller_node", {"watchdog_periods": 0}, "1 <= value"),
        ("recorder_node", {"depth": "10"}, "an integer"),
    ],
)
def test_bad_values_name_the_parameter_and_the_range(node, values, expected):
    with pytest.raises(Exception) as err:
        build(NODES[node], values, node)
    assert expected in str(err.value) and f"{node}.{next(iter(values))}" in str(err.value)


@pytest.mark.parametrize("node", NODES)
def test_help_prints_usage_and_every_parameter_and_starts_no_node(node, capsys):
    """``--help`` / ``-h`` (a user's first habit) prints the usage, what the node is and every
    parameter with its default, exits 0, and never initialises ROS (no node joins the domain)."""
    import importlib

    import rclpy

    main = importlib.import_module(f"tail_buffet_ros.nodes.{node}").main
    for flag in ("--help", "-h"):
        assert main([node, flag]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"usage: {node} [-h] [--ros-args")
        for name, default, _ in describe(NODES[node]):
            assert f"  {name} = " in out, name
        assert not rclpy.ok()
    # After --ros-args a -h is a ROS argument, not the node's: the node would start (not run
    # here), so only the node's own arguments ask for help.
    from tail_buffet_ros.nodes.parameters import wants_help

    assert not wants_help([node, "--ros-args", "-p", "x:=1", "-h"])
    assert wants_help([node, "-h", "--ros-args", "-p", "x:=1"])
