"""Diagnostics levels from a recent window (``loop_health.HealthWindow``): the measured fault was a
healthy realtime run reporting WARN for good, because the levels came from cumulative counts."""

from __future__ import annotations

import numpy as np
import pytest

from tail_buffet_ros.nodes.loop_health import ERROR, OK, WARN, Durations, HealthWindow


def _feed(window: HealthWindow, timeline: list[tuple[float, dict]]) -> list:
    out = []
    for t, counts in timeline:
        recent = window.recent(counts, now=t)
        out.append(window.level(recent, "samples", rates=("missed",), events=("rejected",)))
    return out


def test_an_old_fault_leaves_the_window_and_the_level_returns_to_ok():
    w = HealthWindow(window_s=2.0, warn_fraction=0.1, error_fraction=0.5)
    timeline = [(float(t), {"samples": 1000 * t, "missed": 0, "rejected": 0}) for t in range(3)]
    timeline += [(3.0, {"samples": 3000, "missed": 0, "rejected": 4})]  # one burst at 3 s
    timeline += [
        (float(t), {"samples": 1000 * t, "missed": 0, "rejected": 4}) for t in range(4, 8)
    ]
    levels = [level for level, _ in _feed(w, timeline)]
    assert levels[:3] == [OK] * 3
    assert levels[3] == WARN and levels[4] == WARN  # within 2 s of the burst
    assert levels[5:] == [OK] * 3  # 2 s on, the cumulative 4 rejections no longer count


def test_rates_against_the_warn_and_error_fractions():
    w = HealthWindow(window_s=2.0, warn_fraction=0.1, error_fraction=0.5)
    steady = [(0.0, {"samples": 0, "missed": 0, "rejected": 0})]
    # 5 % missed, then 20 %, then 60 % of the samples of each window
    for t, frac in ((2.0, 0.05), (4.0, 0.2), (6.0, 0.6)):
        prev = steady[-1][1]
        steady.append(
            (
                t,
                {
                    "samples": prev["samples"] + 2000,
                    "missed": prev["missed"] + 2000 * frac,
                    "rejected": 0,
                },
            )
        )
    results = _feed(w, steady)
    assert [level for level, _ in results] == [OK, OK, WARN, ERROR]
    assert results[3][1] == ["missed 60.0%"]


def test_duration_percentiles_are_within_their_bin_of_numpys():
    rng = np.random.default_rng(7)
    values = rng.lognormal(mean=np.log(80e-6), sigma=0.6, size=20_000)  # compute times, s
    d = Durations()
    for v in values:
        d.add(float(v))
    for q in (0.5, 0.99):
        # a bin spans a factor 10**(1/50) = 1.047: its centre within 2.4 % of any value in it
        assert d.quantile(q) == pytest.approx(np.quantile(values, q), rel=0.024)
    summary = d.summary("compute")
    assert max(summary.values()) == pytest.approx(values.max(), rel=1e-12)


def test_the_levels_are_diagnostic_msgs_ones():
    from diagnostic_msgs.msg import DiagnosticStatus

    assert (OK, WARN, ERROR) == (
        DiagnosticStatus.OK,
        DiagnosticStatus.WARN,
        DiagnosticStatus.ERROR,
    )
