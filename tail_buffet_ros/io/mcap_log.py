"""MCAP recording of ROS 2 messages as their raw CDR bytes (readable by mcap_ros2 and rosbag2).

Schemas are ``ros2msg`` text: the type's ``.msg`` file followed by each nested type's definition,
each introduced by a line of 80 ``=`` and ``MSG: pkg/Type`` (rosbag2's convention;
mcap-ros2-support does not generate it). The ``.msg`` files come from the installed ROS packages
(the ament prefixes, which include the Python prefix where the PyPI wheels install them). Chunks
are zstd-compressed; ``close()`` writes the summary, so a finalised file is complete.

Crash safety: a chunk is closed (compressed and handed to the OS) when it reaches ``chunk_size``
bytes, when its messages span ``chunk_period_s`` of log time, and, through :meth:`McapLog.tick`,
once it has been open for ``chunk_period_s`` of wall time; the file is fsync'ed every
``fsync_period_s``. So a killed recorder loses at most the open chunk (about ``chunk_period_s``),
and power loss at most ``fsync_period_s`` more; ``tail-buffet recover`` (:mod:`.mcap_recover`)
rewrites such a file with its summary. The file is written unbuffered (a few ``write`` calls per
chunk): after a failed write (disk full) the file is exactly a prefix of the stream, with no gap.
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

from ..exceptions import DataFileError

#: Field types of the ROS 2 interface language that need no definition of their own.
PRIMITIVES = {
    "bool",
    "byte",
    "char",
    "float32",
    "float64",
    "int8",
    "uint8",
    "int16",
    "uint16",
    "int32",
    "uint32",
    "int64",
    "uint64",
    "string",
    "wstring",
}


def _msg_file(package: str, name: str) -> Path:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes + [sys.prefix]:
        path = Path(prefix) / "share" / package / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    raise DataFileError(
        f"message definition {package}/msg/{name}.msg not found under {prefixes + [sys.prefix]}"
    )


def _nested_types(text: str, package: str) -> list[str]:
    """``pkg/Type`` of every non-primitive field, in order of appearance."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line.split()[0]:
            continue
        field_type = re.sub(r"\[.*?\]$", "", line.split()[0])
        field_type = re.sub(r"<=\d+$", "", field_type)  # bounded strings
        if field_type in PRIMITIVES or field_type.startswith(("string<", "wstring<")):
            continue
        out.append(field_type if "/" in field_type else f"{package}/{field_type}")
    return out


