"""Which received sensor samples the controller answers: the timeline of plant sample stamps.

A plant publishes samples stamped t_k = k dt, one after the other. Faults break that sequence:
samples lost on the way (a cut link, a paused process), a restarted plant (stamps back at 0), a
paused controller that wakes up to a backlog, and forged stamps from anyone on the domain. The
rules (no ROS here, so they are tested without a graph):

- a stamp equal to the last answered one is a re-sent sample: answered again, no state step;
- a stamp up to ``max_gap_periods`` ahead of the last continues the timeline (``next``; the
  samples in between were lost);
- any other stamp (further ahead, or older) starts a new timeline only when the current one has
  gone quiet, i.e. no sample continued it for ``max_gap_periods`` periods of the controller's
  own steady clock (``resync``: a cut link returned, the plant restarted, the controller was
  paused); while the current timeline is live such a stamp is ``discontinuous`` and dropped, so a
  forged old or future stamp cannot reset the controller, nor lock it out: a stamp is never
  refused for good, the next quiet period re-synchronises on whatever the plant publishes.

A sample can also come late although its stamp continues the timeline: a backlog queued while
the controller was paused, or repaired by reliable DDS after a cut link, arrives in pieces over
several wake-ups. :class:`Freshness` tells those apart by the sender's source timestamp: a
sample is late when it took ``limit_s`` longer to be handled than the fastest one of the recent
window (the window's minimum absorbs a clock offset between two hosts and its drift).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

START, NEXT, REPEAT, RESYNC, DISCONTINUOUS = "start", "next", "repeat", "resync", "discontinuous"


@dataclass
class SampleSync:
    """The timeline state: the last answered stamp (ns) and when it was accepted (s)."""

    dt_ns: int
    max_gap_periods: int
    last_key: int | None = None
    last_accepted_s: float = float("-inf")

    def classify(self, key: int, now_s: float) -> tuple[str, int]:
        """(action, samples lost before this one) for the sample stamped ``key`` (ns) taken at
        ``now_s`` (steady clock); accepted samples (every action but ``repeat`` and
        ``discontinuous``) become the last one."""
        last = self.last_key
        if last is None:
            return self._accept(key, now_s, START, 0)
        if key == last:
            return REPEAT, 0
        ahead = key - last
        if 0 < ahead <= self.max_gap_periods * self.dt_ns + self.dt_ns // 2:
            return self._accept(key, now_s, NEXT, max(round(ahead / self.dt_ns) - 1, 0))
        if self.quiet(now_s):
            return self._accept(key, now_s, RESYNC, 0)
        return DISCONTINUOUS, 0

    def quiet(self, now_s: float) -> bool:
        """True when no sample has continued the timeline for ``max_gap_periods`` periods."""
        return now_s - self.last_accepted_s > self.max_gap_periods * self.dt_ns * 1e-9

    def _accept(self, key: int, now_s: float, action: str, lost: int) -> tuple[str, int]:
        self.last_key, self.last_accepted_s = key, now_s
        return action, lost


@dataclass
class Freshness:
    """Late samples: handled ``limit_s`` later, after their publication, than the promptest
    sample of the last ``window_s`` (both on the receiver's wall clock)."""

    limit_s: float
    window_s: float = 2.0
    _best: collections.deque = field(default_factory=collections.deque)  # (time, delay) rising

    def late(self, delay_s: float, now_s: float) -> bool:
        """Record a sample handled ``delay_s`` after its source timestamp, at ``now_s``; True
        when it is late (a sliding-window minimum: O(1) per sample on average)."""
        best = self._best
        while best and best[-1][1] >= delay_s:
            best.pop()
        best.append((now_s, delay_s))
        while now_s - best[0][0] > self.window_s:
            best.popleft()
        return delay_s - best[0][1] > self.limit_s
