"""``plant_node``: the buffeted tail, sampled, publishing its sensors and taking voltage commands.

Per sample k (t_k = k dt): publish the sensor velocities y_k (and ``/clock`` at
``clock_rate_hz``), then advance
x_{k+1} = Phi x_k + Gamma V_k + L xi_k (``PlantStepper``, the integrator of ``tail-buffet
simulate``) with V_k the latest valid command clamped to the voltage limit, and publish the
monitor (z_A,k and V_k). The noise xi_k comes from the seeded generator one sample at a time,
the same sequence as the offline simulation's block draw.

- ``lockstep``: sample k+1 is published when the command answering sample k has arrived (an
  unanswered sample is re-sent every 20 ms; after ``lockstep_timeout_s`` the plant goes on with
  the held command, counted). With the tail's
  ``simulation.delay_samples`` = 1 the command answering k is applied over the next sample
  (V_k = command of y_{k-1}), as in ``simulate``; with 0, over the same sample.
- both: a command answering a sample more than ``command_hold_periods`` periods old (plant
  samples in lockstep, wall time since the sample's publication in realtime) is never applied:
  one arriving that late is stale (a paused controller's backlog), and once the held one is
  that old zero voltages are applied (counted: ``zeroed_samples``; the diagnostics say ERROR
  while it lasts, WARN for the window after), as an amplifier's own watchdog would.
- ``realtime``: a steady-clock timer at ``simulation.rate_hz``; always the one-sample delay (the
  command has one period to arrive). A command not there in time is a ``missed_command`` (the
  held one applies); a tick later than one period is a ``deadline_miss`` (the next ticks catch
  up); after a stall of more than 10 periods plant time slips behind the wall clock instead.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .ros_env import prepare_environment

prepare_environment()  # before any ROS import
from rclpy.node import Node  # noqa: E402
from rclpy.task import Future  # noqa: E402

from ..config.tail import load_config  # noqa: E402
from ..simulation.integrate import FinNoise, NoiseStream, PlantStepper  # noqa: E402
from ..simulation.sampled_tail import sampled_plant  # noqa: E402
from .. import interface  # noqa: E402
from . import loop_health, message_auth, runtime  # noqa: E402
from .msg_convert import (  # noqa: E402
    clock_wire,
    joint_state_wire,
    sample_index,
    stamp_of,
)
from .parameters import DEFAULT_TAIL, PlantParameters, declare  # noqa: E402

RING = 4096  # publish times kept for the round-trip measurement (4 s at 1 kHz)
RESEND_S = 0.02  # lockstep: re-send an unanswered sample after this long
STALL_PERIODS = 10  # realtime: later than this, plant time slips instead of catching up
#: The plant's counters (its diagnostics).
COUNTERS = (
    "samples",
    "commands",
    "rejected_commands",
    "unauthenticated_commands",
    "stale_commands",
    "resent_samples",
    "missed_commands",
    "lockstep_timeouts",
    "deadline_misses",
    "stalls",
    "saturated_samples",
    "zeroed_samples",
)


class PlantNode(Node):
    """The sampled aeroelastic + buffet plant on ROS topics."""

    def __init__(self) -> None:
        super().__init__(interface.PLANT_NODE, namespace=interface.NAMESPACE)
        self.done = Future()
        p = self.params = declare(self, PlantParameters)
        cfg = load_config(None if p.tail_config == DEFAULT_TAIL else p.tail_config)
        ch = interface.channels(cfg)
        n_states = self._load_plant(p, cfg)
        self._init_loop_state(p, len(ch.patches))
        self._connect(p, ch)
        self.get_logger().info(
            f"{p.mode} at {self.rate:g} Hz, {n_states} states, seed {self.seed}, "
            f"delay {self.delay} sample(s), "
            + (f"{p.duration_s:g} s" if self.n_steps else "until stopped")
        )

    def _load_plant(self, p: PlantParameters, cfg) -> int:
        """The sampled plant, its noise and its run length; returns its number of states."""
        self.get_logger().info("loading the aeroelastic and buffet models (cached)")
        problem, dplant = runtime.load_models(self, sampled_plant, cfg)
        s = cfg.simulation
        self.dt, self.rate = dplant.dt, s.rate_hz
        self.delay = s.delay_samples if p.mode == "lockstep" else 1
        self.seed = s.seed if p.seed < 0 else p.seed
        dim = dplant.L.shape[1]
        if p.fin_seed < 0:
            self.noise = NoiseStream(self.seed, dim)
        else:  # one fin of twin tails (FinNoise)
            self.noise = FinNoise(
                self.seed, p.fin_seed, dim, dplant.n_sensor_noise, s.fin_coherence
            )
        self.stepper = PlantStepper(dplant, cfg.control.voltage_limit)
        self.n_steps = None if p.duration_s == 0 else max(1, int(round(p.duration_s * self.rate)))
        return problem.plant.n_states

    def _init_loop_state(self, p: PlantParameters, n_patches: int) -> None:
        """The loop's state before the start, its counters and its health window."""
        self.max_age = p.command_hold_periods
        self.k = 0  # the sample published last
        self.zeros = np.zeros(n_patches)
        self.held = self.zeros  # latest valid command
        self.held_index = -1  # the sample it answers
        self.zeroing = False  # the last sample applied zeros (the held command too old)
        self.started = False
        self.waiting_since: float | None = None
        self.sent = np.zeros(RING, dtype=np.int64)  # publish times (ns since the epoch)
        self.round_trip = loop_health.Durations()
        self.lateness = loop_health.Durations()  # realtime: tick time after its due time
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.sample_rate = loop_health.RateMeter()
        self.health = loop_health.HealthWindow(
            p.health_window_s, p.warn_fraction, p.error_fraction
        )
        self._ready_at: float | None = None  # when the subscriptions were there
        self._diagnostics_due = 0.0

    def _connect(self, p: PlantParameters, ch: interface.Channels) -> None:
        """Publishers, wires and the command subscription (the suite interface's topics)."""
        self.monitor_wire = joint_state_wire(ch.monitor_names, "position")
        self.clock_wire = clock_wire()
        self.clock_every = max(1, round(self.rate / p.clock_rate_hz)) if p.clock_rate_hz else 1
        self.pub_sensors = runtime.publisher(self, interface.SENSORS)
        self.pub_monitor = runtime.publisher(self, interface.MONITOR)
        self.pub_clock = runtime.publisher(self, interface.CLOCK)
        self.pub_diag = runtime.publisher(self, interface.DIAGNOSTICS)
        self.messages = runtime.LoopMessages(
            self, p.auth_key_file, ch.sensors, ch.patches, sends=message_auth.SAMPLE
        )
        self.session = message_auth.new_session()  # commands must answer this run's samples
        self.sub_command = runtime.loop_input(self, interface.COMMANDS, self._on_command)
        self.created = time.monotonic()
        # Lockstep waits for the commands (runtime.Waiter); realtime sleeps to each tick and
        # takes the commands then. Neither spins an executor (0.1-0.2 ms per wake-up here).
        self.waiter = runtime.Waiter(self, [self.sub_command])

    # -- start ---------------------------------------------------------------------------------
    def _try_start(self) -> None:
        p, now = self.params, time.monotonic()
        # Matched subscriptions as this node's writers see them (what reliable delivery needs).
        controller, recorder = int(p.wait_for_controller), int(p.wait_for_recorder)
        ready = (
            self.pub_sensors.get_subscription_count() >= controller + recorder
            and self.pub_monitor.get_subscription_count() >= recorder
            and self.pub_clock.get_subscription_count() >= recorder
            and (not recorder or self._commands_recorded())
        )
        if self._ready_at is None:
            if not ready and now - self.created < p.start_timeout_s:
                return
            if not ready:
                self.get_logger().warning(
                    "starting without the controller or recorder subscriptions "
                    f"(start_timeout_s = {p.start_timeout_s:g} s)"
                )
            self._ready_at = now
        if now - self._ready_at < p.start_delay_s:
            return
        self.started = True
        self.t0 = time.monotonic()
        self.sample_rate.restart()
        self._publish_sample()
        self.get_logger().info("started: sample 0 published")

    def _commands_recorded(self) -> bool:
        """Whether a recorder subscribes to the commands too, once a controller publishes them.
        This node's writers cannot tell (the commands are the controller's), and the recorder
        subscribes to a topic only when it sees a publisher of it: in about one run in ten here
        it saw the controller's 2.6-2.9 s after the plant did, and lost the loop's first
        seconds of commands (after a fault, the answers that showed the recovery)."""
        topic = self.sub_command.topic_name
        return self.count_publishers(topic) == 0 or self.count_subscribers(topic) >= 2

    # -- one sample ----------------------------------------------------------------------------
    def _publish_sample(self) -> None:
        """Publish /clock and y_k; with the one-sample delay, advance to x_{k+1} right away
        (V_k does not depend on the answer to y_k)."""
        stamp = stamp_of(self.k * self.dt)
        y, self.z = self.stepper.outputs()
        if self.k % self.clock_every == 0:
            self.pub_clock.publish(self.clock_wire.write((), *stamp))
        self._sample = self.messages.encode(y, *stamp, self.session)  # kept for a re-send
        self.pub_sensors.publish(self._sample)
        self.sent[self.k % RING] = time.time_ns()  # the clock of DDS reception stamps
        self.waiting_since = time.monotonic()
        self._resends = 0
        self.counts["samples"] += 1
        if self.delay == 1:
            self._advance(self.held)

    def _advance(self, command: np.ndarray) -> None:
        self.zeroing = self._age_periods(self.held_index) > self.max_age
        if self.zeroing:
            command = self.zeros  # the actuators' own watchdog: no fresh command for too long
            self.counts["zeroed_samples"] += 1
        applied, clipped = self.stepper.advance(command, self.noise.draw())
        self.counts["saturated_samples"] += int(clipped)
        monitor = np.concatenate(([self.z], applied))
        self.pub_monitor.publish(self.monitor_wire.write(monitor, *stamp_of(self.k * self.dt)))

    def _next_sample(self) -> None:
        self.k += 1
        if self.n_steps is not None and self.k >= self.n_steps:
            self._finish()
            return
        self._publish_sample()

    def _finish(self) -> None:
        self.waiting_since = None
        self._publish_diagnostics()
        self.get_logger().info(f"done: {self.k} samples ({self.k * self.dt:g} s)")
        self.done.set_result(True)

    # -- commands ------------------------------------------------------------------------------
    def _on_command(self, data: bytes, info: dict) -> None:
        received_ns = info.get("received_timestamp") or time.time_ns()
        received = self.messages.receive(data, self.counts, self.session)
        if received is None:
            return
        sec, nanosec, command, _ = received
        index = sample_index(sec, nanosec, self.dt)
        # Never older than the hold time (a controller's backlog after a pause), never a sample
        # not yet published, never older than the command held.
        fresh = (
            self.started
            and self.held_index < index <= self.k
            and self._age_periods(index) <= self.max_age
        )
        if self.params.mode == "lockstep":  # only the answer to the sample waiting for one
            fresh = fresh and index == self.k and self.waiting_since is not None
        if not fresh:
            self.counts["stale_commands"] += 1  # repeated, too late or answering no sample
            return
        self.counts["commands"] += 1
        if index > 0 and self.k - index < RING:  # sample 0 waits for the start handshake
            self.round_trip.add(1e-9 * (received_ns - self.sent[index % RING]))
        if self.params.mode == "realtime":
            self.held, self.held_index = command, index
            return
        self._lockstep_step(command, answered=True)

    def _age_periods(self, index: int) -> float:
        """How old sample ``index`` is, in periods: of plant samples in lockstep (deterministic),
        of wall time since its publication in realtime (a burst of catch-up ticks after a late
        one ages no command)."""
        if index < 0:  # no command yet: zeros, counted once the start took the hold time
            return float(self.k + 1)
        if self.k - index >= RING:
            return np.inf
        if self.params.mode == "lockstep":
            return float(self.k - index)
        return (time.time_ns() - self.sent[index % RING]) * 1e-9 / self.dt

    def _lockstep_step(self, command: np.ndarray, answered: bool) -> None:
        """Sample k answered (or timed out, with the held command): on to k+1."""
        self.waiting_since = None
        if self.delay == 0:
            self._advance(command)
        if answered:
            self.held, self.held_index = command, self.k
        self._next_sample()

    def _check_timeout(self) -> None:
        """Lockstep: re-send the awaited sample (a subscriber that matched late drops what came
        before); give up on it after ``lockstep_timeout_s`` (counted), except on sample 0, which
        waits for the first answer up to ``start_timeout_s`` (the start handshake)."""
        if self.waiting_since is None or self.done.done():
            return
        waited = time.monotonic() - self.waiting_since
        p = self.params
        limit = p.start_timeout_s if self.k == 0 else p.lockstep_timeout_s
        if waited > limit:
            self.counts["lockstep_timeouts"] += 1
            self._lockstep_step(self.held, answered=False)
        elif waited > RESEND_S * (1 + self._resends):
            self._resends += 1
            self.counts["resent_samples"] += 1
            self.sent[self.k % RING] = time.time_ns()  # the answer will be to this one
            self.pub_sensors.publish(self._sample)

    def poll(self) -> float:
        """Start, samples and diagnostics when due; the seconds to sleep."""
        now = time.monotonic()
        if now >= self._diagnostics_due:
            self._diagnostics_due = now + self.params.diagnostics_period_s
            self._publish_diagnostics()
        if not self.started:
            self._try_start()
            return 0.0 if self.started else 0.02  # not 20 ms late for the first tick
        if self.params.mode == "lockstep":
            self.waiter.wait(RESEND_S / 2)  # the answer runs _on_command -> next sample
            self._check_timeout()
            return 0.0
        if now >= self.t0 + (self.k + 1) * self.dt:
            self._tick()
        return self.t0 + (self.k + 1) * self.dt - time.monotonic()

    def _tick(self) -> None:
        """Realtime: sample k+1 one period after k."""
        runtime.drain(self.sub_command)  # a command that came with the tick counts
        if self.held_index != self.k:
            self.counts["missed_commands"] += 1
        lateness = time.monotonic() - (self.t0 + (self.k + 1) * self.dt)
        self.lateness.add(max(lateness, 0.0))
        if lateness > self.dt:
            self.counts["deadline_misses"] += 1
        if lateness > STALL_PERIODS * self.dt:  # a stall: plant time slips, no long burst
            self.counts["stalls"] += 1
            self.t0 += lateness
        self._next_sample()

    # -- diagnostics ---------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        c = self.counts
        recent = self.health.recent(c)
        level, reasons = self.health.level(
            recent,
            per="samples",
            rates=("missed_commands", "lockstep_timeouts", "deadline_misses"),
            events=("zeroed_samples", "rejected_commands", "unauthenticated_commands", "stalls"),
        )
        if self.zeroing and self.started and not self.done.done():
            # Now, not in the window: a dead controller, not one late answer.
            level = runtime.ERROR
            reasons.insert(0, "applying zero voltages: no fresh command within the hold time")
        values = {
            "mode": self.params.mode,
            "started": self.started,
            "sim_time_s": self.k * self.dt,
            "rate_hz": self.sample_rate.rate(c["samples"]),
            "target_rate_hz": self.rate,
            "seed": self.seed,
            "delay_samples": self.delay,
            "signed": self.messages.auth is not None,
            "scheduling": getattr(self, "scheduling", "starting"),
            **c,
            **{f"recent {k}": v for k, v in recent.items()},
            **self.round_trip.summary(interface.ROUND_TRIP),
            **(
                self.lateness.summary(interface.LATENESS) if self.params.mode == "realtime" else {}
            ),
            "last_rejection": self.messages.last_rejection,
            "model_warnings": len(self.model_warnings),
        }
        window = f" in the last {self.params.health_window_s:g} s"
        message = ("; ".join(reasons) + window) if reasons else "ok"
        self.pub_diag.publish(runtime.status(self, level, message, values))

    def close(self) -> None:
        """Let the last messages reach their subscribers: a recorder at normal priority may
        be a second behind the loop nodes under SCHED_FIFO on two cores (bounded wait)."""
        runtime.flush(self, timeout_s=5.0)


def main(args: list[str] | None = None) -> int:
    """Console script ``plant_node``."""
    return runtime.run(interface.PLANT_NODE, PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
