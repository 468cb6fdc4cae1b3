"""``controller_node``: piezo voltages from the sensor velocities, one command per sample; a
managed (lifecycle) node.

Each valid sensor sample y_k is answered by V_k = limit(C_d x_c + D_d y_k) (``ControllerStepper``,
the sampled controller of ``tail-buffet simulate``) stamped with the sample's stamp, so the plant
knows which sample it answers. Nothing this node publishes exceeds the actuators' rating
(``control.voltage_limit`` and ``slew_rate_limit``, :class:`VoltageLimiter`), the watchdog's zeros
included, and the controller state is updated with the voltage commanded (anti-windup).

Lifecycle (the ROS 2 managed-node states, ``lifecycle_msgs``; services ``~/change_state``,
``~/get_state``, ``~/get_available_transitions`` ..., events on ``~/transition_event``):

- unconfigured: parameters only (diagnostics say so); with ``autostart`` (the default) the node
  configures and activates itself as it starts;
- ``configure``: reads the parameters, loads the tuned design (cached) and creates the command
  publisher, the sensor subscription and the switch; -> inactive, silent;
- ``activate``: answers samples, the controller from rest; -> active;
- ``deactivate``: zero voltages (at the slew rate where it is limited), then silent; -> inactive;
- ``cleanup``: drops the design and the loop's topics; -> unconfigured;
- ``shutdown``: as deactivate, then the process ends (exit code 0). A transition that is not
  available from the current state is refused (``success`` false) and logged.

While active, control is on or off: off answers zeros and rests the controller state; switching
on (``std_srvs/SetBool`` on ``control_enable`` in its namespace, for the callers
``control_callers`` allows, or at the plant time ``enable_at_s``) starts it from rest. The
``controller`` parameter may be set while the node runs: the design, which must be in the cache,
is loaded beside the loop and crossfaded in from the next sample (:class:`SwitchingController`,
``switch_ramp_periods``); an unknown name or one with no cached design is refused with the reason.
A watchdog on the steady clock publishes zero voltages at the sample rate once no valid sample has
arrived for ``watchdog_periods`` periods (armed by the first sample; stamped with the node's
clock, so they answer no sample: the plant's own ``command_hold_periods`` zeroes what it applies),
and answers again when samples return. Malformed samples are counted and not answered.
Faults never lock control out: after any gap (lost samples, a cut link, a restarted plant, this
node paused) the controller re-synchronises on the newest sample (``sample_sync``: the rules, and
why forged stamps cannot reset it), restarts its state from rest, and answers only the newest
sample of a backlog.

Every way back from zero voltages ramps in (bumpless): after a watchdog trip, a
re-synchronisation, an activation (a new process too) and a switch-on, the output is scaled by
j / (N + 1) on the j-th answer, N = ``ramp_in_s`` in samples. The one exception is the plant's
first sample (stamp 0): the plant starts from rest, so there is nothing to ramp from, and a run
from its start equals the offline loop sample for sample.

What decides each command (the rules above) is :class:`command_loop.CommandLoop`, which imports
no ROS; this node decodes the messages, publishes its answers and is the ROS around it.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import traceback

import numpy as np

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
from lifecycle_msgs.msg import Transition  # noqa: E402
from rcl_interfaces.msg import SetParametersResult  # noqa: E402
from rclpy._rclpy_pybind11 import RCLError  # noqa: E402
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn  # noqa: E402
from rclpy.task import Future  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from ..config.tail import load_config  # noqa: E402
from ..exceptions import ConfigError, DataFileError  # noqa: E402
from .. import interface  # noqa: E402
from ..simulation.sampled_tail import sampled_controller, voltage_limiter  # noqa: E402
from . import message_auth, runtime  # noqa: E402
from .command_loop import CommandLoop  # noqa: E402
from .service_callers import ServiceCallers  # noqa: E402

from .parameters import (  # noqa: E402
    DEFAULT_TAIL,
    ControllerParameters,
    ParameterError,
    declare,
    declared_values,
    validated,
)

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
#: Transition ids by their standard names (``Transition.TRANSITION_ACTIVATE``: "activate").
TRANSITION_LABELS = {
    getattr(Transition, n): n.removeprefix("TRANSITION_").lower()
    for n in dir(Transition)
    if n.startswith("TRANSITION_") and isinstance(getattr(Transition, n), int)
}
#: What may change while the node is configured; every other parameter is read by configure.
RUNTIME_PARAMETERS = ("controller",)


def _problem_and_controller(cfg, name: str | None):
    """The control problem of ``cfg`` (kept for run-time switches) and the sampled design."""
    from ..control_design.tail_design import control_problem

    problem = control_problem(cfg)
    return (problem, *sampled_controller(cfg, name, problem))


class ControllerNode(LifecycleNode):
    """The tuned output-feedback controller on ROS topics, a managed node (module docstring)."""

    def __init__(self) -> None:
        super().__init__(interface.CONTROLLER_NODE, namespace=interface.NAMESPACE)
        self.done = Future()  # completes at the shutdown transition
        self.params = declare(self, ControllerParameters)
        self.loop_ready = False  # configured: models, topics and loop state exist
        self.answering = False  # active: samples are answered
        self.configure_error: Exception | None = None
        self.model_warnings: list[str] = []
        self.pub_diag = runtime.publisher(self, interface.DIAGNOSTICS)
        self._due = {"diagnostics": 0.0}
        # An unavailable transition raises in rclpy's service callback: answered as refused.
        self._service_change_state.callback = self._change_state_or_refuse(
            self._service_change_state.callback
        )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._rebuild_waiter()
        if self.params.autostart:
            if self.trigger_configure() != SUCCESS:
                raise self.configure_error or ConfigError("configure failed (see the log)")
            self.trigger_activate()

    # -- lifecycle -----------------------------------------------------------------------------

    @property
    def lifecycle_state(self) -> str:
        return self._state_machine.current_state[1]

    def on_configure(self, state) -> TransitionCallbackReturn:
        """Read the parameters, load the design, create the loop's topics; -> inactive."""
        try:
            p = self.params = validated(
                ControllerParameters, declared_values(self, ControllerParameters), self.get_name()
            )
            self.cfg = load_config(None if p.tail_config == DEFAULT_TAIL else p.tail_config)
            ch = interface.channels(self.cfg)
            self._load_controller(p, self.cfg, len(ch.patches))
            self._init_housekeeping(p)
            self._connect(p, ch)
        except (ConfigError, DataFileError) as err:
            self.configure_error = err
            self.get_logger().error(f"configure failed: {err}")
            self._disconnect()
            return FAILURE
        except Exception:  # rclpy would turn it into ERROR without a word
            self.get_logger().error(f"configure failed:\n{traceback.format_exc()}")
            raise
        self.loop_ready = True
        self._rebuild_waiter()
        loop = self.loop
        self.get_logger().info(
            f"configured: {loop.name} ({loop.dctrl.Ad.shape[0]} states, rho {loop.rho:.3g}), "
            f"control {'on' if loop.enabled else 'off'} when active, watchdog "
            f"{loop.watchdog_s * 1e3:g} ms"
        )
        return SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Answer samples from now on, the controller from rest."""
        runtime.drain(self.sensor_sub)  # what came while inactive is past its use
        self.pending = []
        self.loop.activate()  # from rest, ramped in: the plant applied zeros meanwhile
        self.get_logger().info(f"active: answering sensor samples ({self.loop.name})")
        self._due_diagnostics_now()
        self.answering = True
        return super().on_activate(state)  # enables the command publisher

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """Zero voltages (at the slew rate), then silent."""
        self._ramp_down()
        self.answering = False
        self.get_logger().info("inactive: voltages zero, no more commands")
        self._due_diagnostics_now()
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._disconnect()
        self.get_logger().info("unconfigured: design and loop topics released")
        return SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        if self.answering:
            self._ramp_down()
        self.answering = False
        self._disconnect()
        self.get_logger().info("finalized: shutting down")
        self.done.set_result(True)
        return SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self.get_logger().error(f"error in a transition from {state.label}: loop released")
        if self.answering:
            self._ramp_down()
        self.answering = False
        self._disconnect()
        return SUCCESS  # -> unconfigured

    def _change_state_or_refuse(self, change_state):
        def handle(request, response):
            current = self.lifecycle_state
            try:
                response = change_state(request, response)
            except RCLError:  # not a transition of the current state
                response.success = False
            if not response.success and self.lifecycle_state == current:
                label = request.transition.label or TRANSITION_LABELS.get(
                    request.transition.id, f"id {request.transition.id}"
                )
                available = [t[1] for t in self._state_machine.available_transitions]
                self.get_logger().warning(
                    f"transition {label} refused in state {current}; available: "
                    f"{', '.join(available)}"
                )
            return response

        return handle

    def _disconnect(self) -> None:
        """Drop what configure made (the diagnostics and the lifecycle services stay)."""
        for name in ("callers", "sensor_sub", "enable_service", "pub_cmd"):
            entity = getattr(self, name, None)
            if entity is None:
                continue
            if name == "callers":
                entity.close()
            elif name == "pub_cmd":
                self.destroy_lifecycle_publisher(entity)
            elif name == "sensor_sub":
                self.destroy_subscription(entity)
            else:
                self.destroy_service(entity)
            setattr(self, name, None)
        self.loop_ready = False
        self._rebuild_waiter()

    def _rebuild_waiter(self) -> None:
        """One wait set of the loop's subscription and every service of the node (lifecycle,
        parameters, the switch): this node runs no executor (``runtime.Waiter``)."""
        sub = getattr(self, "sensor_sub", None)
        self.waiter = runtime.Waiter(self, [sub] if sub is not None else [], list(self.services))

    # -- models and loop -------------------------------------------------------------------------

    def _load_controller(self, p: ControllerParameters, cfg, n_patches: int) -> None:
        """The tuned, sampled controller in its answering loop, with the limiter of everything
        this node publishes."""
        self.get_logger().info("loading the tuned controller (cached)")
        self.problem, tuned, dctrl = runtime.load_models(
            self, _problem_and_controller, cfg, self._design_name(p.controller)
        )
        self.dt = 1.0 / cfg.simulation.rate_hz
        # Actuator safety is not the plant's job: every command this node publishes, the
        # watchdog's zeros too, goes through this one limiter.
        self.loop = CommandLoop(
            tuned.controller.name,
            tuned.controller.rho,
            dctrl,
            voltage_limiter(cfg),
            p,
            self.dt,
            n_patches,
            self.get_logger(),
            on_switch=self._due_diagnostics_now,
        )

    def _design_name(self, controller: str) -> str | None:
        return None if controller == "config" else controller

    def _init_housekeeping(self, p: ControllerParameters) -> None:
        """What the node checks between waits: the watchdog 5 times per timeout, zeros at the
        sample rate while it is tripped, diagnostics."""
        self.pending: list[tuple[bytes, dict]] = []  # samples taken (raw, info), not handled
        self.check_period = max(self.dt, self.loop.watchdog_s / 5)
        self._due.update(watchdog=0.0, zeros=0.0)

    def _connect(self, p: ControllerParameters, ch: interface.Channels) -> None:
        """The command publisher (managed: silent unless active), the sensor subscription and
        the switch (the suite interface's)."""
        topic = interface.COMMANDS
        self.pub_cmd = self.create_lifecycle_publisher(
            runtime.message_type(topic), topic.name, runtime.QOS[topic.qos]
        )
        self.messages = runtime.LoopMessages(
            self, p.auth_key_file, ch.sensors, ch.patches, sends=message_auth.COMMAND
        )
        self.sensor_sub = runtime.loop_input(self, interface.SENSORS, self._on_sample)
        if p.control_service:
            self.enable_service = self.create_service(
                SetBool, interface.CONTROL_ENABLE, self._on_enable
            )
            if p.control_callers:
                self.callers = ServiceCallers(self, self.enable_service)

    def _on_sample(self, data: bytes, info: dict) -> None:
        self.pending.append((data, info))  # handled in _answer: see there

    def _answer(self) -> None:
        """Hand what arrived since the last wait to the loop (:meth:`CommandLoop.answer`:
        which samples step the controller, which one is answered) and publish its answer."""
        batch, self.pending = self.pending, []
        start, wall_ns = time.monotonic(), time.time_ns()
        answer = self.loop.answer(self._decoded(batch), start, wall_ns)
        if answer is None:
            return
        key, command, session = answer
        self.pub_cmd.publish(self.messages.encode(command, *divmod(key, 10**9), session))
        self.loop.compute.add(time.monotonic() - start)

    def _decoded(self, batch: list[tuple[bytes, dict]]):
        """The valid samples of ``batch`` as (stamp ns, velocities, session, source time ns):
        what fails decoding or authentication is counted by ``LoopMessages.receive``."""
        counts = self.loop.counts
        for data, info in batch:
            received = self.messages.receive(data, counts)
            if received is None:
                continue
            sec, nanosec, y, session = received
            key = sec * 10**9 + nanosec
            if key < 0:
                counts["rejected_samples"] += 1
                self.messages.last_rejection = f"stamp {key * 1e-9:g} s is before plant time 0"
                continue
            yield key, y, session, info.get("source_timestamp")

    # -- run-time switching -----------------------------------------------------------------

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Validate a parameter change like the start-up values; once configured only
        :data:`RUNTIME_PARAMETERS` may change, and a ``controller`` must have a cached design
        (it is then loaded beside the loop: :meth:`_load_next`)."""
        ours = {f.name for f in dataclasses.fields(ControllerParameters)}
        changes = {p.name: p.value for p in params if p.name in ours}
        if not changes:
            return SetParametersResult(successful=True)
        if self.loop_ready:
            fixed = sorted(set(changes) - set(RUNTIME_PARAMETERS))
            if fixed:
                return self._refused(
                    f"{', '.join(fixed)}: read at configure (cleanup, set, configure again); "
                    f"allowed while configured: {', '.join(RUNTIME_PARAMETERS)}"
                )
        try:
            values = {**declared_values(self, ControllerParameters), **changes}
            validated(ControllerParameters, values, self.get_name())
        except ParameterError as err:
            return self._refused(str(err))
        if self.loop_ready and "controller" in changes:
            reason = self._load_next(changes["controller"])
            if reason:
                return self._refused(reason)
        return SetParametersResult(successful=True)

    def _refused(self, reason: str) -> SetParametersResult:
        self.get_logger().warning(f"parameter change refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _load_next(self, controller: str) -> str | None:
        """Start loading the design ``controller`` beside the loop (:meth:`CommandLoop.
        load_next`); why not, if it can't."""
        name = self._design_name(controller) or self.cfg.control.controller
        return self.loop.load_next(self.cfg, self.problem, name)

    def _ramp_down(self) -> None:
        """Zero voltages within the rating before going silent: the samples that come are
        answered with zeros, which the limiter slews down where the slew rate is limited, until
        a zero went out; without samples, zeros stamped now (bounded: the slew time and a
        watchdog timeout)."""
        if not self.loop_ready:
            return
        loop, limiter = self.loop, self.loop.limiter
        step = limiter.max_step
        left = float(np.max(np.abs(limiter.previous)))
        n = 1 if not math.isfinite(step) else math.ceil(left / step) + 1
        deadline = time.monotonic() + n * self.dt + loop.watchdog_s
        samples_only = runtime.Waiter(self, [self.sensor_sub])  # no nested transitions
        loop.stopping = True
        try:
            while time.monotonic() < deadline:
                sent = loop.counts["commands"] + loop.counts["zero_commands"]
                samples_only.wait(self.dt)
                if self.pending:
                    self._answer()
                if loop.counts["commands"] + loop.counts["zero_commands"] == sent:
                    self._publish_zeros()
                if not np.any(limiter.previous):
                    break
        finally:
            loop.stopping = False

    def _due_diagnostics_now(self) -> None:
        self._due["diagnostics"] = 0.0

    def poll(self) -> float:
        """Wait for samples and requests until the next housekeeping; do it when due."""
        now = time.monotonic()
        if not self.answering:  # unconfigured or inactive: requests and diagnostics only
            self.waiter.wait(min(self._due["diagnostics"] - now, 0.05))
            self.pending = []
            if time.monotonic() >= self._due["diagnostics"]:
                self._due["diagnostics"] = time.monotonic() + self.params.diagnostics_period_s
                self._publish_diagnostics()
            return 0.0
        due = min(self._due["watchdog"], self._due["diagnostics"])
        if self.loop.tripped:
            due = min(due, self._due["zeros"])
        self.waiter.wait(min(due - now, 0.05))
        if self.pending:
            self._answer()
        now = time.monotonic()
        if now >= self._due["watchdog"]:
            self._due["watchdog"] = now + self.check_period
            if self.loop.watchdog(now):
                self._publish_diagnostics()
        if self.loop.tripped and now >= self._due["zeros"]:
            self._due["zeros"] = now + self.dt
            self._publish_zeros()
        if now >= self._due["diagnostics"]:
            self._due["diagnostics"] = now + self.params.diagnostics_period_s
            self._publish_diagnostics()
        return 0.0

    def _publish_zeros(self) -> None:
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        zeros = self.loop.zero_command()
        # Signed like every command (they answer no sample: the plant counts them stale).
        self.pub_cmd.publish(self.messages.encode(zeros, sec, nanosec, self.loop.session or ""))

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        refusal = self._refusal()
        if refusal:
            self.loop.counts["refused_requests"] += 1
            response.success = False
            response.message = refusal
            self.get_logger().warning(response.message)
            return response
        self.loop.set_enabled(request.data)
        response.success = True
        response.message = f"control {'on' if self.loop.enabled else 'off'} ({self.loop.name})"
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    def _refusal(self) -> str:
        """Why the request being answered is refused ("": it is not): with ``control_callers``
        set, its sender must be one of them, proven by the client endpoint it came from
        (:mod:`service_callers`); other nodes merely holding a client change nothing."""
        allowed = self.params.control_callers
        if not allowed:
            return ""
        caller = self.callers.caller(self.waiter.header.request_id.sequence_number)
        if caller in allowed:
            return ""
        who = caller or "a caller the ROS graph does not name"
        return f"refused: {who} may not switch control (control_callers: {', '.join(allowed)})"

    def _publish_diagnostics(self) -> None:
        state = self.lifecycle_state
        if not self.loop_ready:
            values = {"lifecycle": state, "model_warnings": len(self.model_warnings)}
            self.pub_diag.publish(runtime.status(self, runtime.OK, state, values))
            return
        level, message, loop_values = self.loop.status(self.answering, state)
        values = {
            "lifecycle": state,
            "scheduling": getattr(self, "scheduling", "starting"),
            "command_subscribers": self.pub_cmd.get_subscription_count(),
            "last_rejection": self.messages.last_rejection,
            "model_warnings": len(self.model_warnings),
            **loop_values,
        }
        self.pub_diag.publish(runtime.status(self, level, message, values))

    def close(self) -> None:
        """Let the last messages reach their subscribers."""
        runtime.flush(self)


def main(args: list[str] | None = None) -> int:
    """Console script ``controller_node``."""
    return runtime.run(interface.CONTROLLER_NODE, ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
