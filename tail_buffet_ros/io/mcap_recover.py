"""Recovery of a truncated MCAP recording (a recorder killed, out of disk, power lost): no ROS.

The input is read from the start as a stream of top-level records, each checked before it is
kept: its length within the file, its fields complete, a chunk decompressed to its stated size
with a matching CRC and whole records inside, every message on a channel defined before it.
Reading stops at the first record that fails (or at the data section's end); everything before
it — schemas, channels, metadata records, attachments and every message of the complete chunks —
is written to a new file with :class:`mcap.writer.Writer`, which adds the summary, statistics
and indexes that seeking readers (``mcap.reader.make_reader``, ``mcap_ros2``, rosbags, rosbag2)
need. Messages keep their log and publish times, sequence numbers and file order.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Header,
    Message,
    Metadata,
    Schema,
)
from mcap.writer import CompressionType, Writer

from ..exceptions import DataFileError

MAGIC = b"\x89MCAP0\r\n"
#: A record longer than this is taken for corruption (the recorder's chunks are ~1 MiB).
MAX_RECORD_BYTES = 1 << 30


_END = object()  # what _records yields at the data section's end


class _Bad(Exception):
    """The record at hand is not valid: reading stops before it."""


class _StrictStream(ReadDataStream):
    """A ReadDataStream whose short reads raise (mcap's returns what there is)."""

    def read(self, length: int) -> bytes:
        data = super().read(length)
        if len(data) != length:
            raise EndOfFile()
        return data


@dataclass
class Recovery:
    """What :func:`recover` kept and dropped."""

    input_bytes: int
    valid_bytes: int  # the prefix of the input made of valid records
    complete: bool  # the input's data section ended properly (DataEnd reached)
    stopped_because: str
    messages: dict[str, int] = field(default_factory=dict)  # per topic
    schemas: int = 0
    channels: int = 0
    metadata: int = 0
    attachments: int = 0
    chunks: int = 0
    start_ns: int | None = None  # log times of the first and the last message
    end_ns: int | None = None

    @property
    def bytes_dropped(self) -> int:
        return self.input_bytes - self.valid_bytes

    @property
    def message_count(self) -> int:
        return sum(self.messages.values())

    def summary(self) -> dict[str, object]:
        """The JSON-able facts (``tail-buffet recover --json``)."""
        span = None if self.start_ns is None else 1e-9 * (self.end_ns - self.start_ns)
        return {
            "messages": dict(self.messages),
            "message_count": self.message_count,
            "input_bytes": self.input_bytes,
            "valid_bytes": self.valid_bytes,
            "bytes_dropped": self.bytes_dropped,
            "complete": self.complete,
            "stopped_because": self.stopped_because,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "duration_s": span,
            "chunks": self.chunks,
            "schemas": self.schemas,
            "channels": self.channels,
            "metadata_records": self.metadata,
            "attachments": self.attachments,
        }


#: The records a recovered file keeps, by opcode.
_KEPT = {
    Opcode.HEADER: Header,
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.MESSAGE: Message,
    Opcode.CHUNK: Chunk,
    Opcode.METADATA: Metadata,
    Opcode.ATTACHMENT: Attachment,
}


def _parse(opcode: int, body: bytes):
    stream = _StrictStream(io.BytesIO(body))
    kind = _KEPT.get(opcode)
    if kind is None:
        return None  # indexes, statistics...: rebuilt by the writer
    try:
        record = kind.read(stream, len(body)) if kind is Message else kind.read(stream)
    except (EndOfFile, struct.error, UnicodeDecodeError, ValueError) as err:
        raise _Bad(f"malformed {Opcode(opcode).name.lower()} record ({err or 'short'})") from err
    if stream.count > len(body):
        raise _Bad(f"{Opcode(opcode).name.lower()} record longer than its length")
    return record


def _chunk_records(chunk: Chunk) -> list:
    """The schema, channel and message records of a chunk, checked whole."""
    if chunk.uncompressed_size > MAX_RECORD_BYTES:
        raise _Bad(f"chunk of {chunk.uncompressed_size} bytes uncompressed")
    try:
        if chunk.compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size
            )
        elif chunk.compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise _Bad(f"chunk compression {chunk.compression!r} unknown")
    except _Bad:
        raise
    except Exception as err:  # zstandard.ZstdError, lz4's RuntimeError, ImportError
        raise _Bad(f"chunk does not decompress ({err})") from err
    if len(data) != chunk.uncompressed_size:
        raise _Bad("chunk decompresses to another size than its header says")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _Bad("chunk CRC mismatch")
    out, pos = [], 0
    while pos < len(data):
        if len(data) - pos < 9:
            raise _Bad("chunk ends inside a record header")
        opcode, length = struct.unpack_from("<BQ", data, pos)
        body = data[pos + 9 : pos + 9 + length]
        if len(body) != length:
            raise _Bad("chunk ends inside a record")
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
            out.append(_parse(opcode, body))
        pos += 9 + length
    return out


