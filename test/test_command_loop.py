"""What ``controller_node`` answers, on plain arrays (``nodes.command_loop``, no ROS): the
bumpless ramps in from zeros, the newest-only answer of a backlog whose every sample steps the
state, the re-synchronisation from rest, forged and re-sent stamps, late samples, the switch, and
the slew-limited zeros of a ramp down. The controllers here are hand-made (a static gain, an
integrator) so each expected command has a closed form independent of the loop's code."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from tail_buffet_ros.control_design.sampled_loop import DiscreteController
from tail_buffet_ros.nodes import loop_health
from tail_buffet_ros.nodes.command_loop import CommandLoop
from tail_buffet_ros.nodes.parameters import ControllerParameters
from tail_buffet_ros.simulation.integrate import VoltageLimiter

DT = 1e-3
NS = 1_000_000  # one period in ns
D = np.array([[3.0, -1.0], [0.5, 2.0]])  # volts per (m/s)
LOG = logging.getLogger("test_command_loop")


def _gain() -> DiscreteController:
    """V = D y, no state."""
    return DiscreteController(
        np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), D, np.zeros((0, 2))
    )


def _integrator() -> DiscreteController:
    """x_k+1 = x_k + y_k[0], V = [x_k, 0] (no anti-windup term)."""
    return DiscreteController(
        np.eye(1),
        np.array([[1.0, 0.0]]),
        np.array([[1.0], [0.0]]),
        np.zeros((2, 2)),
        np.zeros((1, 2)),
    )


def _loop(dctrl=None, limit=1e6, slew=np.inf, **params) -> CommandLoop:
    p = ControllerParameters(**{"enabled": True, "ramp_in_s": 4 * DT, **params})
    return CommandLoop(
        "test", 1.0, dctrl or _gain(), VoltageLimiter(limit, slew, DT), p, DT, 2, LOG
    )


def _y(k: int) -> np.ndarray:
    return np.array([1.0 + 0.1 * k, -0.5 + 0.01 * k * k])


class Clock:
    """The loop's two clocks, advanced by hand: steady (s) and wall (ns)."""

    def __init__(self) -> None:
        self.t = 100.0

    def wake(self, loop: CommandLoop, keys, late_ns: int = 0, session: str = "run"):
        """One wake-up with the samples stamped ``keys`` (in periods), published just now
        (``late_ns`` earlier for a late one)."""
        self.t += DT
        wall = int(self.t * 1e9)
        samples = [(k * NS, _y(k), session, wall - late_ns) for k in keys]
        return loop.answer(samples, self.t, wall)


def test_a_run_from_stamp_zero_answers_D_y_at_once_with_its_stamp():
    loop, clock = _loop(), Clock()
    for k in range(6):
        key, V, session = clock.wake(loop, [k])
        assert key == k * NS and session == "run"
        np.testing.assert_allclose(V, D @ _y(k), rtol=1e-15)
    assert loop.counts["commands"] == 6 and loop.counts["samples"] == 6


@pytest.mark.parametrize("way_back", ["watchdog", "resync", "activate", "switch_on"])
def test_every_way_back_from_zeros_scales_the_jth_answer_by_j_over_n_plus_1(way_back):
    loop, clock = _loop(), Clock()
    for k in range(5):
        clock.wake(loop, [k])
    k = 5
    if way_back == "watchdog":
        clock.t += loop.watchdog_s * 1.5
        assert loop.watchdog(clock.t) and loop.tripped
        assert not loop.watchdog(clock.t + 1.0)  # trips once per gap
        assert loop.counts["watchdog_trips"] == 1
    elif way_back == "resync":
        clock.t += 1.0  # the timeline went quiet; the plant restarted further on
        k = 5000
    elif way_back == "activate":
        loop.activate()
    else:
        loop.set_enabled(False)
        assert not np.any(clock.wake(loop, [k])[1])  # off: zeros
        k += 1
        loop.set_enabled(True)
    n = loop.ramp_n
    assert n == 4
    for j in range(1, n + 3):
        _, V, _ = clock.wake(loop, [k])
        scale = min(j / (n + 1), 1.0)
        np.testing.assert_allclose(V, scale * (D @ _y(k)), rtol=1e-14)
        k += 1
    assert not loop.tripped
    assert loop.counts["resyncs"] == (way_back == "resync")


def test_a_backlog_steps_the_state_with_every_sample_and_answers_only_the_newest():
    loop, clock = _loop(_integrator()), Clock()
    clock.wake(loop, [0])
    answer = clock.wake(loop, [1, 2, 3, 4, 5])
    key, V, _ = answer
    assert key == 5 * NS
    # x_5 = y_0[0] + ... + y_4[0]: every sample of the backlog stepped the state.
    np.testing.assert_allclose(V, [sum(_y(i)[0] for i in range(5)), 0.0], rtol=1e-14)
    assert loop.counts["skipped_samples"] == 4 and loop.counts["commands"] == 2


