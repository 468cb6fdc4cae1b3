"""What decides each command of ``controller_node``, with no ROS: the sampled controller and its
limiter, the synchronisation on the plant's stamps, the watchdog, the switch, the ramps in from
zeros and the counters the node reports.

The node decodes and authenticates the messages, hands the samples of each wake-up to
:meth:`CommandLoop.answer` and publishes what it returns; everything else in the node is ROS
(lifecycle, services, parameters, diagnostics). The rules here are the node's docstring's:

- every valid sample steps the controller state in stamp order (a backlog after a pause too, so
  the state has seen all the data), but only the newest is answered (``skipped_samples``), and
  only if it is not late (``late_samples``, :class:`sample_sync.Freshness`);
- after a gap the loop re-synchronises (:mod:`sample_sync`) and the controller restarts from
  rest;
- every way back from zero voltages ramps in (bumpless): after a watchdog trip, a
  re-synchronisation, an activation and a switch-on the output is scaled by j / (N + 1) on the
  j-th answer, N = ``ramp_in_s`` in samples; the plant's first sample (stamp 0, the plant at
  rest) is answered without one, so a run from its start equals the offline loop;
- everything returned has been through the one :class:`VoltageLimiter` of the stream.
"""

from __future__ import annotations

import threading
from typing import Callable, Iterable, Protocol

import numpy as np

from .. import interface
from ..control_design.sampled_loop import DiscreteController
from ..simulation.integrate import SwitchingController, VoltageLimiter
from . import sample_sync
from ..quality import collected
from ..simulation.sampled_tail import sampled_controller
from . import loop_health
from .parameters import ControllerParameters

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

#: Counters whose share of the recent samples raises the level (warn, error fractions), and
#: counters of which any one in the recent window is a WARN (:meth:`CommandLoop.status`).
FAULT_RATES = ("skipped_samples", "late_samples", "lost_samples")
FAULT_EVENTS = (
    "rejected_samples",
    "unauthenticated_samples",
    "refused_requests",
    "discontinuous_samples",
    "resyncs",
)

#: One decoded sample: (stamp in ns of plant time, sensor velocities, the plant run's session,
#: when it was published in ns of the wall clock or None when the transport did not say).
Sample = tuple[int, np.ndarray, str, "int | None"]
#: What to publish: (stamp it answers in ns, voltages, session).
Answer = tuple[int, np.ndarray, str]


class Log(Protocol):
    """What the loop logs to (an rclpy logger, or :mod:`logging`'s)."""

    def info(self, message: str) -> object: ...

    def warning(self, message: str) -> object: ...

    def error(self, message: str) -> object: ...


