"""The lockstep clock driver: simulated time that advances only when the graph is quiet.

It runs in the experiment's process, on the probe's node (an observer: its subscriptions
and the recorder's are counted, see :class:`~cambada_motion.nodes.lockstep.LockstepNode`).
At each instant it starts rounds by publishing ``/clock``; a round is over when every
lockstep node has reported it and every message published so far has been taken by every
reader (:func:`unbalanced`). While a node has messages waiting it starts another round at
the same instant; then it moves the clock to the earliest timer due anywhere. Work a node
waits for (the plan optimiser's answer, due a fixed simulated time after it was asked
for) simply holds the round: the clock waits. Design: docs/simulated-time.md.
"""
from __future__ import annotations

import json
import threading
import time
from typing import Callable, Iterable

from rosgraph_msgs.msg import Clock

import msg_defs


def unbalanced(reports: Iterable[dict]) -> str | None:
    """Why the graph is not quiet yet: a reader that has not taken every message published
    on its topic by the reporting nodes (None: all delivered)."""
    reports = list(reports)
    published: dict[str, int] = {}
    for r in reports:
        for topic, (n, _) in r['pub'].items():
            published[topic] = published.get(topic, 0) + n
    for r in reports:
        for topic, counts in r['sub'].items():
            want = published.get(topic, 0)
            for n in counts:
                if n < want:
                    return f"{r['node']} has taken {n} of the {want} messages on {topic}"
    return None


def unmatched(reports: Iterable[dict]) -> str | None:
    """Why a message could still be lost: a publisher not yet matched to every reader of
    its topic among the reporting nodes (a volatile message before the match is lost)."""
    reports = list(reports)
    readers: dict[str, int] = {}
    for r in reports:
        for topic, counts in r['sub'].items():
            readers[topic] = readers.get(topic, 0) + len(counts)
    for r in reports:
        for topic, (_, matched) in r['pub'].items():
            if matched < readers.get(topic, 0):
                return f"{r['node']}'s {topic} matches {matched} of {readers[topic]} readers"
    return None


class LockstepDriver:
    """Drives ``/clock`` for the lockstep nodes ``nodes`` (fully qualified names).

    :meth:`start` waits (wall clock) until they run and are connected; then
    :meth:`run_until` / :meth:`sleep` advance simulated time. ``stall`` s of wall time
    without any progress is an error (a node died or hangs)."""

    def __init__(self, observer, nodes: Iterable[str], stall: float = 30.0):
        self.node = observer
        self.expected = set(nodes)
        self.stall = stall
        self.t_ns = 0
        self.step = 0
        self.instants = 0
        self.reports: dict[str, dict] = {}
        # the driver's round count minus each node's (a node misses the rounds sent
        # before it matched /clock): set at start
        self._offset: dict[str, int] = {}
        self._cond = threading.Condition()
        self._pub = msg_defs.LOCKSTEP_CLOCK.publisher(observer)
        msg_defs.LOCKSTEP.subscription(observer, self._on_report)
        observer._on_change = self._notify
        self._wall_start: float | None = None
        self._sim_start = 0

    # --- reports ------------------------------------------------------------------------
    def _on_report(self, msg) -> None:
        r = json.loads(msg.data)
        with self._cond:
            old = self.reports.get(r['node'])
            if old is None or r['seq'] > old['seq']:
                self.reports[r['node']] = r
            self._cond.notify_all()

    def _notify(self) -> None:
        with self._cond:
            self._cond.notify_all()

    def _all(self) -> list[dict]:
        return [r for n, r in self.reports.items() if n in self.expected] + [self.node.counts()]

    def _round_done(self) -> str | None:
        missing = self.expected - set(self.reports)
        if missing:
            return f'no report from {", ".join(sorted(missing))}'
        for n in self.expected:
            r = self.reports[n]
            if r['step'] + self._offset.get(n, 0) < self.step:
                return f'{n} has not run round {self.step}'
            if r['busy']:
                return f'{n} is busy'
        return unbalanced(self._all())

    def _wait(self, why: Callable[[], str | None], timeout: float | None = None) -> str | None:
        """Waits until ``why()`` is None; returns the last reason if ``timeout`` passed."""
        limit = self.stall if timeout is None else timeout
        with self._cond:
            while True:
                reason = why()
                if reason is None:
                    return None
                if not self._cond.wait(limit):
                    if timeout is not None:
                        return reason
                    raise RuntimeError(f'lockstep: no progress for {self.stall:.0f} s at '
                                       f't = {self.now():.3f} s: {reason}')

    # --- time ---------------------------------------------------------------------------
    def now(self) -> float:
        return self.t_ns * 1e-9

    def _publish(self) -> None:
        self.step += 1
        m = Clock()
        m.clock.sec, m.clock.nanosec = divmod(self.t_ns, 1_000_000_000)
        self._pub.publish(m)

    def start(self, timeout: float = 60.0) -> None:
        """Rounds at t = 0 (nothing is due) until every node has answered, every publisher
        is matched to every reader and no node is busy (the optimiser's warm-up); then,
        once the rounds sent meanwhile have landed, each node's count of rounds is
        aligned with the driver's."""
        deadline = time.monotonic() + timeout
        reason = 'not started'

        def ready():
            missing = self.expected - set(self.reports)
            if missing:
                return f'no report from {", ".join(sorted(missing))}'
            busy = [n for n in self.expected if self.reports[n]['busy']]
            return f'{busy[0]} is busy' if busy else unmatched(self._all())
        while time.monotonic() < deadline:
            self._publish()
            reason = self._wait(ready, 0.2)
            if reason is None:
                time.sleep(0.5)         # rounds still on their way land (a wall-clock wait)
                with self._cond:
                    self._offset = {n: self.step - self.reports[n]['step']
                                    for n in self.expected}
                self.round()
                self._wall_start, self._sim_start = time.monotonic(), self.t_ns
                return
        raise RuntimeError(f'lockstep: the graph did not come up in {timeout:.0f} s: {reason}')

    def round(self) -> None:
        """One round at the current instant: once everything sent so far has arrived (a
        goal the experiment just published too), /clock, then wait until it is over."""
        self._wait(lambda: unbalanced(self._all()))
        self._publish()
        self._wait(self._round_done)

    def advance(self, until_ns: int) -> None:
        """Every round due at the current instant, then the clock to the earliest timer
        due (at most ``until_ns``)."""
        self.round()
        while any(self.reports[n]['pending'] for n in self.expected):
            self.round()
        self.instants += 1
        due = [self.reports[n]['next'] for n in self.expected
               if self.reports[n]['next'] is not None]
        nxt = min(due) if due else until_ns
        self.t_ns = max(min(nxt, until_ns), self.t_ns + 1)

    def run_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Advances simulated time until ``condition()`` (checked between instants) or
        ``timeout`` simulated seconds have passed."""
        end = self.t_ns + round(timeout * 1e9)
        while True:
            if condition():
                return True
            if self.t_ns >= end:
                return False
            self.advance(end)

    def sleep(self, duration: float) -> None:
        self.run_until(lambda: False, duration)

    def speed(self) -> float | None:
        """Simulated seconds per wall second since :meth:`start`."""
        if self._wall_start is None:
            return None
        wall = time.monotonic() - self._wall_start
        return (self.t_ns - self._sim_start) * 1e-9 / wall if wall > 0 else None
