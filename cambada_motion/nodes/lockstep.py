"""Lockstep simulated time: a node that runs only when the clock driver says so.

With ``lockstep: true`` (and ``use_sim_time: true``) a node's timers and message
callbacks run in *rounds* that the clock driver (:mod:`cambada_motion.tools.harness.clock`) starts
on ``/lockstep_round``. A round names the time t, the nodes that run in it, and how many
messages have been published on each topic so far. A node named in it waits until it
has taken that many on each topic it reads, then

1. sets its clock to t,
2. runs every timer due at or before t (in the order they are due, then made),
3. runs the callbacks of the messages it has taken up to those counts, sorted by topic
   (each topic's messages in their order; one published in this same round, by a node
   running beside it, waits for its next round), and
4. reports on ``/lockstep``: the round, how many messages it has published per topic,
   and when its next timer is due.

Messages are taken at once but handled only in a round, in a fixed order, not in the
order the middleware delivered them: two runs handle the same messages in the same order.
Timers are the node's own (:class:`VirtualTimer`), so nothing in the control path reads
the wall clock. Without ``lockstep`` the class is rclpy's Node. Design: docs/simulated-time.md.
"""
from __future__ import annotations

import inspect
import json
import threading
import time
import traceback
import weakref
from typing import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time

import msg_defs

from .params import Param

LOCKSTEP = Param('lockstep', False, 'Run in lockstep with a clock driver (with use_sim_time: '
                 'timers and callbacks run in the rounds it starts on /clock, and the node '
                 'reports what it took and published on /lockstep; docs/simulated-time.md); '
                 'false = the usual timers on the node\'s clock (wall or /clock); per run',
                 read_only=True, per_robot=True)


#: s of standing simulated time (use_sim_time, no lockstep) before a node says so.
CLOCK_SILENCE = 3.0

#: The driver's own topics: never counted.
_UNCOUNTED = (msg_defs.LOCKSTEP.name, msg_defs.LOCKSTEP_ROUND.name, msg_defs.CLOCK.name)


def _takes_info(callback) -> bool:
    """A subscription callback that wants (message, message info), as rclpy decides it."""
    try:
        inspect.signature(callback).bind(object())
        return False
    except TypeError:
        return True


class VirtualTimer:
    """A timer of a lockstep node: due times on the simulated clock, fired by the round.

    The part of rclpy's Timer the nodes use: cancel, reset, is_canceled,
    time_until_next_call, timer_period_ns, callback."""

    def __init__(self, owner: 'LockstepNode', period_ns: int, callback: Callable, seq: int):
        self._owner = owner
        self.timer_period_ns = period_ns
        self.callback = callback
        self.seq = seq
        self.due_ns = owner._now_ns() + period_ns
        self._canceled = False

    def cancel(self) -> None:
        self._canceled = True

    def is_canceled(self) -> bool:
        return self._canceled

    def reset(self) -> None:
        self._canceled = False
        self.due_ns = self._owner._now_ns() + self.timer_period_ns

    def time_until_next_call(self) -> int | None:
        return None if self._canceled else self.due_ns - self._owner._now_ns()

    def destroy(self) -> None:
        self._owner._virtual_timers.pop(self.seq, None)


