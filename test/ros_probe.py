"""A test probe on the suite's domain: inject messages, then report the nodes' diagnostics.

    python ros_probe.py TOPIC [KIND ...] --wait-for NODE [NODE ...] [--listen S] [--echo TOPIC]

Publishes one JointState per KIND on TOPIC (``short``, ``nan``, ``inf``, ``huge``, ``names``:
malformed content; ``future``, ``negative``: valid content with an absurd stamp) once a
subscriber is there, listens to
/diagnostics for S seconds, and prints the last status of every node as JSON
({node: {"level": int, "message": str, "values": {key: value}}}, and with ``--echo TOPIC``
"echo": the last JointState received there).
"""

from __future__ import annotations

import argparse
import json
import math
import time

from tail_buffet_ros.nodes import runtime  # sets up the environment before rclpy
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

SENSORS = ["s1", "s2", "s3", "s4"]
PATCHES = [f"P{i}" for i in range(1, 10)]


def message(topic: str, kind: str) -> JointState:
    names = SENSORS if topic.endswith("sensors") else PATCHES
    field = "velocity" if topic.endswith("sensors") else "effort"
    values = {
        "short": [0.0] * (len(names) - 1),
        "nan": [math.nan] + [0.0] * (len(names) - 1),
        "inf": [math.inf] + [0.0] * (len(names) - 1),
        "huge": [1e9] + [0.0] * (len(names) - 1),
        "names": [0.0] * len(names),
        "future": [0.0] * len(names),
        "negative": [0.0] * len(names),
    }[kind]
    msg = JointState(name=list(reversed(names)) if kind == "names" else names)
    setattr(msg, field, values)
    msg.header.stamp.sec = {"future": 2**31 - 1, "negative": -5}.get(kind, 0)
    return msg


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("topic")
    parser.add_argument("kinds", nargs="*")
    parser.add_argument(
        "--wait-for", nargs="*", default=[], help="nodes whose diagnostics must come first"
    )
    parser.add_argument("--listen", type=float, default=2.5)
    parser.add_argument("--echo", default=None, help="also report the last JointState here")
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("test_probe")
    last: dict[str, dict] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            last[st.name] = {
                "level": int.from_bytes(st.level, "little")
                if isinstance(st.level, bytes)
                else int(st.level),
                "message": st.message,
                "values": values,
            }

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, runtime.STATUS_QOS)
    echo = None
    if args.echo:

        def on_echo(msg: JointState) -> None:
            last["echo"] = {"name": list(msg.name), "effort": list(msg.effort)}

        echo = node.create_subscription(JointState, args.echo, on_echo, runtime.DATA_QOS)
    pub = node.create_publisher(JointState, args.topic, runtime.DATA_QOS)
    executor = runtime.make_executor()
    executor.add_node(node)
    deadline = time.monotonic() + 30
    # Listening starts once every endpoint is matched (a loaded machine took longer than the
    # listening time to match the echoed topic's writer: the probe then reported nothing); the
    # topic's reader only when there is something to send (a probe after the controller's kill
    # waited the whole deadline for one).
    while time.monotonic() < deadline and (
        (args.kinds and pub.get_subscription_count() == 0)
        or (echo is not None and echo.get_publisher_count() == 0)
        or not set(args.wait_for) <= set(last)
    ):
        executor.spin_once(timeout_sec=0.05)
    for kind in args.kinds:
        pub.publish(message(args.topic, kind))
        executor.spin_once(timeout_sec=0.02)
    end = time.monotonic() + args.listen
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    print(json.dumps(last))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
