"""``recorder_node``: every topic of the suite to MCAP, as the exact bytes received.

Subscriptions are raw (the CDR bytes as they came off the wire: re-serialising a JointState
appended junk bytes here) and reliable (a best-effort recorder lost messages at 1 kHz). Each
configured topic is subscribed when a publisher of it appears in the ROS graph (the channel
records that publisher's offered QoS), with the type found there, so
remapped topics and late publishers are recorded too. Log time is the DDS reception time (ns since
the epoch); publish time is the sender's source timestamp. The file is finalised (summary
written) on Ctrl-C and SIGTERM: ``close()`` runs on every way out of
:func:`~tail_buffet_ros.nodes.runtime.run`. With ``bag_directory`` the output is a rosbag2 bag
folder: ``<folder>/<folder name>_0.mcap`` and ``metadata.yaml``.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

import yaml

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rclpy.task import Future  # noqa: E402

from ..io.bag_metadata import write_bag_metadata  # noqa: E402
from ..io.mcap_log import McapLog  # noqa: E402
from . import runtime  # noqa: E402
from .parameters import ParameterError, RecorderParameters, declare  # noqa: E402

DISCOVERY_PERIOD_S = 0.1
#: The recorder does not spin an executor (one wake-up per message would cost a core at 4,000
#: messages/s on this machine): every 5 ms it takes what the reliable queues hold.
POLL_PERIOD_S = 0.005


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type``."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def qos_yaml(profiles: list[QoSProfile]) -> str:
    """Offered QoS of the publishers in rosbag2's ``offered_qos_profiles`` notation."""

    def duration(d) -> dict:
        ns = d.nanoseconds
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    rows = [
        {
            "history": int(q.history),
            "depth": int(q.depth),
            "reliability": int(q.reliability),
            "durability": int(q.durability),
            "deadline": duration(q.deadline),
            "lifespan": duration(q.lifespan),
            "liveliness": int(q.liveliness),
            "liveliness_lease_duration": duration(q.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
        }
        for q in profiles
    ]
    return yaml.safe_dump(rows, sort_keys=False)


def _metadata(text: str) -> dict[str, str]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise ParameterError(
            f"parameter recorder_node.metadata = {text!r} is invalid; allowed: a JSON object "
            f"of strings ({err})"
        ) from err
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise ParameterError(
            f"parameter recorder_node.metadata = {text!r} is invalid; allowed: a JSON object "
            "of strings"
        )
    return value


def _output(p: RecorderParameters) -> tuple[Path | None, Path]:
    """(bag folder or None, MCAP path) of the ``output`` parameter."""
    out = Path(p.output)
    if not p.bag_directory:
        if out.is_dir():
            raise ParameterError(
                f"parameter recorder_node.output = {p.output!r} is invalid; allowed: a file "
                "path (it is a folder)"
            )
        return None, out
    if out.exists():
        raise ParameterError(
            f"parameter recorder_node.output = {p.output!r} is invalid; allowed: a bag folder "
            "that does not exist yet"
        )
    out.mkdir(parents=True)
    return out, out / f"{out.name}_0.mcap"


class RecorderNode(Node):
    """Raw, reliable subscriptions to the suite's topics, written to one MCAP file."""

    def __init__(self) -> None:
        super().__init__("recorder_node")
        self.done = Future()  # never completes: records until stopped
        p = self.params = declare(self, RecorderParameters)
        metadata = _metadata(p.metadata)
        try:  # relative names and remappings resolve as for any subscription
            self.topics = [self.resolve_topic_name(t) for t in p.topics]
        except Exception as err:  # rclpy raises its own validation errors
            raise ParameterError(
                f"parameter recorder_node.topics = {list(p.topics)} is invalid; allowed: valid "
                f"ROS topic names ({err})"
            ) from err
        self.folder, self.path = _output(p)
        try:
            self.log = McapLog(self.path, metadata=metadata or None)
        except OSError as err:
            raise ParameterError(
                f"parameter recorder_node.output = {p.output!r} is invalid; allowed: a writable "
                f"file path ({err.strerror})"
            ) from err
        self.qos = QoSProfile(
            depth=p.depth,
            reliability=runtime.DATA_QOS.reliability,
            durability=runtime.DATA_QOS.durability,
        )
        self.types: dict[str, tuple[str, str]] = {}  # topic -> (type, offered QoS)
        self.subscriptions_by_topic: dict[str, object] = {}
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", runtime.STATUS_QOS)
        self._due = {"discover": 0.0, "diagnostics": 0.0}
        self.get_logger().info(f"recording {', '.join(self.topics)} to {self.path}")

    def _discover(self) -> None:
        wanted = set(self.topics) - set(self.subscriptions_by_topic)
        if not wanted:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic not in wanted or not types:
                continue
            type_name = types[0]
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            if not offered:  # seen through a subscriber only: wait for a publisher (its QoS)
                continue
            self.types[topic] = (type_name, qos_yaml(offered))
            self.log.add_channel(topic, type_name, self.types[topic][1])
            self.subscriptions_by_topic[topic] = self.create_subscription(
                message_class(type_name),
                topic,
                lambda data, info, topic=topic: self._on_message(topic, data, info),
                self.qos,
                raw=True,
            )
            self.get_logger().info(f"subscribed to {topic} ({type_name})")

    def poll(self) -> float:
        """Take every queued message of every topic; discovery and diagnostics when due; the
        seconds until the next poll."""
        for sub in self.subscriptions_by_topic.values():
            runtime.drain(sub)
        now = time.monotonic()
        if now >= self._due["discover"]:
            self._due["discover"] = now + DISCOVERY_PERIOD_S
            self._discover()
        if now >= self._due["diagnostics"]:
            self._due["diagnostics"] = now + self.params.diagnostics_period_s
            self._publish_diagnostics()
        return POLL_PERIOD_S

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        # Log time: when DDS received it (taken in batches, so not the time of the take).
        received = info.get("received_timestamp") or time.time_ns()
        self.log.write(topic, data, received, info.get("source_timestamp") or received)

    def _publish_diagnostics(self) -> None:
        missing = [t for t in self.topics if t not in self.subscriptions_by_topic]
        values = {
            "output": str(self.path),
            **{f"messages {t}": n for t, n in self.log.counts.items()},
            "topics_not_seen": ", ".join(missing),
        }
        level = runtime.WARN if missing else runtime.OK
        message = f"waiting for {', '.join(missing)}" if missing else "recording"
        self.pub_diag.publish(runtime.status(self, level, message, values))

    def close(self) -> None:
        """Finalise the MCAP file (and the bag's metadata.yaml)."""
        if self.log.closed:
            return
        for sub in self.subscriptions_by_topic.values():  # what arrived since the last poll
            runtime.drain(sub)
        self.log.close()
        if self.folder is not None:
            write_bag_metadata(
                self.folder,
                self.path.name,
                self.types,
                self.log.counts,
                self.log.start_ns or 0,
                self.log.end_ns or 0,
            )
        total = sum(self.log.counts.values())
        print(f"recorder_node: wrote {total} messages to {self.path}", file=sys.stderr)


def main(args: list[str] | None = None) -> int:
    """Console script ``recorder_node``."""
    return runtime.run("recorder_node", RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
