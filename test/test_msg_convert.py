"""Message conversion and validation (no DDS traffic: messages are built and read in process)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from tail_buffet_ros.nodes import ros_env
from tail_buffet_ros.nodes.msg_convert import (
    MessageRejected,
    read_sensors,
    read_voltages,
    sensors_message,
    stamp_of,
    voltages_message,
)

SENSORS = ["s1", "s2", "s3", "s4"]
PATCHES = [f"P{i}" for i in range(1, 10)]


def test_environment_keeps_discovery_on_loopback_unless_set():
    env = ros_env.prepare_environment({})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert (
        ros_env.prepare_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})[
            "ROS_AUTOMATIC_DISCOVERY_RANGE"
        ]
        == "SUBNET"
    )
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]  # set by importing msg_convert


def test_round_trips_and_stamps():
    msg = sensors_message(SENSORS, np.array([0.1, -0.2, 0.3, 0.0]), 12.345678901)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345678901)
    np.testing.assert_array_equal(read_sensors(msg, SENSORS), [0.1, -0.2, 0.3, 0.0])
    cmd = voltages_message(PATCHES, np.linspace(-600, 600, 9), *stamp_of(0.001))
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (0, 1_000_000)
    np.testing.assert_array_equal(read_voltages(cmd, PATCHES), np.linspace(-600, 600, 9))


@pytest.mark.parametrize(
    "values, names, match",
    [
        ([0.1, 0.2, 0.3], SENSORS, "velocity has 3 values; expected 4"),
        ([0.1, np.nan, 0.3, 0.4], SENSORS, "NaN or infinite"),
        ([0.1, np.inf, 0.3, 0.4], SENSORS, "NaN or infinite"),
        ([0.1, 1e6, 0.3, 0.4], SENSORS, r"beyond the plausible range \+-100 m/s"),
        ([0.1, 0.2, 0.3, 0.4], ["s1", "s2", "s4", "s3"], "channels"),
    ],
)
def test_malformed_sensor_samples_are_rejected(values, names, match):
    msg = sensors_message(names, np.array(values), 0.0)
    with pytest.raises(MessageRejected, match=match):
        read_sensors(msg, SENSORS)


def test_absurd_voltages_are_rejected():
    with pytest.raises(MessageRejected, match=r"\+-10000 V"):
        read_voltages(voltages_message(PATCHES, np.full(9, 2e4), 0, 0), PATCHES)
