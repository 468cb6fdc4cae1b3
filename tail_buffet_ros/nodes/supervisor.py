"""The launch-free orchestration of a SIL run: the three nodes as subprocesses, one supervisor.

Start order: recorder, controller (a managed node started unconfigured: the supervisor, a small
rclpy node in this process, configures and activates it through its lifecycle services, then
waits until its diagnostics report the recorder on its commands), plant (which waits for the
controller's and the recorder's subscriptions, then hands sample 0 over by re-sending it until it
is answered). The supervisor follows ``/clock``, switches control on through the controller's
``SetBool`` service at the open-loop time, and waits for the plant to finish its duration. Then
the recorder is stopped first (SIGINT: it finalises the MCAP), then the controller is
deactivated and shut down (it exits by itself; SIGINT if it does not). A node that
dies early stops the run with its exit code and the end of its log; a recorder that failed to
write (disk full) with its own one-line reason instead (from its log, else from its ERROR on
``/diagnostics``: its log may be on the full disk too).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rosgraph_msgs.msg import Clock as ClockMsg  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from ..exceptions import SilError  # noqa: E402
from .. import interface  # noqa: E402
from . import runtime  # noqa: E402

log = logging.getLogger(__name__)

SUPERVISOR = f"/{interface.SUPERVISOR_NODE}"
STOP_WAIT_S = 20.0


@dataclass
class SilPlan:
    """What one run does."""

    tail_config: Path
    out: Path
    mode: str
    open_loop_s: float
    closed_loop_s: float
    controller: str
    seed: int
    metadata: dict[str, str] = field(default_factory=dict)
    auth_key_file: Path | None = None  # the key the plant and the controller sign with
    sched_priority: int = 0  # SCHED_FIFO of the plant and the controller; 0: normal
    # The other real-time levers of the loop nodes (their LoopParameters).
    lock_memory: bool = False
    freeze_gc: bool = False
    tick_spin_s: float = 0.0  # the plant's
    cpus: dict[str, tuple[int, ...]] = field(default_factory=dict)  # node name -> CPUs
    namespace: str = interface.NAMESPACE  # of the three nodes (the topics and the switch)
    foxglove_port: int | None = None  # the live view's port (foxglove_node); None: none
    tails: tuple[str, ...] = ()  # twin tails: a plant and a controller in /<name> for each

    @property
    def duration_s(self) -> float:
        return self.open_loop_s + self.closed_loop_s

    @property
    def mcap(self) -> Path:
        return self.out / "sil.mcap"

    @property
    def fins(self) -> list[Fin]:
        """The loops of the run: one in ``namespace``, or one per twin tail in /<name>."""
        if not self.tails:
            return [Fin("", self.namespace, 0)]
        return [Fin(name, f"/{name}", i) for i, name in enumerate(self.tails)]


@dataclass(frozen=True)
class Fin:
    """One plant and controller pair: its name ("" for a single tail), namespace and index."""

    name: str
    namespace: str
    index: int

    def key(self, node: str) -> str:
        """The process (and log file) name of ``node`` of this fin: ``left_plant_node``."""
        return f"{self.name}_{node}" if self.name else node

    @property
    def clock_remap(self) -> list[str]:
        """Twin tails: the first fin's plant publishes /clock, the others theirs in their
        namespace (two plant clocks on one topic would interleave)."""
        return [] if self.index == 0 else ["-r", f"/clock:={self.namespace}/clock"]


def node_arguments(plan: SilPlan) -> dict[str, list[str]]:
    """``--ros-args`` of each process (:meth:`Fin.key`: the nodes of each fin)."""
    # The plant and the controller sign their messages with the run's key; only the
    # supervisor may switch control.
    common = ["-p", f"tail_config:={plan.tail_config}"]
    if plan.auth_key_file is not None:
        common += ["-p", f"auth_key_file:={plan.auth_key_file}"]
    common += ["-p", f"sched_priority:={plan.sched_priority}"]
    common += ["-p", f"lock_memory:={str(plan.lock_memory).lower()}"]
    common += ["-p", f"freeze_gc:={str(plan.freeze_gc).lower()}"]

    def cpus(node: str) -> list[str]:
        listed = plan.cpus.get(node, ())
        return ["-p", f"cpu_affinity:=[{','.join(map(str, listed))}]"] if listed else []

    # YAML single-quoted (quotes doubled): a bare JSON object would parse as a mapping.
    meta = json.dumps({**plan.metadata, "mode": plan.mode, "seed": str(plan.seed)})
    meta = meta.replace("'", "''")
    fins = plan.fins
    recorder = ["-p", f"output:={plan.mcap}", "-p", f"metadata:='{meta}'"]
    if plan.tails:  # one recorder for every fin, in the root namespace
        topics = [f"{f.namespace}/{t}" for f in fins for t in interface.RECORDED if t[0] != "/"]
        topics += [t for t in interface.RECORDED if t[0] == "/"]
        topics += [f"{f.namespace}/clock" for f in fins[1:]]
        recorder = ["-r", "__ns:=/", *recorder, "-p", f"topics:=[{','.join(topics)}]"]
    else:
        recorder = ["-r", f"__ns:={plan.namespace}", *recorder]
    live = ["-p", f"port:={plan.foxglove_port or 0}"]
    if plan.tails:  # one live view of every fin, in the root namespace
        live += ["-r", "__ns:=/", "-p", f"namespaces:=[{','.join(f.namespace for f in fins)}]"]
    else:
        live += ["-r", f"__ns:={plan.namespace}"]
    out = {interface.FOXGLOVE_NODE: live, interface.RECORDER_NODE: recorder}
    for fin in fins:
        ns = ["-r", f"__ns:={fin.namespace}"]
        out[fin.key(interface.CONTROLLER_NODE)] = (
            ns
            + common
            + cpus(interface.CONTROLLER_NODE)
            + ["-p", f"controller:={plan.controller}", "-p", f"enabled:={plan.open_loop_s == 0}"]
            + ["-p", f"control_callers:=[{SUPERVISOR}]", "-p", "autostart:=false"]
            # Lockstep switches at a sample (deterministic); realtime through the service.
            + (["-p", f"enable_at_s:={plan.open_loop_s}"] if plan.mode == "lockstep" else [])
        )
        out[fin.key(interface.PLANT_NODE)] = (
            ns
            + fin.clock_remap
            + common
            + cpus(interface.PLANT_NODE)
            + ["-p", f"tick_spin_s:={plan.tick_spin_s}", "-p", f"mode:={plan.mode}"]
            + ["-p", f"seed:={plan.seed}", "-p", f"duration_s:={plan.duration_s}"]
            + ["-p", "wait_for_controller:=true", "-p", "wait_for_recorder:=true"]
            # Twin tails: each fin's own noise beside the shared buffet stream (FinNoise).
            + (["-p", f"fin_seed:={plan.seed + 1 + fin.index}"] if plan.tails else [])
        )
    return out


class _Supervisor(Node):
    def __init__(self, fins: list[Fin]) -> None:
        super().__init__(interface.SUPERVISOR_NODE)
        self.sim_time = -1.0
        # Depth 1, best effort, taken by polling: only the latest time matters, and 1 kHz of
        # executor wake-ups would take CPU time from the nodes (two cores).
        latest = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.clock_sub = self.create_subscription(
            ClockMsg, interface.CLOCK.name, self._on_clock, latest
        )
        self.enable = {
            f.name: self.create_client(
                SetBool, interface.resolved(interface.CONTROL_ENABLE, f.namespace)
            )
            for f in fins
        }
        self.lifecycle = {
            f.name: self.create_client(
                ChangeState,
                interface.resolved(f"{interface.CONTROLLER_NODE}/change_state", f.namespace),
            )
            for f in fins
        }
        self.command_subscribers: dict[str, int] = {}  # by the controller's namespace
        self.recorder_error: str | None = None  # the recorder's ERROR status message
        self.diag_sub = self.create_subscription(
            DiagnosticArray, interface.DIAGNOSTICS.name, self._on_diagnostics, runtime.STATUS_QOS
        )

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == interface.CONTROLLER_NODE:
                values = {kv.key: kv.value for kv in st.values}
                self.command_subscribers[st.hardware_id] = int(
                    values.get("command_subscribers", 0)
                )
            elif st.name == interface.RECORDER_NODE and st.level == runtime.ERROR:
                self.recorder_error = st.message

    def _on_clock(self, msg: ClockMsg) -> None:
        self.sim_time = msg.clock.sec + 1e-9 * msg.clock.nanosec


def _start(key: str, args: list[str], logs: Path, env: dict) -> subprocess.Popen:
    """Start the node of process ``key`` (``left_plant_node``: ``plant_node``)."""
    node = next(n for n in interface.NODES if key == n or key.endswith(f"_{n}"))
    cmd = [sys.executable, "-m", f"tail_buffet_ros.nodes.{node}", "--ros-args", *args]
    with open(logs / f"{key}.log", "w") as logfile:  # the child keeps its own descriptor
        return subprocess.Popen(cmd, stdout=logfile, stderr=subprocess.STDOUT, env=env)


def _tail(logs: Path, name: str, lines: int = 15) -> str:
    text = (logs / f"{name}.log").read_text(errors="replace").splitlines()
    return "\n".join(text[-lines:])


RECORDER_ERROR = "recorder_node: error: "


def _failed(sup: _Supervisor, logs: Path, name: str, code: int, ended: str = "exited") -> SilError:
    """The error of a node that ended with ``code``: a recorder's own error line (its write
    failure, one line) when it gave one, else the exit code and the end of the log."""
    if name == interface.RECORDER_NODE:
        try:
            lines = (logs / f"{name}.log").read_text(errors="replace").splitlines()
        except OSError:
            lines = []
        own = [line for line in lines if line.startswith(RECORDER_ERROR)]
        if own:
            return SilError(f"recorder_node: {own[-1][len(RECORDER_ERROR) :]}")
        runtime.drain(sup.diag_sub)  # its ERROR status, published before it exited
        if sup.recorder_error:
            return SilError(f"recorder_node: {sup.recorder_error}")
    try:
        tail = _tail(logs, name)
    except OSError as err:
        tail = f"(log unreadable: {err.strerror})"
    return SilError(f"{name} {ended} with code {code}:\n{tail}")


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def run_sil(plan: SilPlan, wall_limit_s: float) -> dict[str, object]:
    """Run the nodes of the plan; the run's facts (the analysis comes after)."""
    plan.out.mkdir(parents=True, exist_ok=True)
    logs = plan.out / "logs"
    logs.mkdir(exist_ok=True)
    if plan.mcap.exists():
        plan.mcap.unlink()
    env = dict(os.environ)
    procs: dict[str, subprocess.Popen] = {}
    fins = plan.fins
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    sup = _Supervisor(fins)
    executor = runtime.make_executor()  # for the service call only
    executor.add_node(sup)
    start = time.monotonic()
    switched_at = None
    try:
        arguments = node_arguments(plan)
        procs[interface.RECORDER_NODE] = _start(
            interface.RECORDER_NODE, arguments[interface.RECORDER_NODE], logs, env
        )
        if plan.foxglove_port is not None:  # first: it has the longest to discover the others
            procs[interface.FOXGLOVE_NODE] = _start(
                interface.FOXGLOVE_NODE, arguments[interface.FOXGLOVE_NODE], logs, env
            )
        for fin in fins:
            key = fin.key(interface.CONTROLLER_NODE)
            procs[key] = _start(key, arguments[key], logs, env)
        for fin in fins:
            for transition in ("configure", "activate"):
                _transition(sup, executor, fin, transition, procs, logs)
        if plan.foxglove_port is not None:
            _await_live_view(procs[interface.FOXGLOVE_NODE], logs, start + wall_limit_s)
        _await_recorder_on_commands(sup, fins, procs, logs, start + wall_limit_s)
        for fin in fins:
            key = fin.key(interface.PLANT_NODE)
            procs[key] = _start(key, arguments[key], logs, env)
        log.info(
            "sil: %s run%s, %g s open + %g s closed loop, ROS_DOMAIN_ID %s; logs in %s",
            plan.mode,
            f" of the tails {', '.join(f.namespace for f in fins)}" if plan.tails else "",
            plan.open_loop_s,
            plan.closed_loop_s,
            env.get("ROS_DOMAIN_ID", "0"),
            logs,
        )
        switched_at = _follow(plan, sup, executor, procs, logs, start, wall_limit_s)
        for fin in fins:
            key = fin.key(interface.PLANT_NODE)
            if procs[key].returncode != 0:
                raise SilError(
                    f"{key} exited with code {procs[key].returncode}:\n{_tail(logs, key)}"
                )
    finally:
        codes = {}
        if interface.RECORDER_NODE in procs:
            codes[interface.RECORDER_NODE] = _stop(procs[interface.RECORDER_NODE])
        for fin in fins:
            if fin.key(interface.CONTROLLER_NODE) in procs:
                codes[fin.key(interface.CONTROLLER_NODE)] = _stop_controller(
                    sup, executor, fin, procs, logs
                )
        for key in [f.key(interface.PLANT_NODE) for f in fins] + [interface.FOXGLOVE_NODE]:
            if key in procs:
                codes[key] = _stop(procs[key])
        failure = None
        if codes.get(interface.RECORDER_NODE) not in (
            0,
            None,
        ):  # e.g. its file could not be finalised
            failure = _failed(
                sup, logs, interface.RECORDER_NODE, codes[interface.RECORDER_NODE], "ended"
            )
        # Before the context goes: its garbage collection after rclpy's shutdown printed a
        # traceback (InvalidHandle in Executor.__del__) on the way out.
        executor.shutdown()
        sup.destroy_node()
        rclpy.try_shutdown()
    if failure is not None:
        raise failure
    return {
        "mcap": str(plan.mcap),
        "logs": str(logs),
        "wall_time_s": time.monotonic() - start,
        "switch_requested_at_s": switched_at,
        "exit_codes": codes,
    }