def _records(f, size: int, state: dict) -> Iterator[tuple[object, int]]:
    """(record, end offset) of each valid top-level record after the magic (a chunk: the list
    of its records; None: a record the output rebuilds, such as an index; ``_END`` at the data
    end); sets ``state['why']`` and ``state['complete']`` when it stops."""
    pos = len(MAGIC)
    while True:
        head = f.read(9)
        if len(head) == 0:
            state["why"] = "end of file (no data end record: not finalised)"
            return
        if len(head) < 9:
            state["why"] = f"file ends inside a record header at byte {pos}"
            return
        opcode, length = struct.unpack("<BQ", head)
        if opcode == 0:  # not an MCAP opcode: zeros past the end of what was written
            state["why"] = f"no record at byte {pos} (opcode 0)"
            return
        if length > min(MAX_RECORD_BYTES, size - pos - 9):
            state["why"] = f"record at byte {pos} runs past the end of the file (truncated)"
            return
        body = f.read(length)
        end = pos + 9 + length
        if opcode == Opcode.DATA_END:
            state["why"], state["complete"] = (
                "data end record (the data section is complete)",
                True,
            )
            yield _END, end
            return
        if opcode == Opcode.FOOTER:
            state["why"], state["complete"] = "footer", True
            yield _END, end
            return
        try:
            record = _parse(opcode, body)
            if isinstance(record, Chunk):
                record = _chunk_records(record)
        except _Bad as err:
            state["why"] = f"{err} at byte {pos}"
            return
        yield record, end
        pos = end


class _Output:
    """The recovered file being written: ids of the input mapped to the writer's."""

    def __init__(self, path: Path, header: Header) -> None:
        self.file = open(path, "xb")
        self.writer = Writer(self.file, compression=CompressionType.ZSTD)
        self.writer.start(profile=header.profile, library=header.library or "tail_buffet_ros")
        self.schemas: dict[int, int] = {0: 0}  # input id -> output id
        self.schema_keys: dict[int, tuple] = {}
        self.channels: dict[int, int] = {}
        self.channel_keys: dict[int, tuple] = {}
        self.topics: dict[int, str] = {}


def _stage(records: list, out: _Output) -> list:
    """Check the records of one top-level record (a chunk: several) against what is known;
    the actions to apply (all or none)."""
    actions, schemas, channels = [], dict(out.schema_keys), dict(out.channel_keys)

    def define(table: dict, what: str, r, key: tuple) -> None:
        """A schema or channel: new (kept), repeated (dropped) or redefined (an error)."""
        if r.id in table and table[r.id] != key:
            raise _Bad(f"{what} {r.id} redefined differently")
        if r.id not in table:
            table[r.id] = key
            actions.append(r)

    for r in records:
        if isinstance(r, Schema):
            define(schemas, "schema", r, (r.name, r.encoding, r.data))
        elif isinstance(r, Channel):
            if r.schema_id != 0 and r.schema_id not in schemas:
                raise _Bad(f"channel {r.id} uses schema {r.schema_id}, not defined before it")
            key = (r.topic, r.message_encoding, r.schema_id, tuple(sorted(r.metadata.items())))
            define(channels, "channel", r, key)
        elif isinstance(r, Message):
            if r.channel_id not in channels:
                raise _Bad(f"message on channel {r.channel_id}, not defined before it")
            actions.append(r)
        else:
            actions.append(r)
    return actions