def message_definition(type_name: str) -> str:
    """The ros2msg schema of ``pkg/msg/Type`` with its dependencies (depth first, once each)."""
    package, _, name = type_name.split("/")
    text = _msg_file(package, name).read_text()
    parts, seen = [text], set()
    stack = list(reversed(_nested_types(text, package)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        dep_pkg, dep_name = dep.split("/")
        dep_text = _msg_file(dep_pkg, dep_name).read_text()
        parts.append("=" * 80 + f"\nMSG: {dep_pkg}/{dep_name}\n" + dep_text)
        stack.extend(reversed(_nested_types(dep_text, dep_pkg)))
    return "\n".join(part.rstrip("\n") for part in parts) + "\n"


#: Largest chunk (bytes of uncompressed records) before it is closed regardless of its span.
CHUNK_SIZE = 1024 * 1024
#: Bytes of a message record besides its data (opcode, length, channel, sequence, two times).
MESSAGE_OVERHEAD = 31


class RawFile:
    """An unbuffered, write-only file for :class:`mcap.writer.Writer` (``write``, ``tell``,
    ``flush``): every ``write`` goes to the OS completely or raises, so what is on disk is always
    a prefix of what was written (a buffered file could drop a middle part after ENOSPC)."""

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.position = 0  # bytes written

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            self.position += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered here."""

    def fsync(self) -> None:
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            os.close(fd)


class McapLog:
    """An MCAP file of raw CDR messages; one channel per topic.

    ``chunk_period_s``: longest span of log time in one chunk and longest wall time a chunk stays
    open (with :meth:`tick`); ``fsync_period_s``: fsync at most this often (0: never). An
    ``OSError`` of the file (ENOSPC, EIO) propagates from :meth:`write`, :meth:`tick` and
    :meth:`close`; then :meth:`abort` closes the file as it is (recoverable up to
    :attr:`flushed_end_ns`).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: dict[str, str] | None = None,
        chunk_period_s: float = 0.1,
        fsync_period_s: float = 1.0,
        chunk_size: int = CHUNK_SIZE,
    ) -> None:
        if not chunk_period_s > 0 or not fsync_period_s >= 0 or chunk_size < 1:
            raise ValueError(
                f"McapLog: chunk_period_s {chunk_period_s} must be > 0, fsync_period_s "
                f"{fsync_period_s} >= 0, chunk_size {chunk_size} >= 1"
            )
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = RawFile(self.path)
        self._period_ns = int(round(chunk_period_s * 1e9))
        self._period_s, self._fsync_period_s = chunk_period_s, fsync_period_s
        self._chunk_size = chunk_size
        # The writer's own size limit stays as a backstop (it also counts schemas, channels).
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.start_ns: int | None = None  # log times of the first and the last message
        self.end_ns: int | None = None
        #: In closed chunks handed to the OS (what a killed process leaves): the last log time and
        #: the number of messages.
        self.flushed_end_ns: int | None = None
        self.flushed_messages = 0
        #: The last message of each topic in a closed chunk (e.g. the plant time on disk).
        self.flushed_last: dict[str, bytes] = {}
        self._open_last: dict[str, bytes] = {}
        self.chunks = 0  # closed by this class (by span, age or close)
        self.closed = False
        self._messages = 0
        self._open: tuple[int, int, float, int] | None = None  # lo_ns, hi_ns, opened, bytes
        self._synced = (time.monotonic(), 0)  # when, bytes written then
        try:
            self._writer.start(profile="ros2", library="tail_buffet_ros")
            if metadata:
                self._writer.add_metadata("tail_buffet_ros", metadata)
        except BaseException:
            self._file.close()
            raise

    def add_channel(self, topic: str, type_name: str, qos_yaml: str = "") -> int:
        """Register ``topic`` carrying ``pkg/msg/Type``; returns the channel id."""
        if topic in self._channels:
            return self._channels[topic]
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=message_definition(type_name).encode()
            )
        channel = self._writer.register_channel(
            topic=topic,
            message_encoding="cdr",
            schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_yaml} if qos_yaml else {},
        )
        self._channels[topic], self._sequence[topic], self.counts[topic] = channel, 0, 0
        return channel

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Append one serialized message of a registered topic (closing the open chunk first
        when this message would stretch it past ``chunk_period_s`` of log time)."""
        size = len(data) + MESSAGE_OVERHEAD
        if self._open is not None:
            lo, hi, opened, nbytes = self._open
            lo, hi = min(lo, log_time_ns), max(hi, log_time_ns)
            if hi - lo > self._period_ns or nbytes + size > self._chunk_size:
                self.flush()
            else:
                self._open = (lo, hi, opened, nbytes + size)
        if self._open is None:
            self._open = (log_time_ns, log_time_ns, time.monotonic(), size)
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=log_time_ns,
            publish_time=publish,
            data=data,
            sequence=self._sequence[topic],
        )
        self._sequence[topic] += 1
        self.counts[topic] += 1
        self._open_last[topic] = data
        self._messages += 1
        if self.start_ns is None:
            self.start_ns = log_time_ns
        self.end_ns = log_time_ns

    def flush(self) -> None:
        """Close the open chunk (if it has messages): compressed, indexed, written to the OS."""
        if self._open is None:
            return
        hi = self._open[1]
        self._writer.flush()
        self._open = None
        self.chunks += 1
        self.flushed_end_ns = hi if self.flushed_end_ns is None else max(self.flushed_end_ns, hi)
        self.flushed_messages = self._messages
        self.flushed_last.update(self._open_last)
        self._open_last = {}

    def tick(self, now: float | None = None) -> None:
        """Close the open chunk once it is ``chunk_period_s`` old (wall time, ``time.monotonic``),
        and fsync when ``fsync_period_s`` has passed since the last fsync and bytes were
        written since; call it often (the recorder does on every poll)."""
        now = time.monotonic() if now is None else now
        if self._open is not None and now - self._open[2] >= self._period_s:
            self.flush()
        synced_at, synced_bytes = self._synced
        if (
            self._fsync_period_s > 0
            and now - synced_at >= self._fsync_period_s
            and self._file.position > synced_bytes
        ):
            self._file.fsync()
            self._synced = (now, self._file.position)

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the OS so far."""
        return self._file.position

    def close(self) -> None:
        """Write the summary, fsync and close the file (idempotent)."""
        if self.closed:
            return
        self.flush()
        self._writer.finish()
        if self._fsync_period_s > 0:
            self._file.fsync()
        self._file.close()
        self.closed = True

    def abort(self) -> None:
        """Close the file as it is, writing nothing more (after a failed write: the file is a
        prefix of the stream, recoverable up to the last closed chunk)."""
        self._file.close()
        self.closed = True
