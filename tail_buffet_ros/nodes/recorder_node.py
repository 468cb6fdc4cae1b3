"""``recorder_node``: every topic of the suite to MCAP, as the exact bytes received.

Subscriptions are raw (the CDR bytes as they came off the wire: re-serialising a JointState
appended junk bytes here) and reliable (a best-effort recorder lost messages at 1 kHz). Each
configured topic is subscribed when a publisher of it appears in the ROS graph (the channel
records that publisher's offered QoS), with the type found there, so
remapped topics and late publishers are recorded too. Where every publisher found offers
TRANSIENT_LOCAL (the suite's writers: ``runtime.QOS``), the subscription asks for it too and is
sent the history they kept (``runtime.HISTORY_DEPTH`` samples of the data topics): a recorder
started after the plant still records the run from its first sample (its queue is that deep
at least, to take the history at once). A VOLATILE publisher among them (another program's)
makes it VOLATILE: a TRANSIENT_LOCAL reader would match no such writer. Log time is the DDS
reception time (ns since the epoch; for the history, when it came, after the fact); publish
time is the sender's source timestamp. The file is finalised (summary
written) on Ctrl-C and SIGTERM: ``close()`` runs on every way out of
:func:`~tail_buffet_ros.nodes.runtime.run`. With ``bag_directory`` the output is a rosbag2 bag
folder: ``<folder>/<folder name>_0.mcap`` and ``metadata.yaml``.

Crash safety: chunks close after ``chunk_period_s`` (log or wall time) and the file is fsync'ed
every ``fsync_period_s``, so SIGKILL loses at most about ``chunk_period_s`` of messages
(``tail-buffet recover`` makes the rest a complete file). A write error of the file (disk full,
I/O error) stops the recording: the node writes nothing more, publishes ERROR on
``/diagnostics`` with the reason, prints one line ``recorder_node: error: ...`` and exits with
code :data:`WRITE_FAILED` (the file up to its last closed chunk stays recoverable).
"""

from __future__ import annotations

import errno
import importlib
import json
import struct
import sys
import time
from pathlib import Path

import yaml

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile  # noqa: E402
from rclpy.task import Future  # noqa: E402

from .. import interface  # noqa: E402
from ..io.bag_metadata import write_bag_metadata  # noqa: E402
from ..io.mcap_log import McapLog  # noqa: E402
from . import runtime  # noqa: E402
from .parameters import ParameterError, RecorderParameters, declare  # noqa: E402

DISCOVERY_PERIOD_S = 0.1
#: The recorder does not spin an executor (one wake-up per message would cost a core at 4,000
#: messages/s on this machine): every 5 ms it takes what the reliable queues hold.
POLL_PERIOD_S = 0.005
#: Exit code after a write error of the recording (2 is a parameter error).
WRITE_FAILED = 3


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


TRANSIENT_LOCAL = DurabilityPolicy.TRANSIENT_LOCAL