def _follow(
    plan: SilPlan, sup: _Supervisor, executor, procs: dict, logs: Path, start: float, limit: float
):
    """Follow the run to the plants' end: fail on a node that ends or on the wall-time limit,
    switch control on at the plan's time (realtime), report progress; the plant time of the
    switch request (None: none made)."""
    switched_at, next_report = None, 0.0
    fins = plan.fins
    plants = [procs[f.key(interface.PLANT_NODE)] for f in fins]
    others = [interface.RECORDER_NODE, *(f.key(interface.CONTROLLER_NODE) for f in fins)]
    while any(p.poll() is None for p in plants):
        time.sleep(0.05)
        runtime.drain(sup.clock_sub)
        for name in others:
            if procs[name].poll() is not None:
                raise _failed(sup, logs, name, procs[name].returncode)
        if time.monotonic() - start > limit:
            raise SilError(f"the run took longer than {limit:g} s of wall time")
        if (
            plan.mode == "realtime"
            and switched_at is None
            and plan.open_loop_s > 0
            and sup.sim_time >= plan.open_loop_s
        ):
            switched_at = min(_switch_on(sup, executor, fin) for fin in fins)
        if sup.sim_time >= next_report:
            log.info("sil: plant time %.1f / %g s", max(sup.sim_time, 0), plan.duration_s)
            next_report += max(plan.duration_s / 10, 1.0)
    return switched_at


