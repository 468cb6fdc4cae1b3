"""Plain rclpy peers of the ROS benchmarks, one role per process (the baselines and the load).

Run by ``loop_latency.py`` and ``recorder_throughput.py`` with the environment of
``harness.ros_env`` (loopback discovery, a random domain). Every role uses the
``SingleThreadedExecutor`` and the nodes' data QoS (reliable, keep last); results are one JSON
line on stdout.

- ``ping --duration S [--rate HZ]``: a stamped JointState on /bench/ping from a timer; the round
  trip of each from its publish to the DDS reception of its echo (as the plant measures it);
- ``echo``: publishes every /bench/ping back on /bench/pong, until SIGINT;
- ``burst --topic T --rate R --duration S``: Float64MultiArray (4 values, the first the index)
  paced at R/s once a subscriber has matched (and 1 s more), then waits for the acks;
- ``count --topic T``: counts Float64MultiArray messages (nothing else), until SIGINT.
"""

from __future__ import annotations

import argparse
import json
import signal
import time

from tail_buffet_ros.nodes.runtime import DATA_QOS  # sets the ROS environment first
from tail_buffet_ros.nodes.loop_health import Durations

import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

MATCH_TIMEOUT_S = 30.0
STOP: list[int] = []


def _spin_until(executor, done, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while not STOP and not done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    return done()


def ping(node: Node, executor, args) -> dict:
    period = 1.0 / args.rate
    n = int(round(args.duration * args.rate))
    sent_ns = [0] * n
    round_trip = Durations()
    state = {"k": 0, "received": 0, "first": 0.0, "last": 0.0, "over_period": 0}
    pub = node.create_publisher(JointState, "/bench/ping", DATA_QOS)

    def on_pong(msg: JointState, info: dict) -> None:
        k = round((msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec) * 1e-9 / period)
        if 0 <= k < n and sent_ns[k]:
            state["received"] += 1
            seconds = 1e-9 * (info["received_timestamp"] - sent_ns[k])
            round_trip.add(seconds)
            state["over_period"] += seconds > period

    node.create_subscription(JointState, "/bench/pong", on_pong, DATA_QOS)
    matched = _spin_until(
        executor,
        lambda: pub.get_subscription_count() >= 1 and node.count_publishers("/bench/pong") >= 1,
        MATCH_TIMEOUT_S,
    )
    _spin_until(executor, lambda: False, 1.0)  # the other direction matches too
    msg = JointState(name=["a", "b", "c", "d"], velocity=[0.0] * 4)

    def tick() -> None:
        k = state["k"]
        if k >= n:
            return
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * round(period * 1e9), 10**9)
        pub.publish(msg)
        sent_ns[k] = time.time_ns()  # after publish, as the plant stamps its samples
        state["last"] = time.monotonic()
        if k == 0:
            state["first"] = state["last"]
        state["k"] = k + 1

    timer = node.create_timer(period, tick)
    _spin_until(executor, lambda: state["k"] >= n, args.duration * 2 + 10)
    timer.cancel()
    _spin_until(executor, lambda: state["received"] >= state["k"], 0.5)  # answers in flight
    span = state["last"] - state["first"]
    return {
        "matched": matched,
        "sent": state["k"],
        "received": state["received"],
        "lost": state["k"] - state["received"],
        "rate_hz": (state["k"] - 1) / span if span > 0 else None,
        # The floor of a loop answering within one period: round trips longer than it.
        "over_period_fraction": state["over_period"] / max(state["received"], 1),
        **round_trip.summary("round_trip"),
    }


def echo(node: Node, executor, args) -> dict:
    pub = node.create_publisher(JointState, "/bench/pong", DATA_QOS)
    count = [0]

    def on_ping(msg: JointState) -> None:
        pub.publish(msg)
        count[0] += 1

    node.create_subscription(JointState, "/bench/ping", on_ping, DATA_QOS)
    _spin_until(executor, lambda: False, float("inf"))
    return {"echoed": count[0]}


def burst(node: Node, executor, args) -> dict:
    pub = node.create_publisher(Float64MultiArray, args.topic, DATA_QOS)
    matched = _spin_until(executor, lambda: pub.get_subscription_count() >= 1, MATCH_TIMEOUT_S)
    time.sleep(1.0)  # the subscriber side finishes matching
    n = int(round(args.duration * args.rate))
    msg = Float64MultiArray(data=[0.0, 1.0, 2.0, 3.0])
    i, t0 = 0, time.monotonic()
    while i < n and not STOP:
        due = min(n, int((time.monotonic() - t0) * args.rate) + 1)
        while i < due:
            msg.data[0] = float(i)
            pub.publish(msg)
            i += 1
        time.sleep(max(t0 + i / args.rate - time.monotonic(), 0.0))
    seconds = time.monotonic() - t0
    acked = pub.wait_for_all_acked(Duration(seconds=10))
    return {
        "matched": matched,
        "sent": i,
        "seconds": seconds,
        "rate_hz": i / seconds,
        "acked": acked,
    }


def count(node: Node, executor, args) -> dict:
    state = {"n": 0, "first": 0, "last": 0}

    def on_message(msg: Float64MultiArray, info: dict) -> None:
        state["n"] += 1
        state["last"] = info["received_timestamp"]
        if state["n"] == 1:
            state["first"] = state["last"]

    node.create_subscription(Float64MultiArray, args.topic, on_message, DATA_QOS)
    _spin_until(executor, lambda: False, float("inf"))
    span = 1e-9 * (state["last"] - state["first"])
    return {"received": state["n"], "rate_hz": (state["n"] - 1) / span if span > 0 else None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("role", choices=("ping", "echo", "burst", "count"))
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--topic", default="/bench/x")
    args = parser.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: STOP.append(signum))
    node = Node(f"bench_{args.role}")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        result = globals()[args.role](node, executor, args)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