def requested_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """The recorder's QoS for a topic whose publishers offer ``offered``: reliable, ``depth``
    deep; TRANSIENT_LOCAL (their kept history too, at least ``runtime.HISTORY_DEPTH`` deep to
    take it at once) when every one of them offers it, else VOLATILE (a TRANSIENT_LOCAL reader
    matches no VOLATILE writer)."""
    late = bool(offered) and all(q.durability == TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        depth=max(depth, runtime.HISTORY_DEPTH) if late else depth,
        reliability=runtime.DATA_QOS.reliability,
        durability=TRANSIENT_LOCAL if late else DurabilityPolicy.VOLATILE,
    )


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
        super().__init__(interface.RECORDER_NODE, namespace=interface.NAMESPACE)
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
            self.log = McapLog(
                self.path,
                metadata=metadata or None,
                chunk_period_s=p.chunk_period_s,
                fsync_period_s=p.fsync_period_s,
            )
        except OSError as err:
            raise ParameterError(
                f"parameter recorder_node.output = {p.output!r} is invalid; allowed: a writable "
                f"file path ({err.strerror})"
            ) from err
        self.types: dict[str, tuple[str, str]] = {}  # topic -> (type, offered QoS)
        self.subscriptions_by_topic: dict[str, object] = {}
        self.pub_diag = runtime.publisher(self, interface.DIAGNOSTICS)
        self._due = {"discover": 0.0, "diagnostics": 0.0}
        self.failure: str | None = None  # why the recording stopped (a write error)
        self._closing = False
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
            qos = requested_qos(offered, self.params.depth)
            self.subscriptions_by_topic[topic] = self.create_subscription(
                message_class(type_name),
                topic,
                lambda data, info, topic=topic: self._on_message(topic, data, info),
                qos,
                raw=True,
            )
            durability = "transient local" if qos.durability == TRANSIENT_LOCAL else "volatile"
            self.get_logger().info(f"subscribed to {topic} ({type_name}, {durability})")

    def poll(self) -> float:
        """Take every queued message of every topic; discovery and diagnostics when due; the
        seconds until the next poll."""
        for sub in self.subscriptions_by_topic.values():
            runtime.drain(sub)
        if self.failure is not None:
            return 0.0
        now = time.monotonic()
        try:
            self.log.tick(now)  # the open chunk to disk once chunk_period_s old; fsync
        except OSError as err:
            self._fail(err)
            return 0.0
        if now >= self._due["discover"]:
            self._due["discover"] = now + DISCOVERY_PERIOD_S
            self._discover()
        if now >= self._due["diagnostics"]:
            self._due["diagnostics"] = now + self.params.diagnostics_period_s
            self._publish_diagnostics()
        return POLL_PERIOD_S

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        # Log time: when DDS received it (taken in batches, so not the time of the take).
        if self.failure is not None:
            return
        received = info.get("received_timestamp") or time.time_ns()
        try:
            self.log.write(topic, data, received, info.get("source_timestamp") or received)
        except OSError as err:
            self._fail(err)

    def _fail(self, err: OSError, finishing: bool = False, path: Path | None = None) -> None:
        """Stop recording after a write error (of ``path``, default the MCAP file): the file
        closed as it is, ERROR on /diagnostics, one line on stderr; the node then ends
        (``done``) and exits with :data:`WRITE_FAILED`."""
        log = self.log
        complete = log.closed  # the MCAP was finalised; the error is the bag's metadata.yaml
        if not log.closed:
            log.abort()
        kind = {errno.ENOSPC: "disk full", errno.EDQUOT: "disk quota exceeded"}.get(
            err.errno, "I/O error" if err.errno == errno.EIO else "write error"
        )
        if complete:
            keep = f"{self.path} itself is complete"
        elif log.flushed_end_ns is not None and log.start_ns is not None:
            span = 1e-9 * (log.flushed_end_ns - log.start_ns)
            plant = self._plant_time_on_disk()
            upto = f"{span:.2f} s" if plant is None else f"plant time {plant:.2f} s"
            also = "" if plant is None else f"{span:.2f} s after its first message, "
            # A lower bound: the chunk being closed when the write failed may be complete too.
            keep = (
                f"at least the recording up to {upto} ({also}{log.flushed_messages} messages) "
                "is recoverable with tail-buffet recover"
            )
            if finishing and log.flushed_messages == sum(log.counts.values()):
                keep = f"every message is on disk but not the summary: {keep}"
        else:
            keep = "no complete chunk was written (nothing to recover)"
        what = " while finalising it" if finishing else ""
        self.failure = f"{kind} writing {path or self.path}{what} ({err.strerror or err}); {keep}"
        try:
            print(f"recorder_node: error: {self.failure}", file=sys.stderr, flush=True)
        except OSError:  # stderr on the full disk too: /diagnostics still says it
            pass
        self._publish_diagnostics()
        if not self.done.done():
            self.done.set_result(WRITE_FAILED)

    def _plant_time_on_disk(self) -> float | None:
        """The last /clock time (s) in a closed chunk, from its CDR bytes; None without one."""
        for topic, (type_name, _) in self.types.items():
            data = self.log.flushed_last.get(topic)
            if type_name == "rosgraph_msgs/msg/Clock" and data is not None and len(data) >= 12:
                sec, nanosec = struct.unpack("<iI" if data[1] else ">iI", data[4:12])
                return sec + 1e-9 * nanosec
        return None

    def _publish_diagnostics(self) -> None:
        missing = [t for t in self.topics if t not in self.subscriptions_by_topic]
        values = {
            "output": str(self.path),
            **{f"messages {t}": n for t, n in self.log.counts.items()},
            "topics_not_seen": ", ".join(missing),
            "chunks": self.log.chunks,
            "bytes_written": self.log.bytes_written,
        }
        level = runtime.WARN if missing else runtime.OK
        message = f"waiting for {', '.join(missing)}" if missing else "recording"
        if self.failure is not None:
            level, message = runtime.ERROR, self.failure
        self.pub_diag.publish(runtime.status(self, level, message, values))

    def close(self) -> None:
        """Finalise the MCAP file (and the bag's metadata.yaml); after a write error only
        deliver the ERROR status. Runs once."""
        if self._closing:
            return
        self._closing = True
        if self.failure is None:
            for sub in self.subscriptions_by_topic.values():  # what arrived since the last poll
                runtime.drain(sub)
        if self.failure is None and not self.log.closed:
            try:
                self.log.close()
            except OSError as err:
                self._fail(err, finishing=True)
        if self.failure is None and self.folder is not None:
            try:
                write_bag_metadata(
                    self.folder,
                    self.path.name,
                    self.types,
                    self.log.counts,
                    self.log.start_ns or 0,
                    self.log.end_ns or 0,
                )
            except OSError as err:
                self._fail(err, finishing=True, path=self.folder / "metadata.yaml")
        if self.failure is None:
            total = sum(self.log.counts.values())
            try:
                print(f"recorder_node: wrote {total} messages to {self.path}", file=sys.stderr)
            except OSError:
                pass
        else:
            runtime.flush(self)  # the ERROR status reaches its subscribers before the exit


def main(args: list[str] | None = None) -> int:
    """Console script ``recorder_node``; exit code :data:`WRITE_FAILED` after a write error."""
    nodes: list[RecorderNode] = []

    def factory() -> RecorderNode:
        nodes.append(RecorderNode())
        return nodes[-1]

    code = runtime.run("recorder_node", factory, args)
    if code == 0 and nodes and nodes[0].failure is not None:
        return WRITE_FAILED
    return code


if __name__ == "__main__":
    sys.exit(main())
