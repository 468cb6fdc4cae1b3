"""A test manager of the controller node: its lifecycle and its run-time parameters, from
another process on the suite's domain.

    python lifecycle_probe.py sequence NS
    python lifecycle_probe.py switch NS T:NAME [T:NAME ...]
    python lifecycle_probe.py cycle NS SECONDS

``sequence``: every transition through the standard lifecycle services, an ``activate`` before
``configure`` first, with what the command topic did in each state and the answers to refused
parameter changes; prints them as JSON. ``switch``: sets the ``controller`` parameter when the
plant's /clock passes each time T (s), each after the previous switch took effect, until the
last is set; prints the answers. ``cycle``: deactivate, SECONDS later activate; prints whether
each succeeded and the wall times (``time.time_ns``) before each request was sent.
"""

from __future__ import annotations

import json
import sys
import time

from tail_buffet_ros.nodes import runtime  # sets up the environment before rclpy
import rclpy  # noqa: E402
from lifecycle_msgs.msg import Transition, TransitionEvent  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

WAIT_S = 30.0  # longest wait for a service or an answer


class Manager:
    def __init__(self, namespace: str) -> None:
        self.node = rclpy.create_node("lifecycle_probe")
        self.executor = runtime.make_executor()
        self.executor.add_node(self.node)
        base = f"{namespace.rstrip('/')}/controller_node"
        self.change = self.node.create_client(ChangeState, f"{base}/change_state")
        self.get = self.node.create_client(GetState, f"{base}/get_state")
        self.params = self.node.create_client(SetParameters, f"{base}/set_parameters")
        self.commands: list[tuple[float, list[float]]] = []
        self.events: list[list[str]] = []
        self.sim_time = -1.0
        self.node.create_subscription(
            JointState, f"{namespace.rstrip('/')}/voltage_cmd", self._on_command, runtime.DATA_QOS
        )
        self.node.create_subscription(
            TransitionEvent, f"{base}/transition_event", self._on_event, 10
        )
        self.node.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.switched: dict[str, float] = {}  # controller -> plant time it was switched to
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        for client in (self.change, self.get, self.params):
            assert client.wait_for_service(timeout_sec=WAIT_S), client.srv_name

    def _on_command(self, msg: JointState) -> None:
        self.commands.append((time.monotonic(), list(msg.effort)))

    def _on_event(self, msg: TransitionEvent) -> None:
        self.events.append([msg.start_state.label, msg.goal_state.label])

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith("controller_node"):
                values = {kv.key: kv.value for kv in status.values}
                at = values.get("switched_at_s", "None")
                if at != "None" and "controller" in values:
                    self.switched.setdefault(values["controller"], float(at))

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def call(self, client, request):
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=WAIT_S)
        assert future.done(), f"no answer from {client.srv_name}"
        return future.result()

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id))
        return bool(self.call(self.change, request).success)

    def state(self) -> str:
        return self.call(self.get, GetState.Request()).current_state.label

    def set_parameter(self, name: str, value: object) -> dict:
        if isinstance(value, str):
            v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        else:
            v = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=int(value))
        result = self.call(
            self.params, SetParameters.Request(parameters=[Parameter(name=name, value=v)])
        ).results[0]
        return {"successful": bool(result.successful), "reason": result.reason}

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def commands_between(self, t0: float, t1: float) -> list[list[float]]:
        return [v for t, v in self.commands if t0 <= t < t1]


def sequence(m: Manager) -> dict:
    out: dict = {"states": [m.state()]}
    out["activate_unconfigured"] = m.transition(Transition.TRANSITION_ACTIVATE)
    out["states"].append(m.state())
    windows = {}

    def window(name: str, seconds: float = 0.5) -> None:
        t0 = time.monotonic()
        m.spin_for(seconds)
        windows[name] = len(m.commands_between(t0, time.monotonic()))

    out["configure"] = m.transition(Transition.TRANSITION_CONFIGURE)
    out["states"].append(m.state())
    window("inactive")
    out["activate"] = m.transition(Transition.TRANSITION_ACTIVATE)
    out["states"].append(m.state())
    window("active")
    out["unknown_controller"] = m.set_parameter("controller", "lqr")
    out["fixed_parameter"] = m.set_parameter("watchdog_periods", 20)
    t0 = time.monotonic()
    out["deactivate"] = m.transition(Transition.TRANSITION_DEACTIVATE)
    m.spin_for(0.2)  # the last commands in flight
    t1 = time.monotonic()
    stopping = m.commands_between(t0, t1)
    out["last_command_after_deactivate"] = stopping[-1] if stopping else None
    out["states"].append(m.state())
    window("deactivated")
    out["cleanup"] = m.transition(Transition.TRANSITION_CLEANUP)
    out["states"].append(m.state())
    out["shutdown"] = m.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    m.spin_for(0.3)  # the last transition event
    out["windows"] = windows
    out["events"] = m.events
    return out


#: Plant time a switch request waits after the previous switch took effect.
SETTLE_S = 0.5


def switch(m: Manager, plan: list[str]) -> dict:
    """Each request at its plant time, and not before the previous one took effect (its
    diagnostics say so) plus :data:`SETTLE_S`: loading a design beside a lockstep loop took
    3 to 2880 samples here, and a request during the load would overtake it."""
    answers = []
    deadline = time.monotonic() + 120.0
    previous = None
    for item in plan:
        at, name = item.split(":")
        target = float(at)
        if previous is not None:
            while previous not in m.switched:
                assert time.monotonic() < deadline, f"{previous} never took effect"
                m.executor.spin_once(timeout_sec=0.01)
            target = max(target, m.switched[previous] + SETTLE_S)
        while m.sim_time < target:
            assert time.monotonic() < deadline, f"plant time {m.sim_time} never reached {target}"
            m.executor.spin_once(timeout_sec=0.01)
        answers.append({"at_s": m.sim_time, **m.set_parameter("controller", name)})
        previous = name
    return {"answers": answers}


def cycle(m: Manager, seconds: float) -> dict:
    """Deactivate, then activate ``seconds`` later (bounded: at most a minute)."""
    out = {"deactivating_ns": time.time_ns()}
    out["deactivate"] = m.transition(Transition.TRANSITION_DEACTIVATE)
    m.spin_for(min(seconds, 60.0))
    out["activating_ns"] = time.time_ns()
    out["activate"] = m.transition(Transition.TRANSITION_ACTIVATE)
    return out


def main() -> None:
    command, namespace, *rest = sys.argv[1:]
    rclpy.init()
    try:
        m = Manager(namespace)
        if command == "sequence":
            out = sequence(m)
        elif command == "cycle":
            out = cycle(m, float(rest[0]))
        else:
            out = switch(m, rest)
        print(json.dumps(out))
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