def _await_live_view(proc: subprocess.Popen, logs: Path, deadline: float) -> None:
    """Until the live view's server is up (its log names the address, logged here too)."""
    log_path = logs / "foxglove_node.log"
    while True:
        text = log_path.read_text(errors="replace") if log_path.exists() else ""
        found = [line for line in text.splitlines() if "live view on ws://" in line]
        if found:
            url = found[0].split("live view on ", 1)[1].split()[0]
            log.info("sil: live view on %s (Foxglove: open connection, Foxglove WebSocket)", url)
            return
        if proc.poll() is not None:
            raise SilError(f"foxglove_node exited with code {proc.returncode}:\n{text[-2000:]}")
        if time.monotonic() > deadline:
            raise SilError("the live view did not start")
        time.sleep(0.05)


def _await_recorder_on_commands(
    sup: _Supervisor, fins: list[Fin], procs: dict, logs: Path, deadline: float
) -> None:
    """Wait until every controller's command writer has matched the recorder (its diagnostics
    say so): endpoint discovery here sometimes took seconds, and the plant cannot see that
    connection from its side."""
    while any(sup.command_subscribers.get(f.namespace, 0) < 1 for f in fins):
        for name, proc in procs.items():
            if proc.poll() is not None:
                raise _failed(sup, logs, name, proc.returncode)
        if time.monotonic() > deadline:
            raise SilError("the recorder never subscribed to the controller's commands")
        time.sleep(0.05)
        runtime.drain(sup.diag_sub)


