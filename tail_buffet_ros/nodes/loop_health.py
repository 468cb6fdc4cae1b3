"""The nodes' health figures, with no ROS: compute-time percentiles in fixed memory, rates per
diagnostics period, and levels from the fault counts of a recent window.

The levels are ``diagnostic_msgs/DiagnosticStatus``'s (its byte constants; ``runtime`` publishes
them and ``test_loop_health.py`` checks the two agree).
"""

from __future__ import annotations

import collections
import math
import time
from typing import Sequence

import numpy as np

from .. import interface

#: DiagnosticStatus.OK, WARN, ERROR (bytes in rclpy's messages).
OK, WARN, ERROR = b"\x00", b"\x01", b"\x02"


class Durations:
    """Measured durations (s) as counts in log-spaced bins, :data:`PER_DECADE` per factor of 10
    from 1 us to 100 s (under 1 us: counted as 0), and the maximum: a fixed size for a node
    running for days, O(1) per value, and a summary in microseconds. (The sorted window of 60,000
    values this replaced took 2.5 ms per summary, measured: a late tick once a second.)
    Percentiles are the geometric centre of their bin, within 2.4 % of the value."""

    LOWEST = 1e-6
    PER_DECADE = 50
    DECADES = 8

    def __init__(self) -> None:
        self._counts = [0] * (self.DECADES * self.PER_DECADE + 1)  # [0]: below LOWEST
        self._n = 0
        self._max = -math.inf
        self._scale = self.PER_DECADE / math.log(10.0)

    def add(self, seconds: float) -> None:
        i = 0
        if seconds >= self.LOWEST:
            i = min(int(math.log(seconds / self.LOWEST) * self._scale) + 1, len(self._counts) - 1)
        self._counts[i] += 1
        self._n += 1
        if seconds > self._max:
            self._max = seconds

    def quantile(self, q: float) -> float:
        """The ``q`` quantile (0..1) of the values so far (NaN before the first)."""
        if self._n == 0:
            return math.nan
        i = int(np.searchsorted(np.cumsum(self._counts), q * self._n))
        if i == 0:
            return 0.0
        return self.LOWEST * 10.0 ** ((i - 0.5) / self.PER_DECADE)

    def summary(self, prefix: str) -> dict[str, float]:
        """p50 and p99 of the values, their max, keyed ``interface.duration_key(prefix, ...)``;
        NaN before the first value."""
        values = (self.quantile(0.5), self.quantile(0.99), self._max if self._n else math.nan)
        return {
            interface.duration_key(prefix, stat): v
            for stat, v in zip(interface.DURATION_STATS, values)
        }


class RateMeter:
    """Events per second since the previous reading (the rate a diagnostics period saw)."""

    def __init__(self) -> None:
        self._mark = (time.monotonic(), 0)

    def restart(self) -> None:
        self._mark = (time.monotonic(), 0)

    def rate(self, count: int) -> float:
        """The rate of ``count`` (a running total) since the last call or restart."""
        now = time.monotonic()
        (then, before), self._mark = self._mark, (now, count)
        return (count - before) / max(now - then, 1e-9)


class HealthWindow:
    """Counter increments over the last ``window_s`` seconds, for diagnostics levels that say
    how the node is doing now (cumulative counts of a long healthy run would keep a WARN)."""

    def __init__(self, window_s: float, warn_fraction: float, error_fraction: float) -> None:
        self.window_s, self.warn, self.error = window_s, warn_fraction, error_fraction
        self._marks: collections.deque = collections.deque()

    def recent(self, counts: dict[str, int], now: float | None = None) -> dict[str, int]:
        """Record ``counts`` (running totals) at ``now`` (default: the steady clock); their
        increments over the window."""
        now = time.monotonic() if now is None else now
        self._marks.append((now, dict(counts)))
        while len(self._marks) > 2 and now - self._marks[1][0] >= self.window_s:
            self._marks.popleft()
        first = self._marks[0][1]
        return {k: v - first.get(k, 0) for k, v in counts.items()}

    def level(
        self, recent: dict[str, int], per: str, rates: Sequence[str], events: Sequence[str]
    ) -> tuple[int, list[str]]:
        """(level, what raised it): ``rates`` as fractions of ``recent[per]`` against the
        warn and error fractions, any of ``events`` a WARN."""
        n = max(recent.get(per, 0), 1)
        errors, warns = [], []
        for k in rates:
            if recent[k] > self.warn * n:
                (errors if recent[k] > self.error * n else warns).append(
                    f"{k} {recent[k] / n:.1%}"
                )
        warns += [f"{k} {recent[k]}" for k in events if recent[k]]
        return (ERROR if errors else WARN if warns else OK), errors + warns
