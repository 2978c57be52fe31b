"""The fault drills' harness: a graph with a probe (:class:`Drill`), what a drill returns
(:class:`DrillResult`), the stop bounds, the checks every drill shares, the messages the
drills inject, and the table of results."""
from __future__ import annotations

import math
import os
import signal
import time
from dataclasses import dataclass, field

import can

import msg_defs
from msg_defs.conversions import to_sec, to_stamp, yaw_to_quaternion

from ...can import WheelFrameCodec
from ...share import package_share_file
from ..harness.launcher import NODES, RobotGraph, node_values, robot
from ..harness.probe import Probe


def stop_bounds(path: str | None = None) -> dict:
    """The drills' stop bounds (s), from the params file ``path`` (default: the installed
    config): the timeouts and periods of the nodes, the delay and the braking time from
    the robot description, plus a margin of 0.25 s for a late cycle on a shared machine."""
    r = robot(path)
    agent, hwcomm = node_values('agent', path), node_values('hwcomm', path)
    braking = r.rim_speed / r.max_linear_accel          # v_max / a_max
    return {
        # odom_timeout + the agent's period + the actuation + braking + margin
        'stale_odom': agent['odom_timeout'] + agent['control_period'] + r.actuation_delay
        + hwcomm['cycle_period'] + braking + 0.25,
        # cmd_timeout + braking + the actuation and a cycle + margin
        'dead_agent': hwcomm['cmd_timeout'] + braking + r.actuation_delay
        + hwcomm['cycle_period'] + 0.25,
        # the motor boards' watchdog + the actuation + the last cycle
        'dead_hwcomm': r.motor_timeout + r.actuation_delay + 0.05,
        # zero from the next cycle, without the limiter: a cycle + the actuation + margin
        'emergency_stop': hwcomm['cycle_period'] + r.actuation_delay + 0.25,
        # zero once three sends in a row failed: three cycles + the actuation + margin
        'can_fault': 3 * hwcomm['cycle_period'] + r.actuation_delay + 0.25,
    }

GOAL = (6.0, 0.0, 0.0)
TRIGGER_SPEED = 1.5        # m/s: the fault comes once the robot is this fast
STOPPED = 0.01             # m/s: at rest below this
STARTUP = 30.0             # s
INJECTED_STAMP = 1.0       # s: the stamp of injected wheel setpoints and executed commands


@dataclass
class DrillResult:
    name: str
    fault: str
    measured: dict = field(default_factory=dict)
    checks: dict = field(default_factory=dict)
    exit_codes: dict = field(default_factory=dict)
    #: checks of a timing tail not judged, with the reason (the host withheld the CPU)
    unjudged: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(self.checks.values()) and all(c == 0 for c in self.exit_codes.values())

    def as_dict(self) -> dict:
        return {'name': self.name, 'fault': self.fault, 'ok': self.ok,
                'measured': self.measured, 'checks': self.checks,
                'unjudged': self.unjudged, 'exit_codes': self.exit_codes}

    def judge_tail(self, name: str, ok: bool, stolen: float | None) -> None:
        """A check on the rarest cycles (a p99): judged when the host gave the machine its
        CPU over the window (``stolen``, a fraction: :func:`cpu_stolen`), reported
        otherwise. A cycle's tail is then the host's: SCHED_FIFO orders the drill's own
        processes, not the hypervisor's."""
        if stolen is not None and stolen > STOLEN_LIMIT:
            self.unjudged[name] = f'the host withheld {100 * stolen:.0f} % of the CPU'
        else:
            self.checks[name] = ok


#: The largest share of the CPU time the host may withhold (steal) for a tail to be judged
STOLEN_LIMIT = 0.10


def cpu_ticks() -> tuple[int, int] | None:
    """(stolen, all) CPU ticks since boot (/proc/stat: the time a virtual machine's CPUs
    were ready but the host ran something else), or None where there is no such count."""
    try:
        with open('/proc/stat') as f:
            fields = [int(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7], sum(fields[:8])) if len(fields) >= 8 else None


