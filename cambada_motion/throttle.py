"""Throttled log lines that cost next to nothing when they are held back.

rclpy's own throttle (a logger call's ``throttle_duration_sec``) decides only
after it has identified the calling line (``inspect`` and ``os.path.realpath`` on every
call): about 0.5 ms per call on the 2-core test machine (2026-12-17), held back or not.
A flood of bad messages, or a run of late control cycles, then pays that on every
message or cycle, just when time is short. :class:`ThrottledLog` decides first, with
one clock read, and calls the logger only for a line that is written.
"""
from __future__ import annotations

import time
from typing import Callable


class ThrottledLog:
    """At most one line per ``key`` every ``period`` seconds (steady clock, as rclpy's
    throttle), through ``logger`` (an rclpy logger, or anything with debug/info/
    warning/error methods)."""

    def __init__(self, logger, clock: Callable[[], float] = time.monotonic):
        self._logger = logger
        self._clock = clock
        self._last: dict[str, float] = {}

    def _log(self, level: str, key: str, message, period: float) -> bool:
        """Writes ``message`` (a string, or a callable that makes it, so a held-back line
        is not even formatted) unless ``key`` wrote less than ``period`` s ago; True if
        it was written."""
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < period:
            return False
        self._last[key] = now
        getattr(self._logger, level)(message() if callable(message) else message)
        return True

    def info(self, key: str, message, period: float = 1.0) -> bool:
        return self._log('info', key, message, period)

    def warning(self, key: str, message, period: float = 1.0) -> bool:
        return self._log('warning', key, message, period)

    def error(self, key: str, message, period: float = 1.0) -> bool:
        return self._log('error', key, message, period)
