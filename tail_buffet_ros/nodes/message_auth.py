"""Who may command: sensor samples and voltage commands signed with a shared key (HMAC-SHA256).

DDS-Security (SROS2) would be the ROS way, but the PyPI Fast DDS is built without its plugins
(see docs/realtime-and-faults.md), and rclpy 7.1.6 hands a subscriber no publisher identity
(its message info has timestamps and sequence numbers only), so on an open domain any process
can publish commands.
Hand-written here therefore: the plant and the controller share a secret key file; every sample
and command carries ``header.frame_id = "<session>:<mac>"``, where the session is 16 hex digits
drawn by the plant at start and echoed by the controller (a command recorded in an earlier run
is refused), and the mac is the first 128 bits of HMAC-SHA256 over the whole CDR message with
the mac digits zeroed, prefixed by the message kind (a sample cannot pass as a command). The
check runs on the raw bytes before deserialising (22 us per JointState here), so a flood of
forged messages costs a few microseconds each. Messages are published as the exact bytes that
were signed.
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import struct
from pathlib import Path

SESSION_CHARS = 16
MAC_CHARS = 32
TAG = SESSION_CHARS + 1 + MAC_CHARS  # "<session>:<mac>"
PLACEHOLDER_MAC = "0" * MAC_CHARS
#: Byte offsets in a CDR (little-endian) std_msgs/Header-first message: 4 bytes encapsulation,
#: stamp (sec, nanosec), then the frame_id length (with its NUL) and characters.
_LENGTH_AT, _TAG_AT = 12, 16
_MAC_AT = _TAG_AT + SESSION_CHARS + 1
MIN_KEY_BYTES = 16

SAMPLE, COMMAND = b"sample", b"command"


class AuthError(ValueError):
    """A message is not signed with the shared key (or not for this session)."""


def new_session() -> str:
    """A plant session id (random, 64 bits)."""
    return secrets.token_hex(SESSION_CHARS // 2)


def write_key(path: str | os.PathLike) -> Path:
    """A new random key file readable by its owner only."""
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(secrets.token_bytes(32))
    return path


def read_key(path: str | os.PathLike) -> bytes:
    """The key in ``path``; ValueError (with the reason) for a file others can read, a short
    key or an unreadable file."""
    path = Path(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            raise ValueError("not a regular file")
        if info.st_mode & 0o077:
            raise ValueError(
                f"readable or writable by group or others (mode {stat.S_IMODE(info.st_mode):o}; "
                "chmod 600)"
            )
        key = path.read_bytes()[:4096]
    except OSError as err:
        raise ValueError(err.strerror or str(err)) from err
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"{len(key)} bytes; allowed: at least {MIN_KEY_BYTES}")
    return key


def tag_placeholder(session: str) -> str:
    """The frame_id to serialise before :meth:`MessageAuth.sign` fills in the mac."""
    return f"{session}:{PLACEHOLDER_MAC}"


class MessageAuth:
    """Signs and checks serialised messages with one key."""

    def __init__(self, key: bytes) -> None:
        self._key = key

    def _mac(self, kind: bytes, data: bytes) -> bytes:
        return hmac.digest(self._key, kind + data, "sha256")[: MAC_CHARS // 2].hex().encode()

    def sign(self, kind: bytes, data: bytes) -> bytes:
        """The serialised message ``data`` (frame_id = :func:`tag_placeholder`) with its mac."""
        out = bytearray(data)
        mac = self._mac(kind, data)
        out[_MAC_AT : _MAC_AT + MAC_CHARS] = mac
        return bytes(out)

    def verify(self, kind: bytes, data: bytes, session: str | None = None) -> str:
        """The session of a correctly signed message (of ``session`` if given: checked first,
        before the mac, so a flood of other messages is refused at the cost of a compare);
        AuthError otherwise."""
        if len(data) < _MAC_AT + MAC_CHARS + 1:
            raise AuthError("unsigned message (too short for a tag)")
        if session is not None and data[_TAG_AT : _TAG_AT + SESSION_CHARS] != session.encode():
            raise AuthError("not signed for this run's session")
        (length,) = struct.unpack_from("<I", data, _LENGTH_AT)
        if length != TAG + 1 or data[_MAC_AT - 1] != ord(":"):
            raise AuthError("unsigned message (no session:mac frame_id)")
        mac = bytes(data[_MAC_AT : _MAC_AT + MAC_CHARS])
        blank = bytearray(data)
        blank[_MAC_AT : _MAC_AT + MAC_CHARS] = PLACEHOLDER_MAC.encode()
        if not hmac.compare_digest(mac, self._mac(kind, bytes(blank))):
            raise AuthError("bad signature (not signed with this suite's key)")
        return bytes(data[_TAG_AT : _TAG_AT + SESSION_CHARS]).decode("ascii", "replace")