def cpu_stolen(since: tuple[int, int] | None) -> float | None:
    """The share of the CPU time the host withheld since the :func:`cpu_ticks` mark."""
    now = cpu_ticks()
    if since is None or now is None or now[1] <= since[1]:
        return None
    return (now[0] - since[0]) / (now[1] - since[1])


def speed_of(odom) -> float:
    t = odom.twist.twist
    return math.hypot(t.linear.x, t.linear.y)


class Drill:
    """A graph, a probe and the measurements of one drill (a context manager)."""

    def __init__(self, result: DrillResult, base: str, domain_id: int, overrides=None,
                 nodes=NODES, remaps=None, relay_odom: bool = False, keep: int | None = None,
                 params: str | None = None):
        """``params``: the robot's params file (None: the installed config)."""
        self.result = result
        self.params = params
        self.dir = os.path.join(base, result.name)
        os.makedirs(self.dir, exist_ok=True)
        self.can_log = os.path.join(self.dir, 'frames.log')
        ov = {n: dict(v) for n, v in (overrides or {}).items()}
        if 'hwcomm' in nodes:
            ov.setdefault('hwcomm', {}).setdefault('can_log_file', self.can_log)
        rm = dict(remaps or {})
        if relay_odom:
            rm['fake_odometry'] = (f'{msg_defs.ODOM.name}:={msg_defs.ODOM_UNRELAYED.name}',)
        self.graph = RobotGraph(os.path.join(self.dir, 'logs'), domain_id=domain_id,
                                params=params,
                                overrides=ov, nodes=tuple(nodes), remaps=rm)
        self.nodes = tuple(nodes)
        self.relay_odom = relay_odom
        self.domain_id = domain_id
        self.stop_signal = signal.SIGINT
        self.keep = keep

    def __enter__(self) -> 'Drill':
        self.graph.start()
        try:
            return self._connect()
        except BaseException:
            self.graph.stop()
            raise

    def _connect(self) -> 'Drill':
        self.probe = Probe(f'drill_{self.result.name}', domain_id=self.domain_id,
                           topics=(msg_defs.GROUND_TRUTH, msg_defs.ODOM, msg_defs.CMD_VEL_EXECUTED,
                                   msg_defs.WHEEL_SETPOINTS, msg_defs.DIAGNOSTICS, msg_defs.PREDICTED_POSE),
                           keep=self.keep)
        self.odom_relay = (self.probe.relay(msg_defs.ODOM_UNRELAYED, msg_defs.ODOM) if self.relay_odom
                           else None)
        p = self.probe
        # The injection publishers, early, and matched by their readers before any fault.
        readers = ((msg_defs.GOAL_POSE, 'agent'), (msg_defs.ODOM, 'agent'), (msg_defs.CMD_VEL_EXECUTED, 'agent'),
                   (msg_defs.CMD_VEL, 'hwcomm'), (msg_defs.EMERGENCY_STOP, 'hwcomm'),
                   (msg_defs.WHEEL_SETPOINTS, 'fake_odometry'))
        wanted = [t for t, n in readers if n in self.nodes]
        for topic, _ in readers:
            p.advertise(topic)

        def up():
            ok = p.last(msg_defs.GROUND_TRUTH) is not None
            if 'hwcomm' in self.nodes:
                ok = ok and p.last(msg_defs.CMD_VEL_EXECUTED) is not None \
                    and p.node.count_subscribers(msg_defs.CMD_VEL.name) > 0
            if 'agent' in self.nodes:
                ok = ok and p.goal_subscribed() and p.last(msg_defs.ODOM) is not None
            return ok
        if not p.wait_for(lambda: up() and all(p.subscribers(t) for t in wanted), STARTUP):
            raise RuntimeError(f'{self.result.name}: the graph did not come up '
                               f'(logs in {self.graph.log_dir})')
        time.sleep(0.3)     # the readers' side of the match may trail the writers' count
        return self

    def __exit__(self, *exc) -> None:
        self.probe.close()
        self.result.exit_codes = self.graph.stop(self.stop_signal)

    # --- helpers ------------------------------------------------------------------------
    def now(self) -> float:
        return self.probe.node.get_clock().now().nanoseconds * 1e-9

    def speed(self) -> float:
        m = self.probe.last(msg_defs.GROUND_TRUTH)
        return speed_of(m) if m is not None else 0.0

    def pose(self) -> tuple[float, float]:
        p = self.probe.last(msg_defs.GROUND_TRUTH).pose.pose.position
        return p.x, p.y

    def go(self, goal=GOAL, timeout: float = 5.0) -> None:
        if not self.probe.send_goal(*goal, timeout=timeout):
            raise RuntimeError(f'{self.result.name}: the agent did not take the goal')

    def wait_fast(self, speed: float = TRIGGER_SPEED, timeout: float = 10.0) -> float:
        """Waits until the robot moves at ``speed``; returns the time (fault onset)."""
        if not self.probe.wait_for(lambda: self.speed() >= speed, timeout, period=0.005):
            raise RuntimeError(f'{self.result.name}: the robot never reached {speed} m/s')
        return self.now()

    def wait_at_rest(self, hold: float = 0.3, timeout: float = 5.0) -> bool:
        def rest():
            msgs = self.probe.get(msg_defs.GROUND_TRUTH)[-int(hold * 100):]
            return len(msgs) >= int(hold * 100) and all(speed_of(m) < STOPPED for m in msgs)
        return self.probe.wait_for(rest, timeout)

    def fault_at_speed(self, inject, bound: float | None = None,
                       check: str = 'stops_within_bound') -> float:
        """Drives to the goal, calls ``inject()`` at 1.5 m/s, waits for the robot to rest,
        and records the stop time and distance (and ``check``: stopped within ``bound`` s).
        Returns the fault's onset time."""
        self.go()
        t0 = self.wait_fast()
        inject()
        rest = self.wait_at_rest()
        stop, dist = self.stopping(t0)
        self.result.measured.update(stop_time_s=stop, stop_distance_m=dist)
        if bound is not None:
            self.result.measured['stop_bound_s'] = bound
            self.result.checks[check] = rest and stop is not None and stop <= bound
        return t0

    def stopping(self, t0: float) -> tuple[float | None, float]:
        """(time from t0 until the robot was at rest for good, distance travelled)."""
        msgs = [m for m in self.probe.get(msg_defs.GROUND_TRUTH) if to_sec(m.header.stamp) >= t0]
        if not msgs:
            return None, 0.0
        moving = [i for i, m in enumerate(msgs) if speed_of(m) >= STOPPED]
        if moving and moving[-1] == len(msgs) - 1:
            return None, 0.0
        k = moving[-1] + 1 if moving else 0
        pts = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in msgs[:k + 1]]
        dist = sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))
        return to_sec(msgs[k].header.stamp) - t0, dist

    def reaches(self, goal=GOAL, timeout: float = 15.0, tol: float = 0.02) -> bool:
        return self.probe.wait_for(
            lambda: math.dist(self.pose(), goal[:2]) < tol and self.speed() < STOPPED, timeout)

    def setpoints_finite(self) -> bool:
        """hwcomm's setpoints all finite (the drill's own injected ones, stamped
        ``INJECTED_STAMP``, which this probe hears too, left out)."""
        return all(math.isfinite(v) for m in self.probe.get(msg_defs.WHEEL_SETPOINTS)
                   if to_sec(m.header.stamp) > INJECTED_STAMP for v in m.velocity)

    def diag(self, node: str, key: str | None = None):
        return self.probe.diagnostic(node, key)

    def wait_diag(self, node: str, cond, timeout: float = 3.0) -> bool:
        return self.probe.wait_for(lambda: (st := self.diag(node)) is not None and cond(st),
                                   timeout)

    def can_frames(self) -> list[tuple[float, tuple[float, float, float], int]]:
        """(stamp, wheel speeds, Enable) of every frame hwcomm sent (after the stop)."""
        codec = WheelFrameCodec(package_share_file('config', 'cambada_wheels.dbc'))
        if not os.path.exists(self.can_log):
            return []
        out = []
        for f in can.LogReader(self.can_log):
            d = codec.decode(f.data)
            out.append((f.timestamp, codec.wheels(f.data), int(d['Enable'])))
        return out


