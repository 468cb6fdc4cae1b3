"""A hostile process on the suite's domain, for the fault tests (bounded in count and time).

    python ros_attack.py forge-stamps OFFSET_S [OFFSET_S ...]   samples stamped relative to the
                                                               newest plant sample
    python ros_attack.py rogue-commands SECONDS VOLTS           answer every plant sample with a
                                                               forged command (unsigned)
    python ros_attack.py flood SECONDS                          forged commands as fast as
                                                               possible; sensor samples counted
    python ros_attack.py switch true|false [--name NODE]        call /tail/control_enable
    python ros_attack.py idle-client SECONDS [--name NODE]      hold a client of it, never call

Each prints one JSON object: what it did, and the last diagnostics of every node it heard
({node: {"level", "message", "values"}}) under "diagnostics", and the largest applied voltage
the plant's monitor reported while it listened (``max_applied_V``) and how many samples applied
the forged voltages (``forged_applied``).
"""

from __future__ import annotations

import argparse
import json
import time

from tail_buffet_ros.nodes import runtime  # sets up the environment before rclpy
import rclpy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

SENSORS = ["s1", "s2", "s3", "s4"]
PATCHES = [f"P{i}" for i in range(1, 10)]
MAX_MESSAGES = 1_500_000  # the flood's bound, whatever its rate (176,000 msg/s seen)


