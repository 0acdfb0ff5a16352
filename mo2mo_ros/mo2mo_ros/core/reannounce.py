"""When a lockstep robot re-announces a state that has not been answered (ROS-free).

A lost message costs one re-announcement after `base` [s] of wall time. A state still unanswered
after that is re-announced at doubling intervals, and the first interval is never shorter than
RTT_FACTOR times the loop's round trip (state published -> its answer -> next state published) as
measured on this machine now: on a machine that runs a period in 14 ms, a 5 ms re-announcement
fires before the answer can come, each one relayed and answered again, and that extra traffic
slows the loop further. The interval never exceeds `ceiling` [s], so a lost message is always
repaired in time:

    interval(n) = min(ceiling, max(base, RTT_FACTOR * round_trip) * 2**n)

n: re-announcements of this state so far; round_trip: the EWMA (weight EWMA_WEIGHT) of the wall
time between advances, taken only over periods answered without a re-announcement (Karn's rule,
as TCP times its retransmissions: a period that waited for a repair would lengthen the estimate,
the estimate the waits, and so on), each sample clipped to `ceiling` (a pause is not a period).
"""
from __future__ import annotations

#: the first re-announcement waits at least this many of the loop's recent periods
RTT_FACTOR = 3.0
#: weight of the newest period in the moving average
EWMA_WEIGHT = 0.05


class Reannouncer:
    """Tracks one robot's lockstep state: advanced(now) on each new state, due(now, published)
    to ask whether to re-announce it (published: when it was last published), announced() when
    it was."""

    def __init__(self, base: float, ceiling: float):
        if not 0 < base <= ceiling:
            raise ValueError(f're-announcement base {base} s must be > 0 and <= ceiling {ceiling} s')
        self.base, self.ceiling = base, ceiling
        self.round_trip = 0.0           # [s] moving average of an unrepaired period's wall time
        self.count = 0                  # re-announcements of the current state
        self.total = 0                  # re-announcements in all
        self.last_advance: float | None = None

    def interval(self) -> float:
        """[s] how long after the last announcement the next re-announcement is due."""
        first = max(self.base, RTT_FACTOR * self.round_trip)
        return min(self.ceiling, first * 2.0 ** min(self.count, 30))

    def advanced(self, now: float) -> None:
        """A new state was published (the loop advanced) at `now` [s, monotonic]."""
        if self.last_advance is not None and self.count == 0:
            gap = min(now - self.last_advance, self.ceiling)
            self.round_trip += EWMA_WEIGHT * (gap - self.round_trip)
        self.last_advance = now
        self.count = 0

    def due(self, now: float, published: float) -> bool:
        return now - published >= self.interval()

    def announced(self) -> None:
        """The current state was re-announced."""
        self.count += 1
        self.total += 1