def frames_checks(d: Drill, result: DrillResult, c: float | None = None) -> None:
    """Every CAN frame finite and within C (the robot description's); the last one
    motors-off."""
    c = robot(d.params).max_wheel_speed if c is None else c
    frames = d.can_frames()
    result.measured['can_frames'] = len(frames)
    result.checks['can_frames_finite_and_within_C'] = bool(frames) and all(
        math.isfinite(v) and abs(v) <= c + 0.01 for _, w, _ in frames for v in w)
    result.checks['last_can_frame_motors_off'] = bool(frames) and frames[-1][2] == 0 \
        and all(v == 0.0 for v in frames[-1][1])


def odom_msg(x: float, y: float, q=None, stamp: float = 0.0, frame: str = msg_defs.ODOM_FRAME):
    m = msg_defs.ODOM.type()
    m.header.stamp = to_stamp(stamp)
    m.header.frame_id = frame
    m.pose.pose.position.x, m.pose.pose.position.y = x, y
    m.pose.pose.orientation = q if q is not None else yaw_to_quaternion(0.0)
    return m


def goal_msg(x, y, q=None, frame=msg_defs.ODOM_FRAME):
    m = msg_defs.GOAL_POSE.type()
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y = x, y
    m.pose.orientation = q if q is not None else yaw_to_quaternion(0.0)
    return m


