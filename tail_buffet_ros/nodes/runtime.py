"""What every node shares: process start and stop, QoS, waiting, messages, diagnostics (the
ROS-free health figures are :mod:`loop_health`, the OS levers :mod:`os_realtime`).

:func:`run` starts rclpy on loopback discovery (``ros_env``) and calls the node's ``poll()``
until it is done or SIGINT/SIGTERM arrives; then the node's ``close()`` runs (the recorder
finalises its file there). Nodes wait for their messages with :class:`Waiter` (one rcl wait set)
instead of an executor: see there for the measurements behind that. A parameter or config error
ends the process with exit code 2 and a message naming the parameter and its allowed range.
"""

from __future__ import annotations

import importlib
import signal
import sys
import time
from typing import Callable, Sequence

import numpy as np

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.exceptions import InvalidHandle  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy._rclpy_pybind11 import RCLError  # noqa: E402
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402


from .. import interface  # noqa: E402
from ..exceptions import ConfigError, DataFileError  # noqa: E402
from ..quality import collected  # noqa: E402
from . import loop_health, message_auth, os_realtime  # noqa: E402
from .msg_convert import MessageRejected, sensors_wire, voltages_wire  # noqa: E402
from .parameters import NO_KEY, ParameterError, node_help, wants_help  # noqa: E402

#: Samples of the data topics each writer keeps for a reader that joins late (TRANSIENT_LOCAL):
#: a recorder started by hand after the plant still gets the run from sample 0 if it comes
#: within this many samples (5 s at 1 kHz; its process alone takes 1-2 s to start).
HISTORY_DEPTH = 5000


def _qos(
    depth: int,
    durability: DurabilityPolicy,
    reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE,
) -> QoSProfile:
    """The last ``depth`` messages kept; every writer of the suite is reliable."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=reliability,
        durability=durability,
    )


#: Sensor samples, commands and the monitor, as a live reader takes them: reliable (lockstep
#: must not lose one), deep enough for bursts of a few hundred ms at 1 kHz, VOLATILE (nothing
#: published before it matched: no reader of the loop ever answers an old sample).
DATA_QOS = _qos(500, DurabilityPolicy.VOLATILE)
#: /clock and /diagnostics: only the latest matters.
STATUS_QOS = _qos(10, DurabilityPolicy.VOLATILE)

#: What the suite's writers offer: the same, TRANSIENT_LOCAL, the data topics' last
#: HISTORY_DEPTH samples kept. Only a reader asking for TRANSIENT_LOCAL (the recorder) is sent
#: what came before it matched; a VOLATILE reader (the plant's and the controller's, every other
#: reader here) matches these writers as before and gets only what follows.
DATA_OFFERED_QOS = _qos(HISTORY_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_OFFERED_QOS = _qos(STATUS_QOS.depth, DurabilityPolicy.TRANSIENT_LOCAL)

#: What the plant and the controller take from each other: BEST_EFFORT, the newest sample
#: first, as ROS's sensor-data profile: a reliable reader is handed nothing newer until the
#: writer has repaired every sample it missed, and what a cut link missed is a second of
#: history (the writers keep HISTORY_DEPTH for the recorder). After a 1 s cut between two
#: network namespaces (test_link_faults, 1 kHz) the plant applied answers again 68-71 ms after
#: the link's return with a reliable reader, 0-14 ms with this one (the 1.0-1.1 s seen with
#: either in about 1 of 6 cuts was ARP's retransmission on the veth, not DDS: test/netns.py
#: gives the pair permanent neighbour entries, 0 of 18 cuts since). No loss goes unseen: the
#: stamps count what was lost, the lockstep plant re-sends a sample left unanswered and the
#: controller answers it again (``REPEAT``).
#: Shallow, since an answer more than a few samples old is never applied: a flood then costs a
#: bounded queue, and a paused node wakes up to a short backlog. VOLATILE: a sample or command
#: published before the reader matched is never handed to the loop.
LOOP_INPUT_QOS = _qos(32, DurabilityPolicy.VOLATILE, ReliabilityPolicy.BEST_EFFORT)

#: The QoS the suite's publishers offer, by kind of topic (``interface.Topic.qos``).
QOS = {"data": DATA_OFFERED_QOS, "status": STATUS_OFFERED_QOS}


def message_type(topic: interface.Topic) -> type:
    """The message class of ``topic`` (e.g. ``sensor_msgs/msg/JointState``)."""
    package, kind, name = topic.type.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def publisher(node: Node, topic: interface.Topic):
    """A publisher of one of the suite's topics, with its type and QoS."""
    return node.create_publisher(message_type(topic), topic.name, QOS[topic.qos])


