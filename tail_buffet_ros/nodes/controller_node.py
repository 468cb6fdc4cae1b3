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
j / (N + 1) on the j-th answer, N = ``ramp_in_s`` in samples (:meth:`ControllerNode._ramp_in`). The
one exception is the plant's first sample (stamp 0): the plant starts from rest, so there is
nothing to ramp from, and a run from its start equals the offline loop sample for sample.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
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
from ..quality import collected  # noqa: E402
from ..simulation.integrate import SwitchingController  # noqa: E402
from .. import interface  # noqa: E402
from ..simulation.sampled_tail import (  # noqa: E402
    sampled_controller,
    voltage_limiter,
)
from . import message_auth, runtime, sample_sync  # noqa: E402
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

#: The controller's counters (its diagnostics).
COUNTERS = (
    "samples",
    "commands",
    "repeated_samples",
    "skipped_samples",
    "late_samples",
    "lost_samples",
    "discontinuous_samples",
    "resyncs",
    "rejected_samples",
    "unauthenticated_samples",
    "refused_requests",
    "clamped_commands",
    "watchdog_trips",
    "zero_commands",
    "controller_switches",
)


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
        self.stopping = False  # deactivating: answers are zeros
        self.switch_error = ""
        self.configure_error: Exception | None = None
        self.model_warnings: list[str] = []
        self.next_design: tuple | None = None  # (name, tuned, dctrl) loaded, not yet switched to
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
            self._load_controller(p, self.cfg)
            self._init_loop_state(p, len(ch.patches))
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
        self.get_logger().info(
            f"configured: {self.name} ({self.dctrl.Ad.shape[0]} states, rho {self.rho:.3g}), "
            f"control {'on' if self.enabled else 'off'} when active, watchdog "
            f"{self.watchdog_s * 1e3:g} ms"
        )
        return SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Answer samples from now on, the controller from rest."""
        runtime.drain(self.sensor_sub)  # what came while inactive is past its use
        self.pending = []
        self.switcher.restart()
        self.last_sample, self.tripped = None, False
        self._ramp_in()  # the plant applied zeros while this node was silent (or not there)
        self.get_logger().info(f"active: answering sensor samples ({self.name})")
        self._due_diagnostics_now()
        if self.next_design is not None:
            self._switch_to_next(None)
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

    def _load_controller(self, p: ControllerParameters, cfg) -> None:
        """The tuned, sampled controller and the limiter of everything this node publishes."""
        self.get_logger().info("loading the tuned controller (cached)")
        self.problem, tuned, dctrl = runtime.load_models(
            self, _problem_and_controller, cfg, self._design_name(p.controller)
        )
        self.name, self.rho = tuned.controller.name, tuned.controller.rho
        # Actuator safety is not the plant's job: every command this node publishes, the
        # watchdog's zeros too, goes through this one limiter.
        self.limiter = voltage_limiter(cfg)
        self.switcher = SwitchingController(dctrl, self.limiter, p.switch_ramp_periods)
        self.dt = 1.0 / cfg.simulation.rate_hz

    @property
    def dctrl(self):
        return self.switcher.dctrl

    def _design_name(self, controller: str) -> str | None:
        return None if controller == "config" else controller

    def _init_loop_state(self, p: ControllerParameters, n_patches: int) -> None:
        """Switch, watchdog, synchronisation and counters before the first sample."""
        self.zeros = np.zeros(n_patches)
        self.enabled = p.enabled
        self.watchdog_s = p.watchdog_periods * self.dt
        self.tripped = False
        self.last_sample: float | None = None  # the watchdog arms at the first sample
        self.compute = runtime.Durations()
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.sync = sample_sync.SampleSync(int(round(self.dt * 1e9)), p.max_gap_periods)
        self.freshness = sample_sync.Freshness(p.max_gap_periods * self.dt)
        self.pending: list[tuple[bytes, dict]] = []  # samples taken (raw, info), not handled
        self.stepped: tuple[int, np.ndarray] | None = None  # the last sample stepped, answer
        self.answered_key: int | None = None  # the stamp of the last answer published
        self.ramp_n = round(p.ramp_in_s / self.dt)  # answers of a ramp (_ramp_in)
        self.ramp_left = 0  # answers of the output ramp still to go
        self.enable_at_ns = None if p.enable_at_s < 0 else int(round(p.enable_at_s * 1e9))
        self.last_command = None
        self.switched_at_s: float | None = None  # plant time of the last run-time switch
        self.sample_rate = runtime.RateMeter()
        self.health = runtime.HealthWindow(p.health_window_s, p.warn_fraction, p.error_fraction)
        # Housekeeping, checked between waits: the watchdog 5 times per timeout, zeros at the
        # sample rate while it is tripped, diagnostics.
        self.check_period = max(self.dt, self.watchdog_s / 5)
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
        self.session: str | None = None  # the plant run of the samples answered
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
        """Answer what arrived since the last wait: every valid sample steps the controller
        state in stamp order (a backlog after a pause too, so the state has seen all the data),
        but only the newest is answered (``skipped_samples``: the others are past their use),
        and only if it is not late (``late_samples``, :class:`sample_sync.Freshness`)."""
        batch, self.pending = self.pending, []
        start, wall_ns = time.monotonic(), time.time_ns()
        answer, repeat = None, False
        for data, info in batch:
            received = self.messages.receive(data, self.counts)
            if received is None:
                continue
            sec, nanosec, y, session = received
            key = sec * 10**9 + nanosec
            if key < 0:
                self.counts["rejected_samples"] += 1
                self.messages.last_rejection = f"stamp {key * 1e-9:g} s is before plant time 0"
                continue
            if self.session not in (None, session) and not self.sync.quiet(start):
                action, lost = sample_sync.DISCONTINUOUS, 0  # another run's sample, replayed
            else:
                action, lost = self.sync.classify(key, start)
            if action == sample_sync.REPEAT:  # the lockstep plant re-sent an unanswered one
                self.counts["repeated_samples"] += 1
                repeat = True
                continue
            if action == sample_sync.DISCONTINUOUS:
                self.counts["discontinuous_samples"] += 1
                continue
            if action == sample_sync.RESYNC:
                self._resync(key)
            self.counts["lost_samples"] += lost
            self.counts["samples"] += 1
            self.session = session
            self.stepped = (key, self._command(key, y))
            source_ns = info.get("source_timestamp") or wall_ns
            if self.freshness.late((wall_ns - source_ns) * 1e-9, start):
                self.counts["late_samples"] += 1  # stepped, but its answer would come too late
                continue
            if answer is not None:  # a newer sample supersedes it
                self.counts["skipped_samples"] += 1
            answer, repeat = self.stepped, False
        if answer is None and repeat and self.stepped and self.stepped[0] != self.answered_key:
            answer = self.stepped  # re-sent (lockstep) after it came late: answered now
        if answer is not None:
            key, command = answer
            self.answered_key = key
            self.last_command = self.messages.encode(  # kept for a repeat
                command, *divmod(key, 10**9), self.session
            )
            # The resync ramp counts answers: the backlog after a pause (32 samples, stepped
            # but not answered) used it up, and the first answer went from 0 V to 600 V.
            self.ramp_left = max(0, self.ramp_left - 1)
        elif not repeat or self.last_command is None:
            return
        self.last_sample = start
        if self.tripped:
            self.tripped = False
            self.get_logger().info("sensor samples are back: watchdog cleared")
        self.pub_cmd.publish(self.last_command)
        self.counts["commands"] += 1
        self.compute.add(time.monotonic() - start)

    def _resync(self, key: int) -> None:
        """A new timeline (link back, plant restarted, controller resumed): the controller
        state from rest, its output ramped in over ``resync_ramp_periods`` samples."""
        self.counts["resyncs"] += 1
        self.limiter.reset()  # the plant applied zeros during the gap
        self.switcher.restart()
        self._ramp_in()
        self.get_logger().info(
            f"sample stamps re-synchronised at plant time {key * 1e-9:g} s: controller state "
            "from rest"
        )

    def _ramp_in(self) -> None:
        """Ramp the output in from zeros over the next ``ramp_in_s`` of answers: the
        voltages the plant applied were zeros (its command hold after a gap, the watchdog's,
        control off, this node inactive or not yet started)."""
        self.ramp_left = self.ramp_n

    def _command(self, key: int, y: np.ndarray) -> np.ndarray:
        """The voltages answering sample ``key`` (zeros while control is off or stopping)."""
        if self.next_design is not None:  # loaded beside the loop: switched at this sample
            self._switch_to_next(key)
        if not self.enabled and self.enable_at_ns is not None and key >= self.enable_at_ns:
            self.enabled, self.enable_at_ns = True, None
            self._ramp_in()
            self.get_logger().info(f"control on at plant time {key * 1e-9:g} s ({self.name})")
        if key == 0:
            self.ramp_left = 0  # the plant's first sample: it starts from rest
        if self.stopping or not self.enabled:
            return self._limited(self.zeros)
        scale = 1.0
        if self.ramp_left > 0:  # bumpless: the plant applied zeros before
            ramp = self.ramp_n
            scale = (ramp - self.ramp_left + 1) / (ramp + 1)  # advanced per answer (_answer)
        command, limited = self.switcher.command(y, scale)
        self.counts["clamped_commands"] += int(limited)
        return command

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
        """Start loading the design ``controller`` from the cache in a thread (the loop runs
        on; the switch happens at the first sample after it is loaded); why not, if it can't."""
        from ..controllers import OUTPUT_CONTROLLER_NAMES
        from ..control_design.tail_design import design_ready

        name = self._design_name(controller) or self.cfg.control.controller
        if not design_ready(self.cfg, self.problem, name):
            ready = [n for n in OUTPUT_CONTROLLER_NAMES if design_ready(self.cfg, self.problem, n)]
            return (
                f"controller {name!r} has no cached design for this tail (tune it first: "
                f"tail-buffet design --controller {name}); cached: {', '.join(ready)}"
            )

        def load() -> None:
            try:
                with collected() as warned:
                    tuned, dctrl = sampled_controller(self.cfg, name, self.problem)
            except Exception as err:  # noqa: BLE001 - reported, the running one stays
                self.switch_error = f"controller {name!r} could not be loaded: {err}"
                self.get_logger().error(self.switch_error)
                return
            for message in warned:
                self.get_logger().warning(message)
            self.next_design = (tuned, dctrl)

        self.switch_error = ""
        threading.Thread(target=load, name=f"load-{name}", daemon=True).start()
        return None

    def _switch_to_next(self, key: int | None) -> None:
        """The loaded design runs from this sample (``key``; None: at activation): crossfaded
        in while control is on, else from rest."""
        (tuned, dctrl), self.next_design = self.next_design, None
        before = self.name
        self.switcher.switch(dctrl)
        if key is None or not self.enabled:
            self.switcher.restart()
        self.name, self.rho = tuned.controller.name, tuned.controller.rho
        self.counts["controller_switches"] += 1
        if key is not None:
            self.switched_at_s = key * 1e-9
        how = (
            f"crossfaded over {self.switcher.ramp} samples"
            if self.switcher.switching
            else "from rest"
        )
        at = "at activation" if key is None else f"at plant time {key * 1e-9:g} s"
        self.get_logger().info(f"controller {before} -> {self.name} {at} ({how})")
        self._due_diagnostics_now()

    def _ramp_down(self) -> None:
        """Zero voltages within the rating before going silent: the samples that come are
        answered with zeros, which the limiter slews down where the slew rate is limited, until
        a zero went out; without samples, zeros stamped now (bounded: the slew time and a
        watchdog timeout)."""
        if not self.loop_ready:
            return
        step = self.limiter.max_step
        left = float(np.max(np.abs(self.limiter.previous)))
        n = 1 if not math.isfinite(step) else math.ceil(left / step) + 1
        deadline = time.monotonic() + n * self.dt + self.watchdog_s
        samples_only = runtime.Waiter(self, [self.sensor_sub])  # no nested transitions
        self.stopping = True
        try:
            while time.monotonic() < deadline:
                sent = self.counts["commands"] + self.counts["zero_commands"]
                samples_only.wait(self.dt)
                if self.pending:
                    self._answer()
                if self.counts["commands"] + self.counts["zero_commands"] == sent:
                    self._publish_zeros()
                if not np.any(self.limiter.previous):
                    break
        finally:
            self.stopping = False

    def _due_diagnostics_now(self) -> None:
        self._due["diagnostics"] = 0.0

    def _limited(self, V: np.ndarray) -> np.ndarray:
        """``V`` through the limiter (zeros: at once, or at the slew rate when limited)."""
        out = self.limiter.apply(V)
        self.counts["clamped_commands"] += int(np.any(out != V))
        return out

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
        if self.tripped:
            due = min(due, self._due["zeros"])
        self.waiter.wait(min(due - now, 0.05))
        if self.pending:
            self._answer()
        now = time.monotonic()
        if now >= self._due["watchdog"]:
            self._due["watchdog"] = now + self.check_period
            self._watchdog()
        if self.tripped and now >= self._due["zeros"]:
            self._due["zeros"] = now + self.dt
            self._publish_zeros()
        if now >= self._due["diagnostics"]:
            self._due["diagnostics"] = now + self.params.diagnostics_period_s
            self._publish_diagnostics()
        return 0.0

    def _watchdog(self) -> None:
        if self.last_sample is None or time.monotonic() - self.last_sample <= self.watchdog_s:
            return
        if not self.tripped:
            self.tripped = True
            self._ramp_in()  # from the zeros it publishes when samples return
            self.counts["watchdog_trips"] += 1
            self.get_logger().warning(
                f"no sensor sample for {self.watchdog_s * 1e3:g} ms: voltages set to zero"
            )
            self._publish_diagnostics()

    def _publish_zeros(self) -> None:
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        zeros = self._limited(self.zeros)
        # Signed like every command (they answer no sample: the plant counts them stale).
        self.pub_cmd.publish(self.messages.encode(zeros, sec, nanosec, self.session or ""))
        self.counts["zero_commands"] += 1

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        refusal = self._refusal()
        if refusal:
            self.counts["refused_requests"] += 1
            response.success = False
            response.message = refusal
            self.get_logger().warning(response.message)
            return response
        if request.data != self.enabled:
            self.switcher.restart()  # start (or stop) from rest
            self._ramp_in()
        self.enabled = bool(request.data)
        response.success = True
        response.message = f"control {'on' if self.enabled else 'off'} ({self.name})"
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
        values = {
            "lifecycle": state,
            "controller": self.name,
            "rho": self.rho,
            "enabled": self.enabled,
            "scheduling": getattr(self, "scheduling", "starting"),
            "watchdog": "tripped" if self.tripped else "ok",
            "command_subscribers": self.pub_cmd.get_subscription_count(),
            "rate_hz": self.sample_rate.rate(self.counts["samples"]),
            **self.counts,
            **self.compute.summary(interface.COMPUTE),
            "last_rejection": self.messages.last_rejection,
            "model_warnings": len(self.model_warnings),
            "switched_at_s": self.switched_at_s,
            "switch_error": self.switch_error,
        }
        recent = self.health.recent(self.counts)
        values.update({f"recent {k}": v for k, v in recent.items()})
        level, reasons = self.health.level(
            recent,
            per="samples",
            rates=("skipped_samples", "late_samples", "lost_samples"),
            events=(
                "rejected_samples",
                "unauthenticated_samples",
                "refused_requests",
                "discontinuous_samples",
                "resyncs",
            ),
        )
        if self.tripped:
            level, message = runtime.ERROR, "watchdog tripped: no sensor samples, voltages zero"
        elif self.switch_error:
            level, message = runtime.ERROR, self.switch_error
        elif reasons:
            message = "; ".join(reasons) + f" in the last {self.params.health_window_s:g} s"
        elif not self.answering:
            message = f"{state}: no commands"
        else:
            message = f"control {'on' if self.enabled else 'off'}"
        self.pub_diag.publish(runtime.status(self, level, message, values))

    def close(self) -> None:
        """Let the last messages reach their subscribers."""
        runtime.flush(self)


def main(args: list[str] | None = None) -> int:
    """Console script ``controller_node``."""
    return runtime.run(interface.CONTROLLER_NODE, ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
