"""``foxglove_node``: the suite's topics, live, in Foxglove (a ``foxglove_bridge`` for this suite).

A WebSocket server of the Foxglove SDK (``foxglove-sdk``) on ``host:port`` (loopback by default)
advertises one channel per topic of the suite (``interface.TOPICS``, resolved in the node's
namespace, or in each of ``namespaces``: twin tails), ROS 2 CDR messages with their ``ros2msg``
schemas, and forwards the bytes as they arrive (raw subscriptions, nothing decoded or
re-encoded). Best-effort subscriptions: a slow viewer loses messages, the loop never waits for
it. One derived JSON channel per namespace, ``<namespace>/loop_latency``, carries the plant's
measured round trip (p50, p99, max, in ms, from its ``/diagnostics``) and the controller's
compute time, so a layout can plot them.

Foxglove (or Lichtblick): *Open connection*, *Foxglove WebSocket*, ``ws://127.0.0.1:8765``; the
layout ``config/foxglove_layout.json`` plots the sensor velocities, z_A, the nine voltages and
the latency. The server speaks the ``foxglove.sdk.v1`` subprotocol, the SDK's name of the
Foxglove WebSocket protocol (``foxglove.websocket.v1`` of older bridges, the same messages).
"""

from __future__ import annotations

import sys
import time

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
from rclpy.node import Node  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rclpy.task import Future  # noqa: E402

from .. import interface  # noqa: E402
from ..io.mcap_log import message_definition  # noqa: E402
from . import runtime  # noqa: E402
from .parameters import FoxgloveParameters, ParameterError, declare  # noqa: E402

#: What a viewer takes: the latest messages, never a retransmission the loop would wait for.
VIEW_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT
)
LATENCY_TOPIC = "loop_latency"
#: (diagnostics key of a node, field of the latency channel): seconds there, ms here.
LATENCY_FIELDS = {
    (node, interface.duration_key(name, stat)): interface.duration_key(name, stat, "ms")
    for node, name, stats in (
        (interface.PLANT_NODE, interface.ROUND_TRIP, interface.DURATION_STATS),
        (interface.CONTROLLER_NODE, interface.COMPUTE, ("p50", "p99")),
    )
    for stat in stats
}
LATENCY_SCHEMA = {
    "type": "object",
    "properties": {name: {"type": "number"} for name in LATENCY_FIELDS.values()},
}


class FoxgloveNode(Node):
    """Raw subscriptions to the suite's topics, forwarded to a Foxglove WebSocket server."""

    def __init__(self) -> None:
        import foxglove

        super().__init__(interface.FOXGLOVE_NODE, namespace=interface.NAMESPACE)
        self.done = Future()  # never completes: serves until stopped
        p = self.params = declare(self, FoxgloveParameters)
        for ns in p.namespaces:
            try:
                interface.checked_namespace(ns)
            except ValueError as err:
                raise ParameterError(
                    f"parameter foxglove_node.namespaces = {list(p.namespaces)} is invalid; "
                    f"allowed: {err}"
                ) from err
        try:
            self.server = foxglove.start_server(name="tail_buffet_ros", host=p.host, port=p.port)
        except Exception as err:  # the SDK's own error types: the port taken, a bad host
            raise ParameterError(
                f"parameter foxglove_node.port = {p.port} (host {p.host!r}) is invalid; allowed: "
                f"a free port on this machine ({err})"
            ) from err
        self.namespaces = list(p.namespaces) or [self.get_namespace()]
        names = {}  # absolute topic name -> the interface's topic
        for ns in self.namespaces:
            for topic in interface.TOPICS:
                names.setdefault(self._resolved(topic.name, ns), topic)
        self.forwarded: dict[str, int] = {}
        subs = []
        for name, topic in names.items():
            channel = foxglove.Channel(
                name,
                schema=foxglove.Schema(
                    name=topic.type,
                    encoding="ros2msg",
                    data=message_definition(topic.type).encode(),
                ),
                message_encoding="cdr",
            )
            subs.append(
                self.create_subscription(
                    runtime.message_type(topic),
                    name,
                    self._forwarder(name, channel, topic is interface.DIAGNOSTICS),
                    VIEW_QOS,
                    raw=True,
                )
            )
            self.forwarded[name] = 0
        self.latency = {
            ns: foxglove.Channel(
                self._resolved(LATENCY_TOPIC, ns), schema=LATENCY_SCHEMA, message_encoding="json"
            )
            for ns in self.namespaces
        }
        self.latest: dict[str, dict[str, float]] = {ns: {} for ns in self.namespaces}
        self.waiter = runtime.Waiter(self, subs)
        self.url = f"ws://{p.host}:{self.server.port}"
        self.get_logger().info(
            f"live view on {self.url} of {', '.join(self.namespaces)} (Foxglove: open "
            "connection, Foxglove WebSocket; the layout config/foxglove_layout.json)"
        )

    def _forwarder(self, name: str, channel, diagnostics: bool):
        def forward(data: bytes) -> None:
            channel.log(data, log_time=time.time_ns())
            self.forwarded[name] += 1
            if diagnostics:
                self._latency(data)

        return forward

    def _resolved(self, name: str, namespace: str) -> str:
        """``name`` in ``namespace`` (remappings applied, as for any subscription of this
        node when it is its own namespace)."""
        if namespace == self.get_namespace():
            return self.resolve_topic_name(name)
        return interface.resolved(name, namespace)

    def _latency(self, data: bytes) -> None:
        """The latency channels from a /diagnostics message of a plant or a controller (the
        status's hardware_id is its namespace)."""
        from diagnostic_msgs.msg import DiagnosticArray

        for status in deserialize_message(data, DiagnosticArray).status:
            latest = self.latest.get(status.hardware_id)
            if latest is None:
                continue
            found = False
            for kv in status.values:
                field = LATENCY_FIELDS.get((status.name, kv.key))
                if field is not None:
                    try:
                        value = 1e3 * float(kv.value)
                    except ValueError:
                        continue
                    found = True
                    if value == value:  # NaN: none yet
                        latest[field] = value
            if found and latest:
                self.latency[status.hardware_id].log(dict(latest), log_time=time.time_ns())

    def poll(self) -> float:
        self.waiter.wait(0.05)
        return 0.0

    def close(self) -> None:
        self.server.stop()
        self.get_logger().info(
            "forwarded " + ", ".join(f"{n}: {c}" for n, c in self.forwarded.items())
        )


def main(args: list[str] | None = None) -> int:
    """Console script ``foxglove_node``."""
    return runtime.run(interface.FOXGLOVE_NODE, FoxgloveNode, args)


if __name__ == "__main__":
    sys.exit(main())