def loop_input(node: Node, topic: interface.Topic, callback: Callable):
    """The raw (CDR bytes) subscription of a loop node to what the other one sends."""
    return node.create_subscription(
        message_type(topic), topic.name, callback, LOOP_INPUT_QOS, raw=True
    )


OK, WARN, ERROR = loop_health.OK, loop_health.WARN, loop_health.ERROR


def make_executor():
    """The SingleThreadedExecutor, for the supervisor's and the tests' few calls (the nodes use
    :class:`Waiter`). This rclpy's EventsExecutor ignored the context shutdown of SIGINT/SIGTERM
    in ``spin()`` (spinning a core) and, with our signal handling, lost subscriptions."""
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def load_models(node: Node, load: Callable, *args):
    """``load(*args)``, its result warnings (a poor fit, a disagreeing flutter check) logged as
    the node's warnings and kept in ``node.model_warnings`` for its diagnostics."""
    with collected() as warned:
        out = load(*args)
    for message in warned:
        node.get_logger().warning(message)
    node.model_warnings = warned
    return out


def run(name: str, factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Run the node built by ``factory`` until its ``done`` future completes (a node that
    ends by itself), Ctrl-C or SIGTERM; the process exit code. The node's ``poll()`` waits for
    and handles its own messages (:class:`Waiter`, :func:`drain`) and returns the seconds to
    sleep before the next call."""
    # Our own SIGINT/SIGTERM handlers only set a flag, checked between polls: rclpy's raise
    # KeyboardInterrupt inside whatever callback runs (measured: inside the recorder's chunk
    # compression) and its context shutdown left EventsExecutor.spin() spinning a core.
    argv = list(sys.argv if args is None else args)
    if wants_help(argv):  # a user's first habit: usage and parameters, no node started
        sys.stdout.write(node_help(name))
        return 0
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:  # malformed --ros-args
        print(f"{name}: error: {err}", file=sys.stderr)
        return 2
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    node = None
    try:
        node = factory()
        node.scheduling = real_time_setup(node)
        spin_s = getattr(node.params, "tick_spin_s", 0.0)
        while not stop and rclpy.ok() and not node.done.done():
            # A precise tick: sleep to ``spin_s`` before it, then poll until it is due.
            time.sleep(max(node.poll() - spin_s, 0.0))
    except (ConfigError, DataFileError) as err:
        print(f"{name}: error: {err}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def real_time_setup(node: Node) -> str:
    """The real-time levers of the node's parameters applied (:func:`os_realtime.apply`), once
    its models are loaded; what the node runs under, as text."""
    return os_realtime.apply(node.params, node.get_logger().warning)


def drain(subscription, limit: int = 10_000) -> int:
    """Run ``subscription``'s callback on every message waiting for it; how many.

    One executor wake-up costs 0.1-0.2 ms with the SingleThreadedExecutor; taking what is queued
    directly (as the executor itself does, ``handle.take_message``) lets the plant apply a
    command that arrived together with its timer tick, and the recorder keep up with thousands of
    messages per second.
    """
    n = 0
    with subscription.handle:
        while n < limit:
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                break
            if subscription._callback_type is subscription.CallbackType.MessageOnly:
                subscription.callback(taken[0])
            else:
                subscription.callback(*taken)
            n += 1
    return n


class Waiter:
    """Blocks on a node's subscriptions and services with one rcl wait set, then runs the
    callbacks of everything that is ready (all queued messages, each pending request).

    Hand-written because neither executor served here: the EventsExecutor of this rclpy ignored
    shutdown and lost subscriptions, and the SingleThreadedExecutor rebuilds its wait set from
    every entity of the node on each wake-up (0.1-0.2 ms, measured), which at 1 kHz took the
    CPU time the loop needs on two cores. This is the executor's own take path
    (``handle.take_message``, ``service_take_request``) without the rebuild.
    """

    def __init__(self, node: Node, subscriptions: Sequence, services: Sequence = ()) -> None:
        self.subscriptions, self.services = list(subscriptions), list(services)
        self.header = None  # of the request being answered (its caller: service_callers)
        self._wait_set = _rclpy.WaitSet(
            len(self.subscriptions), 0, 0, 0, len(self.services), 0, node.context.handle
        )

    def wait(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for a message or request; handle whatever is ready."""
        ws = self._wait_set
        ws.clear_entities()
        for sub in self.subscriptions:
            ws.add_subscription(sub.handle)
        for srv in self.services:
            ws.add_service(srv.handle)
        ws.wait(max(int(timeout_s * 1e9), 0))
        ready = set(ws.get_ready_entities("subscription"))
        for sub in self.subscriptions:
            if sub.handle.pointer in ready:
                drain(sub)
        ready = set(ws.get_ready_entities("service")) if self.services else set()
        for srv in self.services:
            if srv.handle.pointer in ready:
                with srv.handle:
                    request, header = srv.handle.service_take_request(srv.srv_type.Request)
                if header is not None:
                    self.header = header
                    srv.send_response(srv.callback(request, srv.srv_type.Response()), header)


class LoopMessages:
    """The sensor samples and voltage commands between the plant and the controller, as CDR
    bytes (:class:`~.msg_convert.StreamWire`), signed with the shared key (:mod:`message_auth`)
    when ``auth_key_file`` is set. ``sends`` is the kind this node publishes (the plant:
    ``message_auth.SAMPLE``), the other kind is what it receives."""

    def __init__(
        self,
        node: Node,
        key_file: str,
        sensors: Sequence[str],
        patches: Sequence[str],
        sends: bytes,
    ) -> None:
        self.auth = None
        self.last_rejection = ""  # why the last refused message was refused
        if key_file != NO_KEY:
            try:
                self.auth = message_auth.MessageAuth(message_auth.read_key(key_file))
            except ValueError as err:
                raise ParameterError(
                    f"parameter {node.get_name()}.auth_key_file = {key_file!r} is invalid; "
                    f"allowed: a key file of at least {message_auth.MIN_KEY_BYTES} bytes that "
                    f"only its owner can read ({err})"
                ) from err
        tag = 0 if self.auth is None else message_auth.TAG
        samples, commands = sensors_wire(sensors, tag), voltages_wire(patches, tag)
        self.sends = sends
        self.receives = (
            message_auth.COMMAND if sends == message_auth.SAMPLE else message_auth.SAMPLE
        )
        self._out, self._in = (
            (samples, commands) if sends == message_auth.SAMPLE else (commands, samples)
        )

    def encode(self, values: np.ndarray, sec: int, nanosec: int, session: str) -> bytes:
        """What to publish: the serialised message, signed for ``session`` when keyed."""
        if self.auth is None:
            return self._out.write(values, sec, nanosec)
        data = self._out.write(values, sec, nanosec, message_auth.tag_placeholder(session))
        return self.auth.sign(self.sends, data)

    def receive(
        self, data: bytes, counts: dict[str, int], session: str | None = None
    ) -> tuple[int, int, np.ndarray, str | None] | None:
        """(sec, nanosec, values, its session) of a received message (None unsigned), or None
        for one refused: counted as ``unauthenticated_<kind>s`` or ``rejected_<kind>s`` in
        ``counts``, the reason kept in ``last_rejection``. A signed one must be of ``session``
        when given."""
        kind = self.receives
        try:
            signed_for = None if self.auth is None else self.auth.verify(kind, data, session)
            return (*self._in.read(data), signed_for)
        except message_auth.AuthError as err:
            counts[f"unauthenticated_{kind.decode()}s"] += 1
            self.last_rejection = str(err)
        except MessageRejected as err:
            counts[f"rejected_{kind.decode()}s"] += 1
            self.last_rejection = str(err)
        return None


def status(node: Node, level: int, message: str, values: dict[str, object]) -> DiagnosticArray:
    """One DiagnosticArray with this node's status and key-values (strings); its hardware is
    the node's namespace (which tail's: twin tails share /diagnostics)."""
    st = DiagnosticStatus(
        level=level, name=node.get_name(), message=message, hardware_id=node.get_namespace()
    )
    st.values = [KeyValue(key=k, value=_text(v)) for k, v in values.items()]
    out = DiagnosticArray(status=[st])
    out.header.stamp = node.get_clock().now().to_msg()
    return out


def _text(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def flush(node: Node, timeout_s: float = 1.0) -> None:
    """Wait (``timeout_s`` in all) until every reliable publisher of ``node`` has its messages
    acknowledged: what is published just before the process ends is otherwise lost."""
    deadline = time.monotonic() + timeout_s
    for pub in node.publishers:
        left = max(deadline - time.monotonic(), 0.0)
        try:
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        except InvalidHandle:  # already destroyed: nothing to wait for
            continue
