"""The package's layers (issue 27): its import graph has no circle, and the numerical core and the
nodes' rule modules import no ROS. Read from the source (every ``import``, lazy ones inside
functions too) and, for ROS, from what a fresh interpreter has loaded after importing them."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "tail_buffet_ros"

#: The nodes' modules that hold rules, not ROS (tested on plain data).
ROS_FREE_NODE_MODULES = (
    "command_loop",
    "loop_health",
    "os_realtime",
    "sample_sync",
    "message_auth",
    "parameters",
)


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The package's modules that ``path`` imports (``from . import x`` resolved to x)."""
    name = _module(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}
    return {m for m in out if m in modules and m != name}


def _graph() -> dict[str, set[str]]:
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {_module(f) for f in files}
    return {_module(f): _imports(f, modules) for f in files}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_circle():
    graph = _graph()
    assert len(graph) > 80 and sum(map(len, graph.values())) > 200  # the graph was read
    assert _circles(graph) == []


def test_the_circle_finder_finds_a_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _circles(graph) == [["a", "b", "c"]]


PROBE = """
import importlib, json, pkgutil, sys
import tail_buffet_ros
names = [m.name for m in pkgutil.walk_packages(tail_buffet_ros.__path__, "tail_buffet_ros.")
         if ".nodes" not in m.name]
names += ["tail_buffet_ros.nodes." + n for n in {free!r}]
for name in names:
    importlib.import_module(name)
ros = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "rcl_interfaces")
             or m.split(".")[0].endswith("_msgs") or m.split(".")[0].endswith("_srvs"))
print(json.dumps([len(names), ros]))
"""


def test_the_core_and_the_nodes_rule_modules_import_no_ros():
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(free=ROS_FREE_NODE_MODULES)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    n, ros = json.loads(out.stdout.strip().splitlines()[-1])
    assert n > 80
    assert ros == []