def test_a_resync_restarts_the_controller_from_rest():
    loop, clock = _loop(_integrator()), Clock()
    for k in range(10):
        clock.wake(loop, [k])
    clock.t += 1.0
    _, V, _ = clock.wake(loop, [7000])
    assert loop.counts["resyncs"] == 1
    assert not np.any(V)  # the integrator from rest, whatever it held before
    _, V, _ = clock.wake(loop, [7001])
    np.testing.assert_allclose(V, [_y(7000)[0] / 5 * 2, 0.0], rtol=1e-14)  # 2/5 of the ramp


def test_a_forged_stamp_on_a_live_timeline_is_dropped_and_a_resent_one_answered_again():
    loop, clock = _loop(_integrator()), Clock()
    for k in range(4):
        last = clock.wake(loop, [k])
    assert clock.wake(loop, [90_000]) is None  # far ahead while the timeline is live
    assert clock.wake(loop, [1], session="another run") is None
    assert loop.counts["discontinuous_samples"] == 2
    again = clock.wake(loop, [3])  # the lockstep plant re-sent an answered one
    assert again[0] == last[0] and np.array_equal(again[1], last[1])
    assert loop.counts["repeated_samples"] == 1
    _, V, _ = clock.wake(loop, [4])  # neither the forged nor the re-sent one stepped the state
    np.testing.assert_allclose(V, [sum(_y(i)[0] for i in range(4)), 0.0], rtol=1e-14)


def test_a_late_sample_steps_the_state_but_is_not_answered():
    loop, clock = _loop(_integrator()), Clock()
    for k in range(5):
        clock.wake(loop, [k])
    limit_ns = int(loop.freshness.limit_s * 1e9)
    assert clock.wake(loop, [5], late_ns=2 * limit_ns) is None
    assert loop.counts["late_samples"] == 1
    _, V, _ = clock.wake(loop, [6])
    np.testing.assert_allclose(V, [sum(_y(i)[0] for i in range(6)), 0.0], rtol=1e-14)


def test_enable_at_switches_on_at_the_first_sample_at_that_plant_time_ramped():
    loop, clock = _loop(enabled=False, enable_at_s=3 * DT), Clock()
    answers = [clock.wake(loop, [k])[1] for k in range(8)]
    assert not np.any(answers[:3])
    for j, k in enumerate(range(3, 8), start=1):
        np.testing.assert_allclose(answers[k], min(j / 5, 1.0) * (D @ _y(k)), rtol=1e-14)


def test_stopping_slews_down_to_zero_and_the_zeros_respect_the_slew_rate():
    slew = 50_000.0  # V/s: 50 V per sample
    loop, clock = _loop(limit=400.0, slew=slew, ramp_in_s=0.0), Clock()
    big = 1000.0 * np.eye(2)
    loop = CommandLoop(
        "big",
        1.0,
        DiscreteController(
            np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), big, np.zeros((0, 2))
        ),
        VoltageLimiter(400.0, slew, DT),
        ControllerParameters(enabled=True, ramp_in_s=0.0),
        DT,
        2,
        LOG,
    )
    for k in range(20):
        clock.wake(loop, [k])
    before = loop.limiter.previous.copy()
    assert np.max(np.abs(before)) == pytest.approx(400.0)  # held at the rating
    loop.stopping = True
    seen = [before]
    for k in range(20, 25):
        seen.append(clock.wake(loop, [k])[1])
    seen += [loop.zero_command() for _ in range(5)]
    steps = np.abs(np.diff(seen, axis=0))
    assert np.all(steps <= slew * DT * (1 + 1e-12))
    assert not np.any(seen[-1])  # 400 V at 50 V a sample: zero by the 8th
    assert loop.counts["zero_commands"] == 5


def test_status_levels_follow_the_watchdog_and_the_recent_fault_rates():
    loop, clock = _loop(), Clock()
    for k in range(5):
        clock.wake(loop, [k])
    level, message, values = loop.status(True, "active")
    assert level == loop_health.OK and message == "control on"
    assert values["watchdog"] == "ok" and values["samples"] == 5
    clock.wake(loop, list(range(5, 25)))  # 19 of 20 samples skipped: an ERROR rate
    level, message, _ = loop.status(True, "active")
    assert level == loop_health.ERROR and "skipped_samples" in message
    clock.t += 1.0
    loop.watchdog(clock.t)
    level, message, values = loop.status(True, "active")
    assert level == loop_health.ERROR and values["watchdog"] == "tripped"
    assert "watchdog" in message
