"""ROS parameters of the nodes: declared from frozen dataclasses, validated like the tail config.

Each node's parameters are one dataclass whose fields carry a default, a range or choices
(:func:`~tail_buffet_ros.config.schema.spec`) and a description (``help`` in the metadata). A bad
value raises :class:`ParameterError` naming the node, the parameter and the allowed range; the node
exits with that message instead of running with it. ``config/nodes.yaml`` documents them all.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from .. import interface
from ..exceptions import ConfigError
from ..controllers import OUTPUT_CONTROLLER_NAMES
from ..config.schema import build, describe_range, spec

DEFAULT_TAIL = "default"  # the packaged config/tail_buffet.yaml
NO_KEY = "none"  # auth_key_file: unsigned messages


class ParameterError(ConfigError):
    """A node parameter is missing, of the wrong type or out of range."""


def param(default: Any, help: str, **limits: Any) -> Any:
    """A node parameter: default, description and the limits of :func:`spec`."""
    field = spec(default, **limits)
    return dataclasses.field(default=field.default, metadata={**field.metadata, "help": help})


@dataclasses.dataclass(frozen=True)
class LoopParameters:
    """What the plant and the controller share: the key of their messages, the diagnostics
    (levels from the fault rates over a recent window)."""

    auth_key_file: str = param(
        NO_KEY,
        "file holding the secret that signs samples and commands (only its owner may read it); "
        f"{NO_KEY}: messages unsigned, anyone on the domain can command",
    )
    sched_priority: int = param(
        0,
        "SCHED_FIFO priority of every thread of the node (DDS threads too); 0: the normal "
        "scheduler (also where the system refuses real-time scheduling: a warning says so)",
        lo=0,
        hi=99,
    )
    cpu_affinity: tuple[int, ...] = param(
        (),
        "CPUs the node's threads may run on (DDS threads too); []: any (also where the system "
        "refuses: a warning says so)",
        lo=0,
        hi=4095,
    )
    lock_memory: bool = param(
        False,
        "mlockall: no page of the node is swapped out or faulted in later (a warning where the "
        "system refuses)",
    )
    freeze_gc: bool = param(
        False,
        "move the start-up objects out of Python's garbage collector (gc.freeze): its full "
        "passes over them stall the loop for milliseconds",
    )
    diagnostics_period_s: float = param(1.0, "period of /diagnostics", lo=0.05, hi=60.0, unit="s")
    health_window_s: float = param(
        2.0, "diagnostics levels from what happened over this recent window", lo=0.1, unit="s"
    )
    warn_fraction: float = param(
        0.1, "WARN once a fault rate (of the samples in the window) exceeds this", lo=0.0, hi=1.0
    )
    error_fraction: float = param(
        0.5, "ERROR once a fault rate (of the samples in the window) exceeds this", lo=0.0, hi=1.0
    )


@dataclasses.dataclass(frozen=True)
class PlantParameters(LoopParameters):
    """Parameters of ``plant_node``."""

    #: What the node is (its ``--help``).
    SUMMARY: ClassVar[str] = (
        "the sampled aeroelastic and buffet plant: publishes the sensor velocities"
    )

    tail_config: str = param(DEFAULT_TAIL, "tail YAML path, or 'default' (packaged)")
    mode: str = param(
        "lockstep",
        "lockstep: wait for each command (deterministic); realtime: wall-clock rate",
        choices=("lockstep", "realtime"),
    )
    seed: int = param(-1, "buffet noise seed; -1: simulation.seed of the tail", lo=-1)
    fin_seed: int = param(
        -1,
        "twin tails: the seed of this fin's own noise, its buffet mixed with the stream of seed "
        "(shared by the fins) at the tail's simulation.fin_coherence; -1: one tail",
        lo=-1,
    )
    duration_s: float = param(
        0.0, "simulated seconds before the node stops; 0: run until stopped", lo=0.0, unit="s"
    )
    lockstep_timeout_s: float = param(
        0.5,
        "lockstep: longest wait for a command before going on with the held one",
        lo=1e-3,
        hi=60.0,
        unit="s",
    )
    clock_rate_hz: float = param(
        100.0,
        "rate of /clock (plant time), at most the sample rate; 0: every sample. Each message "
        "costs the loop CPU time (a fifth of the plant's at 1 kHz on two slow cores, measured)",
        lo=0.0,
        unit="Hz",
    )
    tick_spin_s: float = param(
        0.0,
        "realtime: sleep until this long before each tick, then poll for it (a punctual tick "
        "for some CPU time); 0: sleep to the tick",
        lo=0.0,
        hi=0.01,
        unit="s",
    )
    command_hold_periods: int = param(
        5,
        "never apply a command answering a sample older than this many periods: zero voltages "
        "instead (and an ERROR)",
        lo=1,
        hi=1_000_000,
    )
    wait_for_controller: bool = param(
        False, "before the first sample, wait until a controller subscribes to the sensors"
    )
    wait_for_recorder: bool = param(
        False, "before the first sample, wait until a recorder subscribes to every topic"
    )
    start_delay_s: float = param(
        0.5,
        "wait after the subscribers appear, for the other connections to settle",
        lo=0.0,
        hi=60.0,
        unit="s",
    )
    start_timeout_s: float = param(
        30.0,
        "start anyway after this long without the subscribers or the first answer",
        lo=0.0,
        hi=3600.0,
        unit="s",
    )


@dataclasses.dataclass(frozen=True)
class ControllerParameters(LoopParameters):
    """Parameters of ``controller_node``."""

    #: What the node is (its ``--help``).
    SUMMARY: ClassVar[str] = "the tuned output controller: answers each sample with piezo voltages"

    tail_config: str = param(DEFAULT_TAIL, "tail YAML path, or 'default' (packaged)")
    controller: str = param(
        "config",
        "output controller; config: control.controller of the tail. May be set while the "
        "node runs: a design from the cache, crossfaded in over switch_ramp_periods samples",
        choices=("config", *OUTPUT_CONTROLLER_NAMES),
    )
    switch_ramp_periods: int = param(
        50,
        "a controller changed at run time is crossfaded in over this many samples (both run, "
        "their states see the voltage commanded); 0: at once",
        lo=0,
        hi=100_000,
    )
    autostart: bool = param(
        True,
        "configure and activate (lifecycle) as the node starts; false: wait in 'unconfigured' "
        "for a manager's change_state requests",
    )
    enabled: bool = param(False, "start with control on (else zero voltages until switched)")
    enable_at_s: float = param(
        -1.0,
        "switch control on at the first sample stamped at or after this plant time "
        "(deterministic in lockstep); -1: only through the service",
        lo=-1.0,
        unit="s",
    )
    watchdog_periods: int = param(
        50,
        "sample periods without sensor data before the voltages go to zero",
        lo=1,
        hi=1_000_000,
    )
    max_gap_periods: int = param(
        10,
        "a stamp up to this many periods ahead continues the timeline; any other re-synchronises "
        "once no sample has continued it for this many periods",
        lo=1,
        hi=100_000,
    )
    control_service: bool = param(
        True, "offer the control switch control_enable (std_srvs/SetBool) in the node's namespace"
    )
    control_callers: tuple[str, ...] = param(
        (),
        "nodes (full names) allowed to call the control switch: a request from any other "
        "node (the client endpoint it came from says which) is refused; []: anyone",
    )
    ramp_in_s: float = param(
        0.15,
        "ramp the voltages in over this long (s, in answers at the sample rate) on every way "
        "back from zeros (watchdog, re-synchronisation, activation, switch-on); 0: no ramp",
        lo=0,
        hi=10,
    )


@dataclasses.dataclass(frozen=True)
class RecorderParameters:
    """Parameters of ``recorder_node``."""

    #: What the node is (its ``--help``).
    SUMMARY: ClassVar[str] = "records every suite topic to MCAP (or a rosbag2 folder)"

    output: str = param(
        "tail_buffet.mcap", "MCAP file; with bag_directory: the bag folder to create"
    )
    bag_directory: bool = param(
        False, "write a rosbag2 bag folder (the MCAP file and metadata.yaml)"
    )
    topics: tuple[str, ...] = param(
        interface.RECORDED,
        "topics to record, relative ones in the node's namespace (subscribed as soon as they "
        "appear in the graph)",
    )
    depth: int = param(1000, "reliable subscription queue depth", lo=1, hi=1_000_000)
    metadata: str = param(
        "{}", "JSON object of strings stored as the MCAP metadata record 'tail_buffet_ros'"
    )
    diagnostics_period_s: float = param(1.0, "period of /diagnostics", lo=0.05, hi=60.0, unit="s")
    chunk_period_s: float = param(
        0.1,
        "close the open MCAP chunk after this much log or wall time: what a killed recorder loses",
        lo=0.01,
        hi=60.0,
        unit="s",
    )
    fsync_period_s: float = param(
        1.0,
        "fsync the file at most this often (what power loss can lose on top); 0: never",
        lo=0.0,
        hi=3600.0,
        unit="s",
    )


@dataclasses.dataclass(frozen=True)
class FoxgloveParameters:
    """Parameters of ``foxglove_node``."""

    #: What the node is (its ``--help``).
    SUMMARY: ClassVar[str] = "the suite's topics, live, over the Foxglove WebSocket protocol"

    port: int = param(
        8765, "TCP port of the Foxglove WebSocket server; 0: any free one (logged)", lo=0, hi=65535
    )
    namespaces: tuple[str, ...] = param(
        (),
        "namespaces whose suite topics are served (twin tails: [/left, /right]); []: the "
        "node's own",
    )
    host: str = param(
        "127.0.0.1",
        "address the server listens on; 127.0.0.1: this machine only (0.0.0.0 exposes the "
        "suite's data to the network)",
    )


def describe(cls: type) -> list[tuple[str, Any, str]]:
    """(name, default, 'description; allowed range') of every parameter of ``cls``."""
    out = []
    for f in dataclasses.fields(cls):
        allowed = describe_range(f.metadata) if _limited(f.metadata) else ""
        out.append((f.name, f.default, f.metadata["help"] + (f"; {allowed}" if allowed else "")))
    return out


def _limited(meta: dict) -> bool:
    return any(meta.get(k) is not None for k in ("lo", "hi", "choices"))


def declare(node: Any, cls: type) -> Any:
    """Declare the fields of ``cls`` as parameters of ``node``; the validated values."""
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    for name, default, text in describe(cls):
        declared = list(default) if isinstance(default, tuple) else default
        # Dynamic typing: a user's 10 for a float parameter reaches the range check, not a
        # type exception of rclpy.
        descriptor = ParameterDescriptor(description=text, dynamic_typing=True)
        node.declare_parameter(name, declared, descriptor)
        value = node.get_parameter(name).value
        if value is None and isinstance(default, tuple):
            value = ()  # a params file's `[]`: rclpy has no type for an empty list
        values[name] = value
    if node.get_parameter("use_sim_time").value:
        # No node spins an executor, so rclpy's /clock subscription would never be read.
        raise ParameterError(
            f"parameter {node.get_name()}.use_sim_time = True is invalid; allowed: false (the "
            "nodes keep steady and wall-clock time; the plant publishes /clock for others)"
        )
    return validated(cls, values, node.get_name())


def declared_values(node: Any, cls: type) -> dict[str, Any]:
    """The node's current values of the fields of ``cls`` (declared by :func:`declare`)."""
    values = {}
    for f in dataclasses.fields(cls):
        value = node.get_parameter(f.name).value
        values[f.name] = () if value is None and isinstance(f.default, tuple) else value
    return values