def twist_msg(vx, vy=0.0, w=0.0):
    m = msg_defs.CMD_VEL.type()
    m.linear.x, m.linear.y, m.angular.z = vx, vy, w
    return m


def executed_msg(vx, stamp):
    m = msg_defs.CMD_VEL_EXECUTED.type()
    m.header.stamp = to_stamp(stamp)
    m.twist.linear.x = vx
    return m


def rss_kib(pid: int) -> int:
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return 0


def _fmt(v) -> str:
    if isinstance(v, float):
        return f'{v:.3g}'
    if isinstance(v, dict):
        return '{' + ', '.join(f'{k}: {_fmt(x)}' for k, x in v.items()) + '}'
    return str(v)


def drill_table(results) -> str:
    """The drills as a markdown table: what was injected, every measurement, the checks."""
    lines = [f'{sum(r.ok for r in results)}/{len(results)} drills passed '
             '(stop = from the fault until the true speed stays below 1 cm/s).', '',
             '| drill | fault | result | measured | checks that failed |', '|---|---|---|---|---|']
    for r in results:
        measured = '; '.join(f'{k} {_fmt(v)}' for k, v in r.measured.items())
        failed = ', '.join([k for k, ok in r.checks.items() if not ok]
                           + [f'{k} not judged ({why})' for k, why in r.unjudged.items()]) or '–'
        lines.append(f"| {r.name} | {r.fault} | {'pass' if r.ok else 'FAIL'} | {measured} | "
                     f'{failed} |')
    return '\n'.join(lines)


def can_frames_in(paths) -> list[tuple[float, tuple]]:
    """(stamp, wheel speeds) of every CAN frame logged in the files ``paths``."""
    codec = WheelFrameCodec(package_share_file('config', 'cambada_wheels.dbc'))
    out = []
    for path in paths:
        if os.path.exists(path):
            out += [(f.timestamp, codec.wheels(f.data)) for f in can.LogReader(path)]
    return out


def memory_summary(rss: dict, warmup: float) -> dict:
    """From (age, pid, RSS KiB) samples per node: the process that lived longest, its
    growth after ``warmup`` s of its life, and the largest RSS of any process."""
    out = {}
    for n, samples in rss.items():
        by_pid: dict[int, list] = {}
        for age, pid, kib in samples:
            by_pid.setdefault(pid, []).append((age, kib))
        longest = max(by_pid.values(), key=lambda s: s[-1][0] - s[0][0], default=[])
        warm = [s for s in longest if s[0] >= warmup]
        out[n] = {'max_kib': max((k for _, _, k in samples), default=0),
                  'longest_life_s': longest[-1][0] if longest else 0.0,
                  'growth_kib': warm[-1][1] - warm[0][1] if len(warm) >= 2 else None}
    return out