#: The lifecycle transitions the supervisor drives, by label.
TRANSITIONS = {
    "configure": Transition.TRANSITION_CONFIGURE,
    "activate": Transition.TRANSITION_ACTIVATE,
    "deactivate": Transition.TRANSITION_DEACTIVATE,
    "shutdown": Transition.TRANSITION_INACTIVE_SHUTDOWN,
}
#: Longest wait for a transition (configure loads the design from the cache).
TRANSITION_WAIT_S = 60.0


def _transition(sup: _Supervisor, executor, fin: Fin, label: str, procs: dict, logs: Path) -> None:
    """Ask ``fin``'s controller for lifecycle transition ``label``; SilError if it is refused,
    it takes too long or the controller ends."""
    key, client = fin.key(interface.CONTROLLER_NODE), sup.lifecycle[fin.name]
    proc = procs[key]
    deadline = time.monotonic() + TRANSITION_WAIT_S
    while not client.wait_for_service(timeout_sec=0.1):
        if proc.poll() is not None:
            raise _failed(sup, logs, key, proc.returncode)
        if time.monotonic() > deadline:
            raise SilError(f"{key} offers no {client.srv_name} service")
    future = client.call_async(ChangeState.Request(transition=Transition(id=TRANSITIONS[label])))
    while not future.done() and time.monotonic() < deadline:
        executor.spin_until_future_complete(future, timeout_sec=0.1)
        if proc.poll() is not None and not future.done():
            raise _failed(sup, logs, key, proc.returncode)
    if not future.done() or not future.result().success:
        raise SilError(f"{key} refused the lifecycle transition {label}:\n{_tail(logs, key)}")
    done = {"configure": "configured", "activate": "active"}.get(label, label)
    log.info("sil: %s %s", key, done)


