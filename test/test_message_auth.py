"""Signed samples and commands (``nodes.message_auth``) on real CDR bytes of the suite's messages:
what the plant and the controller accept, and every forgery an intruder on the domain can make
without the key (other values, another stamp, a sample passed off as a command, another run's
session, another key, a plain message)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from tail_buffet_ros.nodes import message_auth as ma
from tail_buffet_ros.nodes.msg_convert import sensors_message, voltages_message
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

PATCHES = [f"P{i}" for i in range(1, 10)]
KEY = bytes(range(32))


def _signed_command(auth: ma.MessageAuth, session: str, volts: float, sec: int = 3) -> bytes:
    msg = voltages_message(PATCHES, np.full(9, volts), sec, 5_000_000)
    msg.header.frame_id = ma.tag_placeholder(session)
    return auth.sign(ma.COMMAND, serialize_message(msg))


def test_a_signed_command_verifies_and_decodes_to_the_same_values():
    auth, session = ma.MessageAuth(KEY), ma.new_session()
    data = _signed_command(auth, session, 123.5)
    assert auth.verify(ma.COMMAND, data) == session
    msg = deserialize_message(data, JointState)
    assert list(msg.effort) == [123.5] * 9 and msg.header.stamp.sec == 3
    assert msg.header.frame_id.startswith(session + ":") and len(msg.header.frame_id) == ma.TAG


def _replace(data: bytes, old: bytes, new: bytes) -> bytes:
    assert data.count(old) == 1
    return data.replace(old, new)


def test_every_forgery_without_the_key_is_refused():
    auth, session = ma.MessageAuth(KEY), ma.new_session()
    good = _signed_command(auth, session, 100.0)
    value = np.float64(100.0).tobytes()
    forged = {
        "other voltage": _replace(good, value * 9, np.float64(555.0).tobytes() * 9),
        "other stamp": good[:4] + (4).to_bytes(4, "little") + good[8:],
        "mac of another key": _signed_command(ma.MessageAuth(os.urandom(32)), session, 100.0),
        "plain message": serialize_message(voltages_message(PATCHES, np.zeros(9), 3, 0)),
        "truncated": good[:40],
    }
    accepted = []
    for name, data in forged.items():
        try:
            auth.verify(ma.COMMAND, data)
            accepted.append(name)
        except ma.AuthError:
            pass
    assert accepted == []
    with pytest.raises(ma.AuthError):  # a genuine sample is no command
        sample = sensors_message(["s1", "s2"], np.zeros(2), 0.5)
        sample.header.frame_id = ma.tag_placeholder(session)
        auth.verify(ma.COMMAND, auth.sign(ma.SAMPLE, serialize_message(sample)))


def test_the_session_tells_runs_apart():
    auth = ma.MessageAuth(KEY)
    a, b = ma.new_session(), ma.new_session()
    assert a != b and len(a) == ma.SESSION_CHARS
    assert auth.verify(ma.COMMAND, _signed_command(auth, b, 1.0)) == b


def test_key_files(tmp_path):
    path = ma.write_key(tmp_path / "k")
    assert (path.stat().st_mode & 0o777) == 0o600 and len(ma.read_key(path)) == 32
    with pytest.raises(FileExistsError):  # never overwrites a key
        ma.write_key(path)
    os.chmod(path, 0o644)
    with pytest.raises(ValueError, match="chmod 600"):
        ma.read_key(path)
    short = tmp_path / "short"
    short.write_bytes(b"x" * 8)
    os.chmod(short, 0o600)
    with pytest.raises(ValueError, match="at least 16"):
        ma.read_key(short)
    with pytest.raises(ValueError, match="regular file"):
        ma.read_key(tmp_path)
    with pytest.raises(ValueError):
        ma.read_key(tmp_path / "missing")


def test_another_runs_command_is_refused_by_its_session():
    auth = ma.MessageAuth(KEY)
    mine, theirs = ma.new_session(), ma.new_session()
    data = _signed_command(auth, theirs, 1.0)
    with pytest.raises(ma.AuthError, match="session"):
        auth.verify(ma.COMMAND, data, session=mine)
    assert auth.verify(ma.COMMAND, data, session=theirs) == theirs
