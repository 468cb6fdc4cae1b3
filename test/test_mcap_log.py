"""MCAP recording: schema text, raw CDR messages, read back with mcap_ros2 (no DDS traffic)."""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.exceptions import DataFileError
from tail_buffet_ros.io.mcap_log import McapLog, message_definition
from tail_buffet_ros.nodes.msg_convert import read_sensors, sensors_message


def test_definition_of_jointstate_contains_its_nested_types():
    text = message_definition("sensor_msgs/msg/JointState")
    assert text.startswith("# This is a message that holds data")
    assert "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "=" * 80 + "\nMSG: builtin_interfaces/Time\n" in text
    assert text.index("MSG: std_msgs/Header") < text.index("MSG: builtin_interfaces/Time")
    with pytest.raises(DataFileError, match="not found"):
        message_definition("sensor_msgs/msg/NoSuchType")


def test_written_file_reads_back_with_mcap_ros2(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import serialize_message

    names = ["s1", "s2", "s3", "s4"]
    path = tmp_path / "run.mcap"
    log = McapLog(path, metadata={"config_hash": "abc"})
    log.add_channel("/tail/sensors", "sensor_msgs/msg/JointState")
    for k in range(50):
        msg = sensors_message(names, np.full(4, 0.01 * k), 1e-3 * k)
        log.write("/tail/sensors", serialize_message(msg), log_time_ns=k * 1_000_000)
    log.close()
    log.close()  # idempotent
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == 50
        decoded = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/tail/sensors"])]
    assert len(decoded) == 50
    np.testing.assert_allclose(read_sensors(decoded[7], names), 0.07)  # the nodes' own reader
    assert decoded[7].header.stamp.nanosec == 7_000_000
    assert log.counts == {"/tail/sensors": 50}