class LockstepNode(Node):
    """rclpy's Node; after :meth:`setup_lockstep` with ``enabled``, a lockstep node (module
    doc). ``observer``: the clock driver's own node (the experiment's probe and recorder):
    its callbacks run at once and it does not report, but its counts are kept the same
    way, for the driver to read."""

    _lockstep = False
    _observer = False

    def setup_lockstep(self, enabled: bool, observer: bool = False,
                       on_change: Callable[[], None] | None = None) -> None:
        """Call before the node makes its publishers, subscriptions and timers. Not
        enabled but with ``use_sim_time``: the node runs from another program's /clock
        (a simulator's) and says so when none comes (:meth:`_watch_clock`)."""
        if not enabled:
            if not observer and self.get_parameter('use_sim_time').value:
                self._clock_seen, self._clock_since = None, time.monotonic()
                self._clock_silent = False
                self._clock_diag = None
                self.create_timer(1.0, self._watch_clock,
                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
            return
        if not observer and not self.get_parameter('use_sim_time').value:
            from ..process import StartupError
            raise StartupError('lockstep needs use_sim_time: true', self.get_name())
        self._lockstep, self._observer = True, observer
        self._lock = threading.Lock()
        self._virtual_timers: dict[int, VirtualTimer] = {}
        self._seq = 0
        self._pending: list[tuple[str, int, Callable, object]] = []
        self.taken: dict[str, list[int]] = {}    # topic -> per subscription
        self.published: dict[str, list] = {}     # topic -> [count, publisher]
        self._held: set = set()      # futures the clock waits for (:meth:`hold`)
        self._on_change = on_change
        self._round_id = 0           # the last round run
        self._waiting = None         # a round waiting for its messages
        self._running: list = []     # the nodes the round under way runs
        self._apart: list[tuple[str, Callable]] = []    # calls for :meth:`apart_from`
        self._name = self.get_fully_qualified_name()
        self._quoted = json.dumps(self._name)
        if not observer:
            self._report_pub = msg_defs.LOCKSTEP.publisher(self)
            msg_defs.LOCKSTEP_ROUND.subscription(self, self._on_round)

    def hold(self, future) -> None:
        """In lockstep, the clock waits until ``future`` is done (a parameter set on
        another node, a worker's warm-up): the node reports itself busy, and reports again
        when it is done. Without lockstep, nothing."""
        if not self._lockstep or future.done():
            return
        with self._lock:
            self._held.add(future)
        future.add_done_callback(self._release)

    def apart_from(self, node: str, call: Callable[[], None]) -> None:
        """Runs ``call`` (a request to the services of ``node``, a node name relative to
        this node's namespace) now; in lockstep, at the end of the first round from this
        one on that does not run ``node``. A service is served as it comes, not in a round:
        a request that comes while ``node`` runs a round takes effect before or after that
        round's work as the machine's timing has it."""
        if not self._lockstep:
            call()
            return
        ns = self.get_namespace().rstrip('/')
        self._apart.append((f'{ns}/{node}', call))

    def _release(self, future) -> None:
        with self._lock:
            self._held.discard(future)
        self._report()

    def _watch_clock(self) -> None:
        """Once a (wall) second with use_sim_time: simulated time that has not moved for
        CLOCK_SILENCE s (no /clock yet, or it stopped) is a WARN in the log (once) and on
        /diagnostics (every second, as the node's own timers wait for the clock too)."""
        now = self._now_ns()
        if now != self._clock_seen:
            if self._clock_silent:
                self.get_logger().info(f'/clock runs again (t = {now * 1e-9:.3f} s)')
            self._clock_seen, self._clock_since, self._clock_silent = now, time.monotonic(), False
            return
        silent = time.monotonic() - self._clock_since
        if silent < CLOCK_SILENCE:
            return
        text = ('use_sim_time is true and no /clock has come: the node waits for simulated '
                'time (start the simulator, or set use_sim_time false)' if now == 0 else
                f'simulated time has stood at {now * 1e-9:.3f} s for {silent:.0f} s: '
                '/clock stopped')
        if not self._clock_silent:
            self.get_logger().warning(text)
            self._clock_silent = True
        if self._clock_diag is None:
            self._clock_diag = msg_defs.DIAGNOSTICS.publisher(self)
        from diagnostic_msgs.msg import DiagnosticStatus

        from .diagnostics import diagnostic
        self._clock_diag.publish(diagnostic(self, DiagnosticStatus.WARN, text,
                                            {'sim_time_s': f'{now * 1e-9:.3f}',
                                             'clock_silent_s': f'{silent:.1f}'}))

    @property
    def lockstep(self) -> bool:
        return self._lockstep

    def work_time(self) -> float:
        """The clock a cycle's work is timed with (overrun monitors): the wall clock, or
        in lockstep the simulated one (on which work takes no time)."""
        return self._now_ns() * 1e-9 if self._lockstep else time.monotonic()

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # --- what the node makes ----------------------------------------------------------
    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        if not self._lockstep or self._observer:
            return super().create_timer(timer_period_sec, callback, *args, **kwargs)
        self._seq += 1
        t = VirtualTimer(self, round(timer_period_sec * 1e9), callback, self._seq)
        self._virtual_timers[t.seq] = t
        return t

    def destroy_timer(self, timer) -> bool:
        if isinstance(timer, VirtualTimer):
            timer.destroy()
            return True
        # rclpy's callback group keeps a weak reference to every timer it was given, dead
        # or alive, for ever (hwcomm makes a timer per cmd_vel)
        timer.callback_group.entities.discard(weakref.ref(timer))
        return super().destroy_timer(timer)

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        if self._lockstep and topic not in _UNCOUNTED:
            entry = self.published.setdefault(self.resolve_topic_name(topic), [0, pub])
            publish = pub.publish

            def counted(msg):
                with self._lock:
                    entry[0] += 1
                publish(msg)
            pub.publish = counted
        return pub

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        if not self._lockstep or topic in _UNCOUNTED:
            return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)
        name = self.resolve_topic_name(topic)
        with self._lock:
            counts = self.taken.setdefault(name, [])
            index = len(counts)
            counts.append(0)

        def handle(*args):     # the message (and its info, if the callback takes it)
            with self._lock:
                counts[index] += 1
                if not self._observer:
                    self._pending.append((name, counts[index], callback, args))
            if self._observer:
                callback(*args)
                if self._on_change is not None:
                    self._on_change()
            elif self._waiting is not None:
                self._try_round()
        if _takes_info(callback):    # rclpy tells the two kinds apart by the signature
            def take(msg, info):
                handle(msg, info)
        else:
            def take(msg):
                handle(msg)
        return super().create_subscription(msg_type, topic, take, qos_profile, **kwargs)

    # --- the round ----------------------------------------------------------------------
    def _on_round(self, msg) -> None:
        if self._quoted not in msg.data:    # not named: nothing to parse
            return
        r = json.loads(msg.data)
        if self._name in r['run']:
            self._waiting = r
            self._try_round()

    def _try_round(self) -> None:
        """Runs the waiting round once every message it counts has been taken."""
        r = self._waiting
        targets = r['targets']
        with self._lock:
            for topic, counts in self.taken.items():
                want = targets.get(topic, 0)
                if any(n < want for n in counts):
                    return
        self._waiting = None
        self._running = r['run']
        self._round(r['round'], r['t'], targets)

    def _round(self, round_id: int, t_ns: int, targets: dict | None = None) -> None:
        """One round at the driver's time (module doc)."""
        self.get_clock().set_ros_time_override(Time(nanoseconds=t_ns, clock_type=ClockType.ROS_TIME))
        while True:       # due timers, earliest first (one firing each: a late one skips)
            due = [t for t in self._virtual_timers.values()
                   if not t.is_canceled() and t.due_ns <= t_ns]
            if not due:
                break
            timer = min(due, key=lambda t: (t.due_ns, t.seq))
            period = max(timer.timer_period_ns, 1)     # a 0-period timer: once an instant
            timer.due_ns += ((t_ns - timer.due_ns) // period + 1) * period
            self._call(timer.callback)
        with self._lock:     # a message published in this same round waits for the next
            pending, later = [], []
            for p in self._pending:
                (pending if targets is None or p[1] <= targets.get(p[0], 0) else later).append(p)
            self._pending = later
        for _, _, callback, args in sorted(pending, key=lambda p: (p[0], p[1])):
            self._call(callback, *args)
        calls, self._apart = self._apart, []     # the requests to nodes not in this round
        for node, call in calls:
            if node in self._running:
                self._apart.append((node, call))
            else:
                self._call(call)
        self._round_id = round_id
        self._report(matched=t_ns == 0)

    def _call(self, callback, *args) -> None:
        try:
            callback(*args)
        except Exception:     # as main_for does: log it, the node goes on
            self.get_logger().error('callback failed, node goes on:\n' + traceback.format_exc())

    def counts(self, matched: bool = False) -> dict:
        """This node's state: the last round run, its clock, its next timer due, busy,
        the messages taken per topic (per subscription) and published per topic (with
        ``matched``, also the readers each publisher matches: the start's check)."""
        with self._lock:
            timers = [t.due_ns for t in self._virtual_timers.values() if not t.is_canceled()]
            out = {'node': self._name, 'round': self._round_id, 't': self._now_ns(),
                   'next': min(timers) if timers else None,
                   'busy': bool(self._held),
                   'sub': {k: list(v) for k, v in self.taken.items()},
                   'pub': {k: n for k, (n, _) in self.published.items()}}
            if matched:
                out['matched'] = {k: p.get_subscription_count()
                                  for k, (_, p) in self.published.items()}
            return out

    def _report(self, matched: bool = False) -> None:
        m = msg_defs.LOCKSTEP.type()
        m.data = json.dumps(self.counts(matched), separators=(',', ':'))
        self._report_pub.publish(m)
