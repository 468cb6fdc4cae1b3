"""Who sent a service request: the node of the client, proven by the DDS endpoint it used.

rclpy hands a service callback the request and, at ``service_take_request``, a header whose
request id carries only the client's sequence number (the writer GUID of ``rmw_request_id_t``
is not bound in this rclpy). The service's own introspection (``configure_introspection``,
metadata only: no request contents) publishes, as each request is taken, a
``REQUEST_RECEIVED`` event on ``<service>/_service_event`` with that GUID (``client_gid``) and
the sequence number. The GUID is one of the client's endpoints (with rmw_fastrtps the reader
of the replies; the request writer on other middlewares), and the ROS graph says which node
owns it. So a request is attributed to the node that really sent it, not to whichever nodes
hold a client; under DDS security that node's name is the one its certificate proves.

Hand-written: rclpy offers no caller identity for a service request.
"""

from __future__ import annotations

import collections
import time

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.service_introspection import ServiceIntrospectionState
from service_msgs.msg import ServiceEventInfo

from .runtime import Waiter

#: Longest wait for the event of a request just taken (it comes from this process: ~1 ms).
EVENT_WAIT_S = 0.5


class ServiceCallers:
    """The caller of each request of ``service`` (a node's, taken by ``runtime.Waiter``)."""

    def __init__(self, node, service) -> None:
        self.node, self.service = node, service
        name = service.service_name
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        service.configure_introspection(node.get_clock(), qos, ServiceIntrospectionState.METADATA)
        self.received: collections.deque = collections.deque(maxlen=100)  # events not matched
        self.events = node.create_subscription(
            service.srv_type.Event,
            f"{name}/_service_event",
            lambda m: self.received.append(m),
            qos,
        )
        self._waiter = Waiter(node, [self.events])  # its own: no nested service callbacks
        # The client's endpoints of this service in the graph (the DDS mangled topic names).
        self.endpoint_topics = (f"rq{name}Request", f"rr{name}Reply")

    def close(self) -> None:
        self.node.destroy_subscription(self.events)

    def caller(self, sequence_number: int) -> str | None:
        """The full name of the node whose request ``sequence_number`` was just taken; None if
        no event or no endpoint of the graph names it (then nothing proves who sent it)."""
        gid = self._client_gid(sequence_number)
        if gid is None:
            return None
        node = self.node
        endpoints = [
            *node.get_publishers_info_by_topic(self.endpoint_topics[0], no_mangle=True),
            *node.get_subscriptions_info_by_topic(self.endpoint_topics[1], no_mangle=True),
        ]
        for info in endpoints:
            if bytes(info.endpoint_gid[: len(gid)]) == gid:
                return f"{info.node_namespace.rstrip('/')}/{info.node_name}"
        return None

    def _client_gid(self, sequence_number: int) -> bytes | None:
        """The client GUID of the first REQUEST_RECEIVED event with this sequence number (the
        requests are taken one at a time, each publishing its event as it is taken)."""
        deadline = time.monotonic() + EVENT_WAIT_S
        while True:
            while self.received:
                info = self.received.popleft().info
                if (
                    info.event_type == ServiceEventInfo.REQUEST_RECEIVED
                    and info.sequence_number == sequence_number
                ):
                    return bytes(int(b) for b in info.client_gid)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._waiter.wait(min(left, 0.05))
