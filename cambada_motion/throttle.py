"""Throttled log lines that cost next to nothing when they are held back.

rclpy's own throttle (a logger call's ``throttle_duration_sec``) decides only
after it has identified the calling line (``inspect`` and ``os.path.realpath`` on every
call), held back or not.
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

    def _due(self, key: str, period: float) -> bool:
        """True (and the time noted) if ``key`` wrote no line in the last ``period`` s."""
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < period:
            return False
        self._last[key] = now
        return True

    # ``message``: a string, or a callable that makes it (a held-back line is not even
    # formatted). Each level calls the logger from a line of its own: rclpy refuses one
    # calling line that logs at two severities ("Logger severity cannot be changed
    # between calls"), which would end the node.

    def info(self, key: str, message, period: float = 1.0) -> bool:
        if not self._due(key, period):
            return False
        self._logger.info(message() if callable(message) else message)
        return True

    def warning(self, key: str, message, period: float = 1.0) -> bool:
        if not self._due(key, period):
            return False
        self._logger.warning(message() if callable(message) else message)
        return True

    def error(self, key: str, message, period: float = 1.0) -> bool:
        if not self._due(key, period):
            return False
        self._logger.error(message() if callable(message) else message)
        return True
