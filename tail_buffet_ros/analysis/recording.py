"""Reading a recorded SIL run: an MCAP file of the suite's topics, decoded and checked, no ROS
needed (:func:`read_recording`; the analysis of it is :mod:`.replay`).

The file is read in one streaming pass (``mcap.stream_reader``) and decoded with ``mcap_ros2``,
so it works without rclpy and also on a file whose recorder was killed before finalising it (the
messages before the cut are used). What the nodes write (the suite interface's topics, in the
run's namespace, ``/tail`` unless remapped):

- ``monitor`` (JointState, one per plant sample k, stamp t_k): ``<point>.z`` the displacement
  at the monitor point (m), then ``<patch>.V`` the voltages applied over [t_k, t_k+1) (V);
- ``sensors`` (JointState, stamp t_k) and ``voltage_cmd`` (JointState, stamped with
  the sensor sample it answers): only stamps and log times are used here (losses, latency);
- ``/diagnostics`` (DiagnosticArray): the last status of each node up to the plant's last one;
- the metadata record ``tail_buffet_ros`` (strings such as ``rate_hz``, ``controller``).

Times are plant (sim) time from the stamps; latencies come from the log times, i.e. when the
recorder received each message.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from mcap.records import Channel, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from .. import interface
from ..exceptions import DataFileError

log = logging.getLogger(__name__)

PLANT_NODE, RECORDER_NODE = interface.PLANT_NODE, interface.RECORDER_NODE


METADATA_NAME = "tail_buffet_ros"


class MalformedMessage(ValueError):
    """A decoded message does not have the recording contract's content; the text says why."""


@dataclass
class Stamped:
    """Stamps (ns, plant time) and log times (ns, recorder wall clock) of one topic."""

    stamps_ns: np.ndarray
    log_ns: np.ndarray


@dataclass
class MonitorSeries:
    """Monitor samples sorted by stamp: t (s), z (m) and applied voltages V (n x n_patches)."""

    t: np.ndarray
    z: np.ndarray
    V: np.ndarray
    stamps_ns: np.ndarray
    point: str
    patches: list[str]


@dataclass
class Recording:
    """What a recording holds, decoded and checked."""

    path: Path
    metadata: dict[str, str]
    messages: dict[str, int]
    skipped: dict[str, int]
    monitor: MonitorSeries
    sensors: Stamped
    commands: Stamped
    diagnostics: dict[str, dict[str, Any]]
    diagnostic_status: dict[str, dict[str, Any]]


# -- reading -------------------------------------------------------------------------------------
def iter_records(path: Path) -> Iterator[McapRecord]:
    """The records of an MCAP file in file order (chunks decompressed).

    A file cut short (no summary: a recorder killed before finalising) yields the records before
    the cut, with a warning. Raises DataFileError for a file that cannot be opened or read as MCAP.
    """
    try:
        f = open(path, "rb")
    except OSError as err:
        raise DataFileError(f"{path}: cannot open the recording ({err.strerror})") from err
    with f:
        size, n = os.fstat(f.fileno()).st_size, 0
        if size == 0:
            raise DataFileError(f"{path}: empty file, not an MCAP recording")
        try:
            for record in StreamReader(f).records:
                n += 1
                yield record
        # A cut shows as whatever the parser meets in the partial record (short struct, zstd
        # error, EndOfFile); it is a cut when the header was read and the file is exhausted.
        except Exception as err:
            if n == 0 or f.tell() < size:
                why = str(err) or type(err).__name__
                raise DataFileError(f"{path}: not a readable MCAP file ({why})") from err
            log.warning("%s ends early (recording not finalised?): using what precedes", path)


