"""The virtual rig's clock: wall-clock deadlines every sample period, and how late each tick
started.

A tick k is due at t0 + k period (time.monotonic). Waiting for it, the rig keeps receiving:
`wait(k, poll)` calls `poll(timeout)` (receive for up to `timeout` s, return early when a
message came) until the deadline -- blocking in `poll` until `spin` s before it, then polling
with timeout 0, because a blocking wait on this machine's timers overshoots by tens of
microseconds. A tick that starts late is never skipped: the rig simulates every sample, so
after a stall it catches up tick after tick (the host then misses those samples' commands).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

SPIN = 2e-4  # s: the last part of a wait spent polling instead of blocking
OVERRUN = 0.5  # a tick starting this many periods late or more is a deadline overrun
_BIN = 1e-5  # s: the lateness histogram's bin (10 us) ...
_BINS = 2000  # ... up to 20 ms; later ticks land in the last bin (the maximum is kept apart)


class TickStats:
    """How late the ticks started against their deadlines: count, overruns (>= OVERRUN
    periods late), mean and maximum [s], and a 10 us histogram for percentiles."""

    def __init__(self, period: float):
        self.period = period
        self.n = 0
        self.overruns = 0
        self.total = 0.0
        self.max = 0.0
        self._hist = np.zeros(_BINS, dtype=np.int64)

    def add(self, late: float) -> None:
        late = max(late, 0.0)
        self.n += 1
        self.total += late
        self.max = max(self.max, late)
        self.overruns += late >= OVERRUN * self.period
        self._hist[min(int(late / _BIN), _BINS - 1)] += 1

    def percentile(self, q: float) -> float:
        """The q-th percentile (0..100) of the lateness [s], to the bin's upper edge."""
        if self.n == 0:
            return 0.0
        i = int(np.searchsorted(np.cumsum(self._hist), q / 100 * self.n))
        return min((i + 1) * _BIN, self.max)

    def as_dict(self) -> dict:
        """The figures in microseconds (JSON-friendly)."""
        return {
            "ticks": self.n,
            "overruns": self.overruns,
            "overrun_threshold_us": round(OVERRUN * self.period * 1e6),
            "late_mean_us": round(1e6 * self.total / self.n, 1) if self.n else 0.0,
            "late_p99_us": round(1e6 * self.percentile(99), 1),
            "late_p999_us": round(1e6 * self.percentile(99.9), 1),
            "late_max_us": round(1e6 * self.max, 1),
        }


class RealTimeClock:
    """Deadlines t0 + k period [s, time.monotonic]; `start(k)` anchors tick k at now."""

    def __init__(self, period: float, spin: float = SPIN):
        self.period = period
        self.spin = spin
        self.t0 = time.monotonic()
        self.stats = TickStats(period)

    def start(self, k: int = 0) -> None:
        """Tick k is due now (a lockstep rig that falls back to real time resumes at k)."""
        self.t0 = time.monotonic() - k * self.period

    def deadline(self, k: int) -> float:
        return self.t0 + k * self.period

    def wait(self, k: int, poll: Callable[[float], None]) -> float:
        """Receive (`poll`) until tick k is due; -> how late the tick starts [s] (recorded).
        Pending input is always taken, even by a tick that is already late."""
        due = self.deadline(k)
        while True:
            left = due - time.monotonic()
            if left <= 0:
                break
            poll(left - self.spin if left > self.spin else 0.0)
        poll(0.0)
        late = time.monotonic() - due
        self.stats.add(late)
        return late
