"""The lockstep clock driver: simulated time that advances only when the graph is quiet.

It runs in the experiment's process, on the probe's node (an observer: its subscriptions
and the recorder's are counted, see :class:`~cambada_motion.nodes.lockstep.LockstepNode`).
At each instant it publishes ``/clock`` (for other programs) and starts rounds on
``/lockstep_round``: each names the nodes that have something to do (a timer due, or
messages not yet handled: :func:`needs_round`) and the messages published so far; a
round is over when each of them has reported it and the observer has taken every message.
When no node has anything left at the instant, the clock moves to the earliest timer due
anywhere. Work a node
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


def behind(reader: dict, totals: dict[str, int]) -> str | None:
    """Why ``reader`` (a node's counts) has not taken every message of ``totals`` (messages
    published per topic) on the topics it reads; None if it has."""
    for topic, counts in reader['sub'].items():
        want = totals.get(topic, 0)
        for n in counts:
            if n < want:
                return f"{reader['node']} has taken {n} of the {want} messages on {topic}"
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
        for topic, matched in r.get('matched', {}).items():
            if matched < readers.get(topic, 0):
                return f"{r['node']}'s {topic} matches {matched} of {readers[topic]} readers"
    return None


def needs_round(report: dict, t_ns: int, totals: dict[str, int], ran: dict[str, int]) -> bool:
    """A node runs at ``t_ns`` if a timer of its is due, or a topic it reads has messages
    beyond those counted in the last round it ran (``ran``)."""
    if report['next'] is not None and report['next'] <= t_ns:
        return True
    return any(totals.get(topic, 0) > ran.get(topic, 0) for topic in report['sub'])


class LockstepDriver:
    """Drives simulated time for the lockstep nodes ``nodes`` (fully qualified names).

    :meth:`start` waits (wall clock) until they run and are connected; then
    :meth:`run_until` / :meth:`sleep` advance simulated time. ``stall`` s of wall time
    without any progress is an error (a node died or hangs)."""

    def __init__(self, observer, nodes: Iterable[str], stall: float = 30.0,
                 observers: Iterable = ()):
        self.node = observer
        #: every observer node (a probe per robot of a team): counted as the first
        self.observers = [observer] + [o for o in observers if o is not observer]
        self.expected = sorted(set(nodes))
        self.stall = stall
        self.t_ns = 0
        self.round_id = 0
        self.instants = 0
        self.rounds = 0
        self.reports: dict[str, dict] = {}
        self._ran: dict[str, dict[str, int]] = {}    # node -> the targets of its last round
        self._cond = threading.Condition()
        self._round_pub = msg_defs.LOCKSTEP_ROUND.publisher(observer)
        self._clock_pub = msg_defs.CLOCK.publisher(observer)
        self._clock_checked = -float('inf')
        self._clock_readers = True
        msg_defs.LOCKSTEP.subscription(observer, self._on_report)
        for o in self.observers:
            o._on_change = self._notify
        self._wall_start: float | None = None
        self._sim_start = 0

    # --- reports ------------------------------------------------------------------------
    def _on_report(self, msg) -> None:
        r = json.loads(msg.data)
        with self._cond:
            old = self.reports.get(r['node'])
            if old is None or r['round'] >= old['round']:
                self.reports[r['node']] = r
            self._cond.notify_all()

    def _notify(self) -> None:
        with self._cond:
            self._cond.notify_all()

    def published(self) -> dict[str, int]:
        """Messages published so far per topic, by the nodes and the observer."""
        totals: dict[str, int] = {}
        for r in [self.reports[n] for n in self.expected if n in self.reports] + \
                [o.counts() for o in self.observers]:
            for topic, n in r['pub'].items():
                totals[topic] = totals.get(topic, 0) + n
        return totals

    def _done(self, run) -> str | None:
        for n in run:
            r = self.reports.get(n)
            if r is None or r['round'] < self.round_id:
                return f'{n} has not run round {self.round_id}'
            if r['busy']:      # waiting for a future of its (LockstepNode.hold)
                return f'{n} is busy'
        totals = self.published()
        for o in self.observers:
            why = behind(o.counts(), totals)
            if why:
                return why
        return None

    def _wait(self, why: Callable[[], str | None], timeout: float | None = None) -> str | None:
        """Waits until ``why()`` is None; returns the last reason if ``timeout`` passed."""
        limit = self.stall if timeout is None else timeout
        with self._cond:
            while True:
                reason = why()
                if reason is None:
                    return None
                waited = 0.0
                while not self._cond.wait(min(0.5, limit - waited)):
                    waited += 0.5
                    if not self.node.context.ok():      # Ctrl-C (rclpy's handler)
                        raise KeyboardInterrupt('lockstep: the context was shut down')
                    if waited >= limit:
                        if timeout is not None:
                            return reason
                        raise RuntimeError(f'lockstep: no progress for {self.stall:.0f} s at '
                                           f't = {self.now():.3f} s: {reason}')

    # --- time ---------------------------------------------------------------------------
    def now(self) -> float:
        return self.t_ns * 1e-9

    def _round(self, run: list[str]) -> None:
        """Starts a round of ``run`` at the current instant and waits until it is over (and
        the observer has taken everything published)."""
        self.round_id += 1
        self.rounds += 1
        totals = self.published()
        for n in run:
            self._ran[n] = totals
        m = msg_defs.LOCKSTEP_ROUND.type()
        m.data = json.dumps({'round': self.round_id, 't': self.t_ns, 'run': run,
                             'targets': totals}, separators=(',', ':'))
        self._round_pub.publish(m)
        self._wait(lambda: self._done(run))

    def start(self, timeout: float = 60.0) -> None:
        """Rounds at t = 0 (nothing is due) until every node has answered, every publisher
        is matched to every reader and no node is busy (the optimiser's warm-up)."""
        deadline = time.monotonic() + timeout
        reason = 'not started'

        def ready():
            missing = [n for n in self.expected
                       if self.reports.get(n, {}).get('round', 0) < self.round_id]
            if missing:
                return f'no answer from {", ".join(missing)}'
            busy = [n for n in self.expected if self.reports[n]['busy']]
            return f'{busy[0]} is busy' if busy else unmatched(
                [self.reports[n] for n in self.expected]
                + [o.counts(matched=True) for o in self.observers])
        while time.monotonic() < deadline:
            self.round_id += 1
            m = msg_defs.LOCKSTEP_ROUND.type()
            m.data = json.dumps({'round': self.round_id, 't': 0, 'run': self.expected,
                                 'targets': {}})
            self._round_pub.publish(m)
            reason = self._wait(ready, 0.05)
            if reason is None:
                self._wall_start, self._sim_start = time.monotonic(), self.t_ns
                self.rounds = self.instants = 0
                return
        raise RuntimeError(f'lockstep: the graph did not come up in {timeout:.0f} s: {reason}')

    def advance(self, until_ns: int) -> None:
        """Every round due at the current instant, then the clock to the earliest timer
        due (at most ``until_ns``)."""
        if self._others_on_clock():         # for other programs (RViz, a bag)
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(self.t_ns, 1_000_000_000)
            self._clock_pub.publish(c)
        while True:
            totals = self.published()
            run = [n for n in self.expected
                   if needs_round(self.reports[n], self.t_ns, totals, self._ran.get(n, {}))]
            if not run:
                break
            self._round(run)
        self.instants += 1
        due = [self.reports[n]['next'] for n in self.expected
               if self.reports[n]['next'] is not None]
        nxt = min(due) if due else until_ns
        self.t_ns = max(min(nxt, until_ns), self.t_ns + 1)

    def _others_on_clock(self) -> bool:
        """Whether a reader of /clock other than the lockstep nodes (which take the time
        from the rounds) is there: checked once a wall second."""
        now = time.monotonic()
        if now - self._clock_checked >= 1.0:
            self._clock_checked = now
            ours = set(self.expected)
            self._clock_readers = any(
                f"{i.node_namespace.rstrip('/')}/{i.node_name}" not in ours
                for i in self.node.get_subscriptions_info_by_topic(self._clock_pub.topic_name))
        return self._clock_readers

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

    def stats(self) -> dict:
        """The run so far: its speed, simulated seconds, instants and rounds."""
        sim = (self.t_ns - self._sim_start) * 1e-9
        return {'sim_speed': self.speed(), 'sim_seconds': sim, 'sim_instants': self.instants,
                'sim_rounds': self.rounds}

    def speed(self) -> float | None:
        """Simulated seconds per wall second since :meth:`start`."""
        if self._wall_start is None:
            return None
        wall = time.monotonic() - self._wall_start
        return (self.t_ns - self._sim_start) * 1e-9 / wall if wall > 0 else None