def stamp_ns(msg: Any) -> int:
    """header.stamp of a decoded message in integer nanoseconds (exact, for matching)."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def monitor_sample(msg: Any) -> tuple[str, float, list[float], list[str]]:
    """(point, z, applied voltages, patch names) of a monitor message; MalformedMessage if its
    names and positions do not match or a value is not finite."""
    names, values = list(msg.name), [float(v) for v in msg.position]
    if len(values) != len(names):
        raise MalformedMessage(f"{len(values)} positions for {len(names)} names")
    z_idx = [i for i, n in enumerate(names) if n.endswith(interface.DISPLACEMENT_SUFFIX)]
    v_idx = [i for i, n in enumerate(names) if n.endswith(interface.VOLTAGE_SUFFIX)]
    if len(z_idx) != 1 or not v_idx:
        raise MalformedMessage(f"names {names}: expected one '<point>.z' and '<patch>.V' entries")
    if not all(math.isfinite(v) for v in values):
        raise MalformedMessage(f"non-finite values {values}")
    return (
        names[z_idx[0]][: -len(interface.DISPLACEMENT_SUFFIX)],
        values[z_idx[0]],
        [values[i] for i in v_idx],
        [names[i][: -len(interface.VOLTAGE_SUFFIX)] for i in v_idx],
    )


def checked_stamp(msg: Any, field: str) -> int:
    """Stamp of a JointState whose ``field`` has one value per name, else MalformedMessage."""
    n_values, n_names = len(getattr(msg, field)), len(msg.name)
    if n_names == 0 or n_values != n_names:
        raise MalformedMessage(f"{n_values} {field} values for {n_names} names")
    return stamp_ns(msg)


def parse_value(text: str) -> float | str:
    """A diagnostic value as a float where it is a finite number, else the string (JSON-safe)."""
    try:
        value = float(text)
    except ValueError:
        return text
    return value if math.isfinite(value) else text


class _Collector:
    """Accumulates the decoded content of one pass over the records."""

    def __init__(self, path: Path, namespace: str) -> None:
        self.path, self.namespace = path, namespace
        self.topic = {  # the suite's recorded topics in the run's namespace
            t.name: t.resolved(namespace)
            for t in (
                interface.SENSORS,
                interface.COMMANDS,
                interface.MONITOR,
                interface.DIAGNOSTICS,
            )
        }
        self.handlers = {self.topic[name]: fn for name, fn in self.HANDLERS.items()}
        self.factory = DecoderFactory()
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.decoders: dict[int, Callable[[bytes], Any]] = {}
        self.metadata: dict[str, str] = {}
        self.messages: dict[str, int] = {}
        self.skipped: dict[str, int] = {}
        self.reasons: dict[str, str] = {}
        self.monitor: list[tuple[int, int, float, list[float]]] = []
        self.channel_names: tuple[str, list[str]] | None = None
        self.stamps: dict[str, list[tuple[int, int]]] = {"sensors": [], "commands": []}
        self.statuses: list[tuple[int, Any]] = []  # (log time, DiagnosticStatus)

    def add(self, record: McapRecord) -> None:
        """Take one record; a message that fails to decode or check is counted, not raised."""
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record
        elif isinstance(record, Metadata) and record.name == METADATA_NAME:
            self.metadata.update(record.metadata)
        elif isinstance(record, Message) and record.channel_id in self.channels:
            topic = self.channels[record.channel_id].topic
            self.messages[topic] = self.messages.get(topic, 0) + 1
            handler = self.handlers.get(topic)
            if handler is not None:
                try:
                    handler(self, self._decode(record), record.log_time)
                except Exception as err:  # anything a malformed payload raises: count, go on
                    self.skipped[topic] = self.skipped.get(topic, 0) + 1
                    self.reasons.setdefault(topic, f"{type(err).__name__}: {err}")

    def _decode(self, message: Message) -> Any:
        decoder = self.decoders.get(message.channel_id)
        if decoder is None:
            channel = self.channels[message.channel_id]
            decoder = self.factory.decoder_for(
                channel.message_encoding, self.schemas.get(channel.schema_id)
            )
            if decoder is None:
                raise MalformedMessage(f"no ros2msg/cdr decoder for channel {channel.topic}")
            self.decoders[message.channel_id] = decoder
        return decoder(message.data)

    def _on_monitor(self, msg: Any, log_time: int) -> None:
        point, z, volts, patches = monitor_sample(msg)
        if self.channel_names is None:
            self.channel_names = (point, patches)
        elif self.channel_names != (point, patches):
            raise MalformedMessage(f"channels {point}, {patches} differ from the first message")
        self.monitor.append((stamp_ns(msg), log_time, z, volts))

    def _on_sensors(self, msg: Any, log_time: int) -> None:
        self.stamps["sensors"].append((checked_stamp(msg, "velocity"), log_time))

    def _on_commands(self, msg: Any, log_time: int) -> None:
        self.stamps["commands"].append((checked_stamp(msg, "effort"), log_time))

    def _on_diagnostics(self, msg: Any, log_time: int) -> None:
        self.statuses.extend((log_time, st) for st in msg.status if self._ours(st))

    def _ours(self, st: Any) -> bool:
        """A status of this run's tail: its hardware is the namespace (a node's status names
        the node's namespace: twin tails share /diagnostics), or names none (older recordings),
        or it is the recorder's (one for every tail)."""
        hw = st.hardware_id
        return hw == self.namespace or not hw.startswith("/") or st.name == RECORDER_NODE

    def last_statuses(self) -> dict[str, Any]:
        """Each node's last status up to the plant's final one: what a node reports after the
        plant has ended (the controller's watchdog, by design) is not the run's state."""
        plant = [t for t, st in self.statuses if st.name == PLANT_NODE]
        end = max(plant) if plant else None
        last: dict[str, tuple[int, Any]] = {}
        for t, st in self.statuses:
            if (end is None or t <= end) and (st.name not in last or t >= last[st.name][0]):
                last[st.name] = (t, st)
        return {name: st for name, (_, st) in last.items()}

    HANDLERS = {  # by the interface's topic names
        interface.MONITOR.name: _on_monitor,
        interface.SENSORS.name: _on_sensors,
        interface.COMMANDS.name: _on_commands,
        interface.DIAGNOSTICS.name: _on_diagnostics,
    }


