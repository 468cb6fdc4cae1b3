"""The live view: ``foxglove_node`` serving a running loop over the Foxglove WebSocket protocol,
read by a WebSocket client here (``websockets``) that decodes the CDR it forwards with an
independent decoder (``rosbags``); the packaged layout matches the suite."""

from __future__ import annotations

import asyncio
import json
import re
import struct
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import ros_env, start_node, stop, wait_for_log

from tail_buffet_ros.analysis.foxglove_layout import layout_json
from tail_buffet_ros.config.tail import load_config

#: The SDK's name of the Foxglove WebSocket protocol, and the older bridges' name of it.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
LAYOUT = Path(__file__).resolve().parents[1] / "config" / "foxglove_layout.json"


def test_packaged_layout_is_the_default_tails():
    assert LAYOUT.read_text() == layout_json(load_config(None))


def _layout_topics(text: str) -> set[str]:
    return {v.split(".", 1)[0] for v in re.findall(r'"value": "([^"]+)"', text)}


async def _watch(url: str, wanted: int, timeout_s: float) -> dict:
    """Connect, read the server info and the channels, subscribe to the sensors and the latency
    channel; the first ``wanted`` sensor messages and the first latency message with the
    plant's round trip."""
    import websockets

    out: dict = {"sensors": [], "latency": None}
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS) as ws:
        out["subprotocol"] = ws.subprotocol
        out["info"] = json.loads(await ws.recv())
        channels: dict[str, dict] = {}
        deadline = time.monotonic() + timeout_s
        while "/tail/sensors" not in channels or "/tail/loop_latency" not in channels:
            assert time.monotonic() < deadline, f"advertised: {sorted(channels)}"
            message = json.loads(await asyncio.wait_for(ws.recv(), timeout_s))
            if message["op"] == "advertise":
                channels.update({c["topic"]: c for c in message["channels"]})
        out["channels"] = channels
        ids = {1: "sensors", 2: "latency"}
        subscriptions = [
            {"id": 1, "channelId": channels["/tail/sensors"]["id"]},
            {"id": 2, "channelId": channels["/tail/loop_latency"]["id"]},
        ]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        while len(out["sensors"]) < wanted or out["latency"] is None:
            assert time.monotonic() < deadline, (len(out["sensors"]), out["latency"])
            frame = await asyncio.wait_for(ws.recv(), timeout_s)
            if isinstance(frame, str):  # status, advertise of a late channel
                continue
            assert frame[0] == 0x01  # message data: opcode, subscription, log time, payload
            sub, _log_time = struct.unpack_from("<IQ", frame, 1)
            payload = frame[13:]
            if ids[sub] == "sensors":
                out["sensors"].append(payload)
            else:  # fields as the plant's and the controller's diagnostics come in
                latency = json.loads(payload)
                if "round_trip_p50_ms" in latency:
                    out["latency"] = latency
    return out


@pytest.mark.slow
def test_live_view_serves_the_running_loop(tmp_path):
    """A realtime plant and controller with the live view beside them: the server info, every
    topic of the suite advertised as ROS 2 CDR with its ros2msg schema, at least 100 sensor
    messages decoded (names, finite velocities, increasing plant stamps), the latency channel
    with the plant's measured round trip; the layout's topics are all served."""
    from rosbags.typesys import Stores, get_typestore

    cfg = load_config(None)
    env = ros_env()
    logs = {n: tmp_path / f"{n}.log" for n in ("plant", "controller", "foxglove")}
    procs = [
        start_node("controller_node", {"enabled": True}, env, logs["controller"]),
        start_node("foxglove_node", {"port": 0}, env, logs["foxglove"]),
        start_node("plant_node", {"mode": "realtime", "duration_s": 30.0}, env, logs["plant"]),
    ]
    try:
        wait_for_log(logs["foxglove"], "live view on ws://", procs[1], timeout_s=60)
        url = re.search(r"live view on (ws://\S+)", logs["foxglove"].read_text()).group(1)
        assert url.startswith("ws://127.0.0.1:")  # loopback only by default
        seen = asyncio.run(_watch(url, 100, timeout_s=60))
    finally:
        for proc in procs:
            stop(proc)
    assert seen["subprotocol"] == "foxglove.sdk.v1"
    assert seen["info"]["op"] == "serverInfo" and seen["info"]["name"] == "tail_buffet_ros"
    channels = seen["channels"]
    for topic, kind in {
        "/tail/sensors": "sensor_msgs/msg/JointState",
        "/tail/voltage_cmd": "sensor_msgs/msg/JointState",
        "/tail/monitor": "sensor_msgs/msg/JointState",
        "/clock": "rosgraph_msgs/msg/Clock",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    }.items():
        c = channels[topic]
        assert (c["encoding"], c["schemaName"], c["schemaEncoding"]) == ("cdr", kind, "ros2msg")
        assert "MSG: std_msgs/Header" in c["schema"] or kind == "rosgraph_msgs/msg/Clock"
    store = get_typestore(Stores.ROS2_JAZZY)
    msgs = [store.deserialize_cdr(p, "sensor_msgs/msg/JointState") for p in seen["sensors"]]
    assert all(list(m.name) == [s.name for s in cfg.sensors] for m in msgs)
    velocities = np.array([m.velocity for m in msgs])
    assert velocities.shape == (len(msgs), len(cfg.sensors)) and np.all(np.isfinite(velocities))
    assert np.any(velocities != 0)
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])
    assert np.all(np.diff(stamps) > 0)  # plant time, in order (best effort may skip some)
    latency = seen["latency"]
    assert 0 < latency["round_trip_p50_ms"] <= latency["round_trip_p99_ms"] < 1000
    assert _layout_topics(LAYOUT.read_text()) <= set(channels)