class Attacker:
    def __init__(self, name: str) -> None:
        self.node = rclpy.create_node(name)
        self.diagnostics: dict[str, dict] = {}
        self.newest: JointState | None = None
        self.newest_sent_ns = 0  # its source timestamp: when the plant published it
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diag, runtime.STATUS_QOS
        )
        self.sub = self.node.create_subscription(
            JointState, "/tail/sensors", self._on_sample, runtime.DATA_QOS
        )
        self.max_applied = 0.0  # largest |V| the plant reports applied (/tail/monitor)
        self.forged_volts: float | None = None
        self.forged_applied = 0  # monitor samples whose applied voltages are the forged ones
        self.sub_monitor = self.node.create_subscription(
            JointState, "/tail/monitor", self._on_monitor, runtime.DATA_QOS
        )
        self.executor = runtime.make_executor()
        self.executor.add_node(self.node)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            level = st.level
            self.diagnostics[st.name] = {
                "level": int.from_bytes(level, "little") if isinstance(level, bytes) else level,
                "message": st.message,
                "values": {kv.key: kv.value for kv in st.values},
            }

    def _on_monitor(self, msg: JointState) -> None:
        applied = list(msg.position[1:])
        self.max_applied = max([self.max_applied] + [abs(v) for v in applied])
        self.forged_applied += int(all(v == self.forged_volts for v in applied))

    def _on_sample(self, msg: JointState, info: dict) -> None:
        self.newest, self.newest_sent_ns = msg, info["source_timestamp"]

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def await_diagnostics(self, timeout_s: float = 15.0) -> None:
        """Until a status of every node publishing /diagnostics on this domain has come in
        (bounded): discovery between two processes here takes up to 3 s in about half of
        the starts (Fast DDS's participant announcements), and a report that heard only the
        plant's was once all a test got."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            nodes = {i.node_name for i in self.node.get_publishers_info_by_topic("/diagnostics")}
            if nodes and nodes <= set(self.diagnostics):
                return
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_samples(self, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while self.newest is None and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
        if self.newest is None:
            raise SystemExit("no plant samples on this domain")


def _stamped(names: list[str], field: str, value: float, sec: int, nanosec: int) -> JointState:
    msg = JointState(name=names)
    setattr(msg, field, [value] * len(names))
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


def _stamp_s(msg: JointState) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def forge_stamps(a: Attacker, offsets: list[float]) -> dict:
    a.wait_for_samples()
    pub = a.node.create_publisher(JointState, "/tail/sensors", runtime.DATA_QOS)
    end = time.monotonic() + 30.0  # matched, and the plant past the oldest forged stamp
    while _stamp_s(a.newest) < 1.5 - min(offsets, default=0.0) and time.monotonic() < end:
        a.spin(0.1)
    s = a.newest.header.stamp
    newest_ns = s.sec * 10**9 + s.nanosec
    sent = []
    for offset in offsets:
        key = max(newest_ns + int(round(offset * 1e9)), 0)
        pub.publish(_stamped(SENSORS, "velocity", 0.0, *divmod(key, 10**9)))
        sent.append(key)
    a.spin(3.0)
    return {"sent_stamps_ns": sent}


def rogue_commands(a: Attacker, seconds: float, volts: float) -> dict:
    a.wait_for_samples()
    pub = a.node.create_publisher(JointState, "/tail/voltage_cmd", runtime.DATA_QOS)
    a.forged_volts = volts
    sent, answered = 0, None
    end = time.monotonic() + seconds
    while time.monotonic() < end and sent < MAX_MESSAGES:
        a.executor.spin_once(timeout_sec=0.005)
        if a.newest is not answered:  # answer each sample as a controller would
            answered = a.newest
            s = answered.header.stamp
            pub.publish(_stamped(PATCHES, "effort", volts, s.sec, s.nanosec))
            sent += 1
    a.spin(2.5)
    return {"sent": sent}


def flood(a: Attacker, seconds: float) -> dict:
    a.wait_for_samples()
    pub = a.node.create_publisher(JointState, "/tail/voltage_cmd", runtime.DATA_QOS)
    a.spin(0.5)
    first, first_sent_ns = _stamp_s(a.newest), a.newest_sent_ns
    start, sent = time.monotonic(), 0
    a.forged_volts = 555.0
    while time.monotonic() - start < seconds and sent < MAX_MESSAGES:
        s = a.newest.header.stamp
        # Serialised once per burst: rclpy then publishes bytes without converting the message
        # (about 3x the rate of publishing the message object here), so the flood is not
        # limited by this process's Python.
        data = serialize_message(_stamped(PATCHES, "effort", a.forged_volts, s.sec, s.nanosec))
        for _ in range(50):
            pub.publish(data)
        sent += 50
        runtime.drain(a.sub)  # the plant's samples and what it applied during the flood
        runtime.drain(a.sub_monitor)
    elapsed = time.monotonic() - start
    # Plant time over the wall time between the plant's publications of the first and the
    # newest sample seen: a plant that fell behind (slipped) or stopped shows here, whatever
    # this process could take and however late it read them.
    plant_s = _stamp_s(a.newest) - first
    wall_s = (a.newest_sent_ns - first_sent_ns) * 1e-9
    a.spin(2.5)
    return {"sent": sent, "seconds": elapsed, "plant_seconds": plant_s, "plant_wall_s": wall_s}


def switch(a: Attacker, data: bool) -> dict:
    client = a.node.create_client(SetBool, "/tail/control_enable")
    if not client.wait_for_service(timeout_sec=30.0):
        raise SystemExit("no control switch on this domain")
    a.spin(1.0)  # the controller sees this client in the graph
    future = client.call_async(SetBool.Request(data=data))
    a.executor.spin_until_future_complete(future, timeout_sec=10.0)
    result = future.result()
    a.spin(1.5)
    return {"success": bool(result.success), "message": result.message}


def idle_client(a: Attacker, seconds: float) -> dict:
    """A bystander: a client of the control switch that never calls it (bounded)."""
    client = a.node.create_client(SetBool, "/tail/control_enable")
    print("holding a client", flush=True)  # for the test: it is in the graph from now
    a.spin(min(seconds, 120.0))
    return {"service_seen": client.service_is_ready()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument(
        "action",
        choices=("forge-stamps", "rogue-commands", "flood", "switch", "idle-client"),
    )
    parser.add_argument("args", nargs="*")
    parser.add_argument("--name", default="intruder")
    args = parser.parse_args()
    rclpy.init()
    a = Attacker(args.name)
    if args.action == "forge-stamps":
        out = forge_stamps(a, [float(x) for x in args.args])
    elif args.action == "rogue-commands":
        out = rogue_commands(a, float(args.args[0]), float(args.args[1]))
    elif args.action == "flood":
        out = flood(a, float(args.args[0]))
    elif args.action == "idle-client":
        out = idle_client(a, float(args.args[0]))
    else:
        out = switch(a, args.args[0] == "true")
    a.await_diagnostics()
    out["diagnostics"] = a.diagnostics
    out["max_applied_V"] = a.max_applied
    out["forged_applied"] = a.forged_applied
    print(json.dumps(out))
    a.node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
