"""The suite's ROS 2 interface, in one place: its topics (name, type, quality of service, whether
the recorder takes it), the control switch, the nodes' default namespace and the channel names of
the JointState messages. The nodes, the supervisor, the node parameters and the replay analysis
all read it; it imports no ROS (the analysis runs without it).

Topic names are relative (ROS convention): they resolve in the node's namespace, ``/tail`` unless
remapped (``--ros-args -r __ns:=/left``), so a namespace or a remapping moves the whole suite.
``/clock`` and ``/diagnostics`` are the ROS-wide absolute topics.

Messages (``sensor_msgs/JointState``, stamped with the plant sample they belong to):

- ``sensors``: the config's sensor names, z-velocities in ``velocity`` (m/s);
- ``voltage_cmd``: the patch names, voltages in ``effort`` (V);
- ``monitor``: ``<monitor>.z`` (displacement at the monitor point, m) then ``<patch>.V`` (the
  voltages the plant applied, V) in ``position``.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The nodes' namespace unless remapped.
NAMESPACE = "/tail"


@dataclass(frozen=True)
class Topic:
    """One topic of the suite."""

    name: str  # relative (resolved in the node's namespace) or absolute
    type: str  # ROS interface type
    qos: str  # "data" (every sample, reliable and deep) or "status" (the latest matters)
    recorded: bool = True

    def resolved(self, namespace: str = NAMESPACE) -> str:
        """The absolute name in ``namespace``."""
        return resolved(self.name, namespace)


def checked_namespace(text: str) -> str:
    """An absolute ROS namespace ('/', or '/' and names of letters, digits and '_' that do not
    start with a digit, split by '/'); ValueError otherwise."""
    if text == "/":
        return text
    parts = text.strip("/").split("/")
    if not text.startswith("/") or not all(
        p and not p[0].isdigit() and p.replace("_", "").isalnum() and p.isascii() for p in parts
    ):
        raise ValueError(
            f"{text!r}; allowed: an absolute ROS namespace such as /tail or /left/fin"
        )
    return "/" + "/".join(parts)


def resolved(name: str, namespace: str = NAMESPACE) -> str:
    """The absolute name of a topic or service ``name`` in ``namespace``."""
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


SENSORS = Topic("sensors", "sensor_msgs/msg/JointState", "data")
COMMANDS = Topic("voltage_cmd", "sensor_msgs/msg/JointState", "data")
MONITOR = Topic("monitor", "sensor_msgs/msg/JointState", "data")
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", "status")
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "status")
TOPICS = (SENSORS, COMMANDS, MONITOR, CLOCK, DIAGNOSTICS)
#: What the recorder subscribes to by default.
RECORDED = tuple(t.name for t in TOPICS if t.recorded)

#: The controller's switch (``std_srvs/srv/SetBool``), relative like the topics.
CONTROL_ENABLE = "control_enable"

#: Node names (the plant's diagnostics are what the analysis reads); each is also the node's
#: console script and module (``tail_buffet_ros.nodes.<name>``).
PLANT_NODE, CONTROLLER_NODE, RECORDER_NODE = "plant_node", "controller_node", "recorder_node"
FOXGLOVE_NODE = "foxglove_node"
NODES = (PLANT_NODE, CONTROLLER_NODE, RECORDER_NODE, FOXGLOVE_NODE)
#: The node ``tail-buffet sil`` switches control through (its ``control_callers``).
SUPERVISOR_NODE = "sil_supervisor"


#: Durations the loop nodes report in their diagnostics (:func:`duration_key`): the plant's
#: command round trip and tick lateness, the controller's compute time per answer.
ROUND_TRIP, LATENESS, COMPUTE = "round_trip", "lateness", "compute"
DURATION_STATS = ("p50", "p99", "max")


def duration_key(name: str, stat: str, unit: str = "s") -> str:
    """The diagnostics key of a duration's statistic (``round_trip_p99_s``; ``unit`` "ms": the
    live view's field)."""
    return f"{name}_{stat}_{unit}"


#: Suffixes of the monitor channels: ``<point>.z`` (m), ``<patch>.V`` (V).
DISPLACEMENT_SUFFIX, VOLTAGE_SUFFIX = ".z", ".V"


@dataclass(frozen=True)
class Channels:
    """Names of the sensor, patch and monitor channels of the messages."""

    sensors: tuple[str, ...]
    patches: tuple[str, ...]
    monitor: str

    @property
    def monitor_names(self) -> list[str]:
        """Channels of the monitor message: the displacement, then the applied voltages."""
        return [self.monitor + DISPLACEMENT_SUFFIX] + [p + VOLTAGE_SUFFIX for p in self.patches]


def channels(cfg) -> Channels:
    """The channel names of a tail config."""
    return Channels(
        sensors=tuple(s.name for s in cfg.sensors),
        patches=tuple(p.name for p in cfg.patches),
        monitor=cfg.monitor.name,
    )
