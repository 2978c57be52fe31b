"""Timing of a periodic control cycle, for diagnostics: rate, jitter, overruns.

A cycle is *late* (an overrun) when it starts more than half a period late (the interval
since the previous start exceeds 1.5 periods) or its own work takes longer than a
period: the one definition, for the diagnostics, the drills and the benchmark. Counts
are cumulative; rate, late cycles and the worst interval and work time are over the
current window (reset by :meth:`window`), so a diagnostics callback reports the last
second.
"""
from __future__ import annotations


class CycleMonitor:
    def __init__(self, period: float):
        self.period = period
        self.cycles = 0
        self.overruns = 0
        self._last_start: float | None = None
        self._w_count = 0
        self._w_first: float | None = None
        self._w_last: float | None = None
        self._w_max_interval = 0.0
        self._w_max_work = 0.0
        self._w_late = 0

    def restart(self) -> None:
        """The cycle stopped on purpose (no input to act on): the next cycle's interval
        is not counted as late."""
        self._last_start = None

    def record(self, start: float, end: float) -> bool:
        """One cycle's start and end times (s, monotonic); True if it overran."""
        interval = start - self._last_start if self._last_start is not None else self.period
        self._last_start = start
        work = max(0.0, end - start)
        over = interval > 1.5 * self.period or work > self.period
        self.cycles += 1
        self.overruns += over
        self._w_late += over
        self._w_count += 1
        self._w_first = start if self._w_first is None else self._w_first
        self._w_last = start
        self._w_max_interval = max(self._w_max_interval, interval)
        self._w_max_work = max(self._w_max_work, work)
        return over

    def window(self) -> dict:
        """Rate (Hz), worst interval and work time (ms) since the last call; then resets."""
        rate = 0.0
        if self._w_count >= 2 and self._w_last > self._w_first:
            rate = (self._w_count - 1) / (self._w_last - self._w_first)
        out = {'rate_hz': rate, 'max_interval_ms': self._w_max_interval * 1e3,
               'max_work_ms': self._w_max_work * 1e3, 'cycles': self.cycles,
               'overruns': self.overruns, 'late': self._w_late}
        self._w_count, self._w_first, self._w_last = 0, None, None
        self._w_max_interval = self._w_max_work = 0.0
        self._w_late = 0
        return out


def latency_summary(values) -> dict:
    """count, median, 99th percentile and maximum (ms) of durations given in seconds;
    the one definition of these figures for diagnostics, drills and the benchmark."""
    v = sorted(values)
    if not v:
        return {'count': 0, 'median_ms': 0.0, 'p99_ms': 0.0, 'max_ms': 0.0}
    return {'count': len(v), 'median_ms': 1e3 * v[len(v) // 2],
            'p99_ms': 1e3 * v[min(len(v) - 1, int(0.99 * len(v)))], 'max_ms': 1e3 * v[-1]}


class LatencyWindow:
    """Latencies of incoming stamped messages (receive time - header stamp, s) over a
    diagnostics window: the middleware's hop, as the receiving node sees it."""

    def __init__(self, capacity: int = 2000):
        self.capacity = capacity
        self._values: list[float] = []

    def add(self, latency: float) -> None:
        if len(self._values) < self.capacity:
            self._values.append(latency)

    def window(self) -> dict:
        """:func:`latency_summary` since the last call; then resets."""
        v, self._values = self._values, []
        return latency_summary(v)
