"""The controller's timeline rules (``nodes.sample_sync``) on the fault sequences measured on the
loop: a cut link, a paused controller, a restarted plant, forged old and future stamps. A stamp
sequence is fed with the controller's own clock; the answers must follow the plant."""

from __future__ import annotations

import numpy as np

from tail_buffet_ros.nodes.sample_sync import (
    DISCONTINUOUS,
    NEXT,
    REPEAT,
    RESYNC,
    START,
    Freshness,
    SampleSync,
)

DT = 1_000_000  # 1 kHz, ns


def _sync() -> SampleSync:
    return SampleSync(DT, max_gap_periods=10)


def _feed(sync: SampleSync, samples: list[tuple[int, float]]) -> list[str]:
    return [sync.classify(k * DT, t)[0] for k, t in samples]


def test_a_continuous_timeline_and_a_resent_sample():
    sync = _sync()
    assert _feed(sync, [(0, 0.0), (1, 0.001), (1, 0.021), (2, 0.022)]) == [
        START,
        NEXT,
        REPEAT,
        NEXT,
    ]


def test_a_few_lost_samples_continue_the_timeline_and_are_counted():
    sync = _sync()
    sync.classify(0, 0.0)
    assert sync.classify(4 * DT, 0.004) == (NEXT, 3)
    assert sync.classify(14 * DT, 0.014) == (NEXT, 9)  # 10 periods ahead: still the timeline


def test_the_link_back_after_a_one_second_cut_resynchronises_at_once():
    """The measured lock-out: after a 1.193 s gap every later sample was rejected for good."""
    sync = _sync()
    _feed(sync, [(k, k * 1e-3) for k in range(100)])
    after = [(k, 0.099 + 1.193 + (k - 1292) * 1e-3) for k in range(1292, 1300)]
    assert _feed(sync, after) == [RESYNC] + [NEXT] * 7
    assert sync.last_key == 1299 * DT


def test_a_restarted_plant_is_followed_from_its_first_sample():
    sync = _sync()
    _feed(sync, [(k, k * 1e-3) for k in range(500)])
    assert _feed(sync, [(0, 0.8), (1, 0.801), (2, 0.802)]) == [RESYNC, NEXT, NEXT]


def test_a_paused_controller_steps_through_its_backlog_in_order():
    """SIGSTOP 1 s: the queue holds 500 consecutive samples, all taken at one instant."""
    sync = _sync()
    _feed(sync, [(k, k * 1e-3) for k in range(50)])
    backlog = [(k, 1.05) for k in range(550, 1050)]
    assert _feed(sync, backlog) == [RESYNC] + [NEXT] * 499


def test_forged_stamps_on_a_live_timeline_neither_reset_nor_lock_out():
    """Five forged old stamps, then one 40 ms ahead, between genuine samples at 1 kHz."""
    sync = _sync()
    _feed(sync, [(k, k * 1e-3) for k in range(100)])
    forged_old = [(k, 0.0995) for k in range(10, 15)]
    assert _feed(sync, forged_old) == [DISCONTINUOUS] * 5
    assert _feed(sync, [(100, 0.100), (140, 0.1002), (101, 0.101)]) == [
        NEXT,
        DISCONTINUOUS,
        NEXT,
    ]
    assert sync.last_key == 101 * DT


def test_a_forged_stamp_cannot_hold_the_timeline_once_the_plant_is_quiet():
    """A forged far stamp accepted while the plant was quiet is left at once when the genuine
    timeline returns and the forged one goes quiet in its turn."""
    sync = _sync()
    _feed(sync, [(k, k * 1e-3) for k in range(10)])
    assert _feed(sync, [(10**6, 0.5)]) == [RESYNC]  # nothing else on the domain then
    assert _feed(sync, [(10, 0.52), (11, 0.521)]) == [RESYNC, NEXT]


def test_late_samples_against_the_promptest_of_the_window():
    """Delivered 0.3 ms after publication as a rule; a backlog repaired after a pause comes
    0.5 s late, in pieces; a clock offset of 40 ms between two hosts is no lateness."""
    fresh = Freshness(limit_s=0.01)
    assert not any(fresh.late(0.0003 + 1e-5 * (k % 3), k * 1e-3) for k in range(100))
    assert fresh.late(0.5, 0.101) and fresh.late(0.45, 0.102)  # the backlog, in pieces
    assert not fresh.late(0.0004, 0.103)  # the newest
    offset = Freshness(limit_s=0.01)
    assert not any(offset.late(-0.04 + 0.0003, k * 1e-3) for k in range(100))
    assert offset.late(-0.04 + 0.2, 0.2)


def test_the_window_follows_a_slowly_rising_delay():
    """A clock drifting by 1 ms/s between the hosts: the window (2 s) follows it."""
    fresh = Freshness(limit_s=0.01, window_s=2.0)
    late = [fresh.late(0.0003 + 1e-3 * t, t) for t in np.arange(0, 30, 1e-3)]
    assert not any(late)