def validated(cls: type, values: dict[str, Any], node_name: str) -> Any:
    """``cls`` of ``values``; :class:`ParameterError` naming the parameter and its range."""
    try:
        return build(cls, values, node_name)
    except ConfigError as err:
        raise ParameterError(str(err).replace("config: ", "parameter ", 1)) from err


NODES = {
    interface.PLANT_NODE: PlantParameters,
    interface.CONTROLLER_NODE: ControllerParameters,
    interface.RECORDER_NODE: RecorderParameters,
    interface.FOXGLOVE_NODE: FoxgloveParameters,
}
HEADER = """\
# Parameters of the tail_buffet_ros nodes, with their defaults and allowed ranges.
#   ros2 run tail_buffet_ros plant_node --ros-args --params-file config/nodes.yaml
#   plant_node --ros-args --params-file config/nodes.yaml -p mode:=realtime   (pip install)
# A value outside its range stops the node with an error naming it (exit code 2).
# Topics (remappable with -r): /tail/sensors, /tail/voltage_cmd, /tail/monitor, /clock,
# /diagnostics; service /tail/control_enable (std_srvs/SetBool) of the controller, a managed
# (lifecycle) node: /tail/controller_node/change_state, get_state, transition_event.
# Written by `python -m tail_buffet_ros.nodes.parameters > config/nodes.yaml`; a test keeps it so.
"""