def first_per_stamp(stamps_ns: np.ndarray, log_ns: np.ndarray) -> np.ndarray:
    """Indices of the earliest-logged message of each distinct stamp, in stamp order."""
    order = np.lexsort((log_ns, stamps_ns))
    sorted_stamps = stamps_ns[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = sorted_stamps[1:] != sorted_stamps[:-1]
    return order[first]


def _stamped(pairs: list[tuple[int, int]]) -> Stamped:
    arr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return Stamped(arr[:, 0], arr[:, 1])


def _monitor_series(c: _Collector) -> MonitorSeries:
    if not c.monitor:
        found = ", ".join(sorted(c.messages)) or "no messages"
        monitor = c.topic[interface.MONITOR.name]
        what = "no valid messages on" if monitor in c.messages else "no topic"
        raise DataFileError(f"{c.path}: {what} {monitor} (found: {found})")
    stamps = np.array([m[0] for m in c.monitor], dtype=np.int64)
    keep = first_per_stamp(stamps, np.array([m[1] for m in c.monitor], dtype=np.int64))
    if len(keep) < len(stamps):
        log.warning("%s: %d repeated monitor stamps ignored", c.path, len(stamps) - len(keep))
    if len(keep) < 2:
        raise DataFileError(
            f"{c.path}: one valid {c.topic[interface.MONITOR.name]} sample; need at least two"
        )
    point, patches = c.channel_names
    return MonitorSeries(
        t=stamps[keep] * 1e-9,
        z=np.array([c.monitor[i][2] for i in keep]),
        V=np.array([c.monitor[i][3] for i in keep]),
        stamps_ns=stamps[keep],
        point=point,
        patches=patches,
    )


def read_recording(path: str | Path, namespace: str = interface.NAMESPACE) -> Recording:
    """Decode a recording of the suite run in ``namespace``; malformed messages are skipped and
    counted (with a warning).

    Raises DataFileError when the file is missing, is not MCAP, or has no valid monitor data.
    """
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"{path}: no such recording file")
    c = _Collector(path, namespace)
    for record in iter_records(path):
        c.add(record)
    for topic, n in c.skipped.items():
        log.warning(
            "%s: %d malformed %s messages skipped (first: %s)", path, n, topic, c.reasons[topic]
        )
    statuses = c.last_statuses()
    return Recording(
        path=path,
        metadata=dict(c.metadata),
        messages=c.messages,
        skipped=c.skipped,
        monitor=_monitor_series(c),
        sensors=_stamped(c.stamps["sensors"]),
        commands=_stamped(c.stamps["commands"]),
        diagnostics={
            name: {kv.key: parse_value(kv.value) for kv in st.values}
            for name, st in statuses.items()
        },
        diagnostic_status={
            name: {"level": int(st.level), "message": st.message} for name, st in statuses.items()
        },
    )