def _apply(actions: list, out: _Output, rec: Recovery) -> None:
    w = out.writer
    for r in actions:
        if isinstance(r, Schema):
            out.schemas[r.id] = w.register_schema(name=r.name, encoding=r.encoding, data=r.data)
            out.schema_keys[r.id] = (r.name, r.encoding, r.data)
            rec.schemas += 1
        elif isinstance(r, Channel):
            out.channels[r.id] = w.register_channel(
                topic=r.topic,
                message_encoding=r.message_encoding,
                schema_id=out.schemas[r.schema_id],
                metadata=dict(r.metadata),
            )
            out.channel_keys[r.id] = (
                r.topic,
                r.message_encoding,
                r.schema_id,
                tuple(sorted(r.metadata.items())),
            )
            out.topics[r.id] = r.topic
            rec.messages.setdefault(r.topic, 0)
            rec.channels += 1
        elif isinstance(r, Message):
            w.add_message(
                channel_id=out.channels[r.channel_id],
                log_time=r.log_time,
                data=r.data,
                publish_time=r.publish_time,
                sequence=r.sequence,
            )
            rec.messages[out.topics[r.channel_id]] += 1
            rec.start_ns = r.log_time if rec.start_ns is None else min(rec.start_ns, r.log_time)
            rec.end_ns = r.log_time if rec.end_ns is None else max(rec.end_ns, r.log_time)
        elif isinstance(r, Metadata):
            w.add_metadata(r.name, dict(r.metadata))
            rec.metadata += 1
        elif isinstance(r, Attachment):
            w.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
            rec.attachments += 1


def recover(src: str | os.PathLike, dst: str | os.PathLike) -> Recovery:
    """Write the valid prefix of the MCAP file ``src`` as a complete file ``dst``.

    Raises :class:`DataFileError` (one line) when ``src`` cannot be read or is not MCAP, holds no
    complete message, or ``dst`` exists or is ``src``; ``dst`` is then not created.
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() or os.path.abspath(dst) == os.path.abspath(src):
        same = dst.exists() and src.exists() and os.path.samefile(src, dst)
        what = "is the input file" if same or dst == src else "exists (not overwritten)"
        raise DataFileError(f"{dst}: the output {what}")
    try:
        f = open(src, "rb")
    except OSError as err:
        raise DataFileError(f"{src}: cannot open ({err.strerror})") from err
    tmp = dst.with_name(f".{dst.name}.recovering-{os.getpid()}")
    out = None
    try:
        with f:
            size = os.fstat(f.fileno()).st_size
            if f.read(len(MAGIC)) != MAGIC:
                raise DataFileError(f"{src}: not an MCAP file (no MCAP magic at the start)")
            state: dict = {"why": "", "complete": False}
            rec = Recovery(size, len(MAGIC), False, "")
            for record, end in _records(f, size, state):
                if record is _END:  # data end / footer
                    rec.valid_bytes = end
                    break
                if record is None:  # an index or statistics: the writer makes its own
                    rec.valid_bytes = end
                    continue
                if out is None:
                    if not isinstance(record, Header):
                        state["why"] = f"no header record at byte {len(MAGIC)}"
                        break
                    out = _Output(tmp, record)
                    rec.valid_bytes = end
                    continue
                try:
                    actions = _stage(record if isinstance(record, list) else [record], out)
                except _Bad as err:
                    state["why"] = f"{err} at byte {rec.valid_bytes}"
                    break
                _apply(actions, out, rec)
                rec.chunks += isinstance(record, list)
                rec.valid_bytes = end
            rec.complete, rec.stopped_because = state["complete"], state["why"]
        if out is None or rec.message_count == 0:
            raise DataFileError(
                f"{src}: no complete message to recover (valid up to byte {rec.valid_bytes} of "
                f"{size}: {rec.stopped_because})"
            )
        out.writer.finish()
        out.file.close()
        try:
            os.link(tmp, dst)  # never replaces a file created meanwhile
        except FileExistsError as err:
            raise DataFileError(f"{dst}: the output exists (not overwritten)") from err
        except OSError:  # no hard links on this file system
            os.replace(tmp, dst)
        return rec
    except OSError as err:
        raise DataFileError(f"{dst}: cannot write the recovered file ({err.strerror})") from err
    finally:
        if out is not None and not out.file.closed:
            out.file.close()
        if tmp.exists():
            tmp.unlink()