def _yaml_value(value: Any) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(map(str, value)) + "]"
    if isinstance(value, bool):
        return str(value).lower()
    if value == "{}":
        return "'{}'"  # a string, not an empty mapping
    return str(value)


def nodes_yaml() -> str:
    """The text of ``config/nodes.yaml``: every parameter, described, at its default."""
    lines = [HEADER]
    for node, cls in NODES.items():
        lines += [f"{node}:", "  ros__parameters:"]
        for name, default, text in describe(cls):
            lines += [f"    # {text}", f"    {name}: {_yaml_value(default)}"]
        lines.append("")
    return "\n".join(lines)


def wants_help(argv: list[str]) -> bool:
    """Whether the node's own arguments (before ``--ros-args``) ask for ``-h``/``--help``."""
    own = argv[1 : argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    return any(a in ("-h", "--help") for a in own)


def node_help(node: str) -> str:
    """The ``--help`` text of ``node``: usage, what it is, every parameter with its default and
    range (the same as ``config/nodes.yaml``)."""
    lines = [
        f"usage: {node} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] "
        "[-r FROM:=TO ...]]",
        "",
        f"{node}: {NODES[node].SUMMARY}.",
        "",
        "parameters (set with -p NAME:=VALUE; default, then what it is and its range):",
    ]
    for name, default, text in describe(NODES[node]):
        lines.append(f"  {name} = {_yaml_value(default)}")
        lines.append(f"      {text}")
    lines += [
        "",
        "Every node's parameters, at their defaults: config/nodes.yaml "
        f"({node} --ros-args --params-file config/nodes.yaml).",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(nodes_yaml(), end="")
