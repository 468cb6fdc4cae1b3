"""Conversions between arrays and the suite's messages, with validation of everything received.

Sensor samples and voltage commands travel as ``sensor_msgs/JointState``: named channels (the
config's sensor and patch names), the sensor z-velocities in ``velocity`` (m/s), the voltages in
``effort`` (V), and the stamp of the plant sample they belong to. The monitor is a JointState
too: channel ``<monitor>.z`` (displacement, m) then ``<patch>.V`` (applied voltages, V) in
``position``. A received message that does not
match (names, lengths, NaN or infinite values, magnitudes beyond the plausible range) raises
:class:`MessageRejected` with the reason; nodes count and skip it, they never crash on it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

#: Largest plausible sensor velocity (m/s) and voltage command (V) of a received message.
MAX_VELOCITY = 100.0
MAX_VOLTAGE = 1.0e4


class MessageRejected(ValueError):
    """A received message is malformed; the text says why."""


def _stamp(msg: JointState, sec: int, nanosec: int) -> JointState:
    msg.header.stamp.sec = int(sec)
    msg.header.stamp.nanosec = int(nanosec)
    return msg


def stamp_of(time_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a time in seconds (rounded to the nanosecond)."""
    total = int(round(time_s * 1e9))
    return total // 1_000_000_000, total % 1_000_000_000


def sample_index(sec: int, nanosec: int, dt: float) -> int:
    """The plant sample k of a stamp t_k = k dt."""
    return int(round((sec + nanosec * 1e-9) / dt))


def sensors_message(names: Sequence[str], velocities: np.ndarray, time_s: float) -> JointState:
    """The sensor sample of plant time ``time_s``."""
    msg = JointState(name=list(names), velocity=[float(v) for v in velocities])
    return _stamp(msg, *stamp_of(time_s))


def voltages_message(
    names: Sequence[str], voltages: np.ndarray, sec: int, nanosec: int
) -> JointState:
    """The voltage command answering the sensor sample stamped (sec, nanosec)."""
    msg = JointState(name=list(names), effort=[float(v) for v in voltages])
    return _stamp(msg, sec, nanosec)


def monitor_names(monitor: str, patches: Sequence[str]) -> list[str]:
    """Channels of the monitor message."""
    return [f"{monitor}.z"] + [f"{p}.V" for p in patches]


def monitor_message(
    names: Sequence[str], z: float, applied: np.ndarray, time_s: float
) -> JointState:
    """Displacement at the monitor point and the voltages applied over the sample."""
    msg = JointState(name=list(names), position=[float(z)] + [float(v) for v in applied])
    return _stamp(msg, *stamp_of(time_s))


def clock_message(time_s: float) -> Clock:
    """``/clock`` at plant time ``time_s``."""
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = stamp_of(time_s)
    return msg


def _shown(values: Sequence) -> str:
    """A received list for an error message, cut short (it is republished in diagnostics)."""
    items = list(values)
    text = repr(items[:12])
    return text if len(items) <= 12 else f"{text[:-1]}, ... ({len(items)} in all)]"


def _values(
    msg: JointState, field: str, names: Sequence[str], limit: float, unit: str
) -> np.ndarray:
    got = list(msg.name)
    if got != list(names):
        raise MessageRejected(f"channels {_shown(got)}; expected {list(names)}")
    values = np.asarray(getattr(msg, field), dtype=float)
    if values.shape != (len(names),):
        raise MessageRejected(f"{field} has {values.size} values; expected {len(names)}")
    if not np.all(np.isfinite(values)):
        raise MessageRejected(f"{field} has NaN or infinite values: {_shown(values.tolist())}")
    if np.any(np.abs(values) > limit):
        raise MessageRejected(
            f"{field} beyond the plausible range +-{limit:g} {unit}: {_shown(values.tolist())}"
        )
    return values


def read_sensors(msg: JointState, names: Sequence[str]) -> np.ndarray:
    """Validated sensor velocities (m/s) of a received sample."""
    return _values(msg, "velocity", names, MAX_VELOCITY, "m/s")


def read_voltages(msg: JointState, names: Sequence[str]) -> np.ndarray:
    """Validated voltages (V) of a received command."""
    return _values(msg, "effort", names, MAX_VOLTAGE, "V")