def _stop_controller(sup: _Supervisor, executor, fin: Fin, procs: dict, logs: Path) -> int:
    """Deactivate (zero voltages) and shut ``fin``'s controller down: it exits by itself;
    SIGINT (then SIGKILL) where it does not."""
    proc = procs[fin.key(interface.CONTROLLER_NODE)]
    if proc.poll() is None:
        try:
            for label in ("deactivate", "shutdown"):
                _transition(sup, executor, fin, label, procs, logs)
            proc.wait(STOP_WAIT_S)
        except (SilError, subprocess.TimeoutExpired) as err:
            log.warning(
                "sil: %s did not shut down by its lifecycle (%s)",
                fin.key(interface.CONTROLLER_NODE),
                str(err).splitlines()[0],
            )
    return _stop(proc)


def _switch_on(sup: _Supervisor, executor, fin: Fin) -> float:
    """Call ``fin``'s SetBool(true); the plant time at the request."""
    at, client = sup.sim_time, sup.enable[fin.name]
    if not client.wait_for_service(timeout_sec=5.0):
        raise SilError(f"{fin.key('controller_node')} offers no {client.srv_name} service")
    future = client.call_async(SetBool.Request(data=True))
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    if not future.done() or not future.result().success:
        raise SilError(f"{fin.key('controller_node')} did not switch control on")
    log.info("sil: %s at plant time %.3f s", future.result().message, at)
    return at