class CommandLoop:
    """The answering state of one configured controller (module docstring).

    ``name``, ``rho``: the tuned design's; ``dctrl``: it sampled at ``dt``; ``limiter``: the one
    limiter of everything the node publishes; ``on_switch``: called after a run-time switch of
    design (the node reports it at once)."""

    def __init__(
        self,
        name: str,
        rho: float,
        dctrl: DiscreteController,
        limiter: VoltageLimiter,
        p: ControllerParameters,
        dt: float,
        n_patches: int,
        log: Log,
        on_switch: Callable[[], None] = lambda: None,
    ) -> None:
        self.name, self.rho, self.dt, self.log, self.on_switch = name, rho, dt, log, on_switch
        self.limiter = limiter
        self.switcher = SwitchingController(dctrl, limiter, p.switch_ramp_periods)
        self.zeros = np.zeros(n_patches)
        self.enabled = p.enabled
        self.enable_at_ns = None if p.enable_at_s < 0 else int(round(p.enable_at_s * 1e9))
        self.stopping = False  # deactivating: answers are zeros
        self.watchdog_s = p.watchdog_periods * dt
        self.tripped = False
        self.last_sample: float | None = None  # steady clock; the watchdog arms at the first
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.compute = loop_health.Durations()  # per answer, the node's decode and publish in
        self.sample_rate = loop_health.RateMeter()
        self.health = loop_health.HealthWindow(
            p.health_window_s, p.warn_fraction, p.error_fraction
        )
        self.sync = sample_sync.SampleSync(int(round(dt * 1e9)), p.max_gap_periods)
        self.freshness = sample_sync.Freshness(p.max_gap_periods * dt)
        self.session: str | None = None  # the plant run of the samples answered
        self.stepped: tuple[int, np.ndarray] | None = None  # the last sample stepped, answer
        self.answered_key: int | None = None  # the stamp of the last answer published
        self.last_answer: Answer | None = None  # kept for a repeat
        self.ramp_n = round(p.ramp_in_s / dt)  # answers of a ramp (:meth:`ramp_in`)
        self.ramp_left = 0  # answers of the output ramp still to go
        self.next_design: tuple | None = None  # (tuned, dctrl) loaded, not yet switched to
        self.switched_at_s: float | None = None  # plant time of the last run-time switch
        self.switch_error = ""  # why the last design asked for could not be loaded

    @property
    def dctrl(self) -> DiscreteController:
        return self.switcher.dctrl

    def answer(self, samples: Iterable[Sample], start: float, wall_ns: int) -> Answer | None:
        """Step the controller with the samples of one wake-up (taken at ``start``, steady
        clock, and ``wall_ns``) and say what to publish, if anything: the newest fresh answer,
        or on a re-sent sample (lockstep) the last answer again."""
        answer, repeat = None, False
        for key, y, session, source_ns in samples:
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
                self.resync(key)
            self.counts["lost_samples"] += lost
            self.counts["samples"] += 1
            self.session = session
            self.stepped = (key, self.command(key, y))
            if self.freshness.late((wall_ns - (source_ns or wall_ns)) * 1e-9, start):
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
            self.last_answer = (key, command, self.session)
            # The ramp counts answers: the backlog after a pause (32 samples, stepped but not
            # answered) used it up, and the first answer went from 0 V to 600 V.
            self.ramp_left = max(0, self.ramp_left - 1)
        elif not repeat or self.last_answer is None:
            return None
        self.last_sample = start
        if self.tripped:
            self.tripped = False
            self.log.info("sensor samples are back: watchdog cleared")
        self.counts["commands"] += 1
        return self.last_answer

    def command(self, key: int, y: np.ndarray) -> np.ndarray:
        """The voltages answering sample ``key`` (zeros while control is off or stopping)."""
        if self.next_design is not None:  # loaded beside the loop: switched at this sample
            self.switch_to_next(key)
        if not self.enabled and self.enable_at_ns is not None and key >= self.enable_at_ns:
            self.enabled, self.enable_at_ns = True, None
            self.ramp_in()
            self.log.info(f"control on at plant time {key * 1e-9:g} s ({self.name})")
        if key == 0:
            self.ramp_left = 0  # the plant's first sample: it starts from rest
        if self.stopping or not self.enabled:
            return self.limited(self.zeros)
        scale = 1.0
        if self.ramp_left > 0:  # bumpless: the plant applied zeros before
            ramp = self.ramp_n
            scale = (ramp - self.ramp_left + 1) / (ramp + 1)  # advanced per answer (answer)
        command, limited = self.switcher.command(y, scale)
        self.counts["clamped_commands"] += int(limited)
        return command

    def limited(self, V: np.ndarray) -> np.ndarray:
        """``V`` through the limiter (zeros: at once, or at the slew rate when limited)."""
        out = self.limiter.apply(V)
        self.counts["clamped_commands"] += int(np.any(out != V))
        return out

    def zero_command(self) -> np.ndarray:
        """Zero voltages through the limiter, answering no sample (the watchdog's, a ramp
        down's)."""
        self.counts["zero_commands"] += 1
        return self.limited(self.zeros)

    def resync(self, key: int) -> None:
        """A new timeline (link back, plant restarted, controller resumed): the controller
        state from rest, its output ramped in."""
        self.counts["resyncs"] += 1
        self.limiter.reset()  # the plant applied zeros during the gap
        self.switcher.restart()
        self.ramp_in()
        self.log.info(
            f"sample stamps re-synchronised at plant time {key * 1e-9:g} s: controller state "
            "from rest"
        )

    def ramp_in(self) -> None:
        """Ramp the output in from zeros over the next ``ramp_in_s`` of answers: the voltages
        the plant applied were zeros (its command hold after a gap, the watchdog's, control
        off, the node inactive or not yet started)."""
        self.ramp_left = self.ramp_n

    def activate(self) -> None:
        """Answer from now on, the controller from rest (a loaded design switched to)."""
        self.switcher.restart()
        self.last_sample, self.tripped = None, False
        self.ramp_in()  # the plant applied zeros while the node was silent (or not there)
        if self.next_design is not None:
            self.switch_to_next(None)

    def set_enabled(self, on: bool) -> None:
        """Control on or off (the switch): either way from rest, ramped in."""
        if on != self.enabled:
            self.switcher.restart()
            self.ramp_in()
        self.enabled = bool(on)

    def watchdog(self, now: float) -> bool:
        """Trip when no valid sample came for ``watchdog_periods`` (True: it tripped now)."""
        if self.last_sample is None or now - self.last_sample <= self.watchdog_s:
            return False
        if self.tripped:
            return False
        self.tripped = True
        self.ramp_in()  # from the zeros the node publishes when samples return
        self.counts["watchdog_trips"] += 1
        self.log.warning(
            f"no sensor sample for {self.watchdog_s * 1e3:g} ms: voltages set to zero"
        )
        return True

    def switch_to_next(self, key: int | None) -> None:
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
        self.log.info(f"controller {before} -> {self.name} {at} ({how})")
        self.on_switch()

    def load_next(self, cfg, problem, name: str) -> str | None:
        """Start loading the design ``name`` from the cache in a thread (the loop runs on; the
        switch happens at the first sample after it is loaded); why not, if it can't."""
        from ..controllers import OUTPUT_CONTROLLER_NAMES
        from ..control_design.tail_design import design_ready

        if not design_ready(cfg, problem, name):
            ready = [n for n in OUTPUT_CONTROLLER_NAMES if design_ready(cfg, problem, n)]
            return (
                f"controller {name!r} has no cached design for this tail (tune it first: "
                f"tail-buffet design --controller {name}); cached: {', '.join(ready)}"
            )

        def load() -> None:
            try:
                with collected() as warned:
                    self.next_design = sampled_controller(cfg, name, problem)
            except Exception as err:  # noqa: BLE001 - reported, the running one stays
                self.switch_error = f"controller {name!r} could not be loaded: {err}"
                self.log.error(self.switch_error)
            for message in warned:
                self.log.warning(message)

        self.switch_error = ""
        threading.Thread(target=load, name=f"load-{name}", daemon=True).start()
        return None

    def status(self, answering: bool, state: str) -> tuple[bytes, str, dict[str, object]]:
        """(level, message, values) of the loop for the node's diagnostics: the levels from
        the fault counts of the recent window (:data:`FAULT_RATES`, :data:`FAULT_EVENTS`),
        ERROR while the watchdog is tripped or a design asked for failed to load;
        ``answering``, ``state``: the node's lifecycle."""
        values = {
            "controller": self.name,
            "rho": self.rho,
            "enabled": self.enabled,
            "watchdog": "tripped" if self.tripped else "ok",
            "rate_hz": self.sample_rate.rate(self.counts["samples"]),
            **self.counts,
            **self.compute.summary(interface.COMPUTE),
            "switched_at_s": self.switched_at_s,
            "switch_error": self.switch_error,
        }
        recent = self.health.recent(self.counts)
        values.update({f"recent {k}": v for k, v in recent.items()})
        level, reasons = self.health.level(
            recent, per="samples", rates=FAULT_RATES, events=FAULT_EVENTS
        )
        if self.tripped:
            level, message = (
                loop_health.ERROR,
                "watchdog tripped: no sensor samples, voltages zero",
            )
        elif self.switch_error:
            level, message = loop_health.ERROR, self.switch_error
        elif reasons:
            message = "; ".join(reasons) + f" in the last {self.health.window_s:g} s"
        elif not answering:
            message = f"{state}: no commands"
        else:
            message = f"control {'on' if self.enabled else 'off'}"
        return level, message, values
