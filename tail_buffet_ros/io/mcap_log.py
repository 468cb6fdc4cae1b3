"""MCAP recording of ROS 2 messages as their raw CDR bytes (readable by mcap_ros2 and rosbag2).

Schemas are ``ros2msg`` text: the type's ``.msg`` file followed by each nested type's definition,
each introduced by a line of 80 ``=`` and ``MSG: pkg/Type`` (rosbag2's convention;
mcap-ros2-support does not generate it). The ``.msg`` files come from the installed ROS packages
(the ament prefixes, which include the Python prefix where the PyPI wheels install them). Chunks
are zstd-compressed; ``close()`` writes the summary, so a finalised file is complete.
"""

from __future__ import annotations

import os
import re
import sys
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


class McapLog:
    """An MCAP file of raw CDR messages; one channel per topic."""

    def __init__(self, path: str | os.PathLike, metadata: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="tail_buffet_ros")
        if metadata:
            self._writer.add_metadata("tail_buffet_ros", metadata)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.start_ns: int | None = None  # log times of the first and the last message
        self.end_ns: int | None = None
        self.closed = False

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
        """Append one serialized message of a registered topic."""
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
        if self.start_ns is None:
            self.start_ns = log_time_ns
        self.end_ns = log_time_ns

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if self.closed:
            return
        self._writer.finish()
        self._file.close()
        self.closed = True
