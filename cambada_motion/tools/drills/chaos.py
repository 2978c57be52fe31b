"""The chaos drill (``fault_drill --chaos SECONDS``): random goals, and every fault of the
fault table at random times, with the safety invariants checked throughout.

One graph (agent, hwcomm on the fault-injection CAN bus, fake_odometry with its odometry
relayed by the drill) runs for the whole time. Each round sends a random goal 1-3 m away
with a random heading, lets the robot get going, injects the next fault of a shuffled deck
holding every kind (:data:`KINDS`), measures the stop where the fault has a stated bound
(:func:`cambada_motion.tools.drills.harness.stop_bounds`), clears the fault, and sends a new goal,
which must be reached. Throughout:

- every CAN frame any hwcomm process sent is finite and within C (each process logs its
  own frames; all are decoded at the end);
- every stop is within its bound;
- after each fault clears, the next goal is reached;
- the nodes' memory (RSS) and the agent's executed-command buffer stay bounded;
- no node is left dead, and every node exits 0 at the end.
"""
from __future__ import annotations

import math
import os
import random
import time
from dataclasses import dataclass, field

from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import msg_defs
from msg_defs.conversions import to_sec, to_stamp

from ...core.agent_cycle import AgentCycle
from ..harness.launcher import node_values, robot
from .harness import (INJECTED_STAMP, STOPPED, Drill, DrillResult, can_frames_in, executed_msg,
                      goal_msg, memory_summary, odom_msg, rss_kib, speed_of, stop_bounds,
                      twist_msg)

KINDS = ('kill_agent', 'kill_hwcomm', 'kill_fake_odometry', 'garbage_burst', 'odom_silence',
         'can_errors', 'can_gone', 'emergency_stop', 'param_storm')
#: Which stop bound (harness.stop_bounds) each fault must keep; None = the robot drives on
#: (garbage, parameters) or the simulated robot itself is gone (fake_odometry killed).
BOUND_OF = {'kill_agent': 'dead_agent', 'kill_hwcomm': 'dead_hwcomm', 'odom_silence': 'stale_odom',
            'can_errors': 'can_fault', 'can_gone': 'can_fault', 'emergency_stop': 'emergency_stop'}
MEASURE_SPEED = 0.2     # m/s: a stop is measured when the robot was at least this fast
ARENA = 4.0             # m: goals stay within +-ARENA of the origin
GOAL_TIMEOUT = 20.0     # s: the next goal must be reached within this
RSS_WARMUP = 15.0       # s of a process's life before its memory baseline
RSS_GROWTH_KIB = 10 * 1024
RSS_MAX_KIB = 400 * 1024

#: ``ros2 param set`` storms: values each node must accept, restored afterwards ...
GOOD = [('hwcomm', 'limiter', 'classic'), ('hwcomm', 'limiter_frame', 'world'),
        ('hwcomm', 'saturation_scaling', False), ('agent', 'strategy', 'time_optimal'),
        ('agent', 'plan_decel_fraction', 0.7), ('fake_odometry', 'noise_xy_std', 0.001)]
#: ... and values each must refuse (range, type of combination, choice, NaN).
BAD = [('hwcomm', 'max_linear_accel', -5.0), ('hwcomm', 'cycle_period', 0.0),
       ('hwcomm', 'wheel_angles', [0.0, 0.0, 0.0]), ('hwcomm', 'cycle_period', 0.3),
       ('hwcomm', 'limiter', 'magic'), ('hwcomm', 'max_angular_accel', float('nan')),
       ('agent', 'strategy', 'magic'), ('agent', 'sensing_delay', 5.0),
       ('agent', 'control_period', 0.0), ('fake_odometry', 'max_wheel_speed', -1.0)]


@dataclass
class Fault:
    kind: str
    onset_speed: float
    bound_s: float | None = None
    stop_s: float | None = None
    within_bound: bool | None = None
    cleared: bool = True
    next_goal_reached: bool = False
    reach_s: float | None = None
    notes: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.within_bound is not False and self.cleared and self.next_goal_reached \
            and all(v for k, v in self.notes.items() if k.endswith('_ok'))


class Chaos:
    def __init__(self, d: Drill, rng: random.Random, control: str):
        self.d, self.rng, self.control = d, rng, control
        self.p = d.probe
        self.bounds = stop_bounds(d.params)
        self.faults: list[Fault] = []
        self.can_logs = [d.can_log]
        self.rss: dict[str, list[tuple[float, int, int]]] = {n: [] for n in d.nodes}
        self.max_buffer = 0
        self.deck: list[str] = []
        self.clients = {n: AsyncParameterClient(self.p.node, n) for n in d.nodes}
        self.defaults = {n: node_values(n, d.params) for n in d.nodes}
        self.started = {n: time.monotonic() for n in d.nodes}

    # --- the robot ------------------------------------------------------------------------
    def random_goal(self) -> tuple[float, float, float]:
        x, y = self.d.pose()
        for _ in range(100):
            r, a = self.rng.uniform(1.0, 3.0), self.rng.uniform(-math.pi, math.pi)
            gx, gy = x + r * math.cos(a), y + r * math.sin(a)
            if abs(gx) <= ARENA and abs(gy) <= ARENA:
                break
        else:
            gx, gy = 0.0, 0.0
        return gx, gy, self.rng.uniform(-math.pi, math.pi)

    def drive_to_new_goal(self, timeout: float = GOAL_TIMEOUT) -> tuple[bool, float]:
        """A new random goal (re-sent until the agent answers), then waits for arrival."""
        t = time.monotonic()
        goal = self.random_goal()
        if not self.p.send_goal(*goal, timeout=10.0):
            return False, time.monotonic() - t
        ok = self.d.reaches(goal, timeout=timeout, tol=0.03)
        return ok, time.monotonic() - t

    def healthy(self, timeout: float = 30.0) -> bool:
        """Every node up again: fresh ground truth, executed commands and a matched goal
        reader."""
        p = self.p

        def fresh(topic):
            got = p.received(topic)
            return bool(got) and time.monotonic() - got[-1][0] < 0.5
        return p.wait_for(lambda: fresh(msg_defs.GROUND_TRUTH) and fresh(msg_defs.CMD_VEL_EXECUTED)
                          and p.goal_subscribed(), timeout)

    # --- the faults -----------------------------------------------------------------------
    def next_kind(self) -> str:
        if not self.deck:
            self.deck = list(KINDS)
            self.rng.shuffle(self.deck)
        return self.deck.pop()

    def _mode(self, word: str) -> None:
        with open(self.control, 'w') as f:
            f.write(word)

    def _restart(self, node: str) -> None:
        if node == 'hwcomm':     # each process logs its own frames (a restart would truncate)
            path = os.path.join(self.d.dir, f'frames_{len(self.can_logs)}.log')
            self.d.graph.overrides['hwcomm']['can_log_file'] = path
            self.can_logs.append(path)
        self.d.graph.restart(node)
        self.started[node] = time.monotonic()

    def inject(self, kind: str):
        """Starts the fault; returns the action that clears it."""
        g = self.d.graph
        if kind.startswith('kill_'):
            node = kind[len('kill_'):]
            g.kill(node)
            return lambda: self._restart(node)
        if kind == 'odom_silence':
            self.d.odom_relay(False)
            return lambda: self.d.odom_relay(True)
        if kind in ('can_errors', 'can_gone'):
            self._mode('full' if kind == 'can_errors' else 'gone')
            return lambda: self._mode('ok')
        if kind == 'emergency_stop':
            self.p.publish(msg_defs.EMERGENCY_STOP, msg_defs.EMERGENCY_STOP.type(data=True))
            return lambda: self.p.publish(msg_defs.EMERGENCY_STOP,
                                          msg_defs.EMERGENCY_STOP.type(data=False))
        return lambda: None     # garbage_burst, param_storm: run inside the round

    def _fresh_counts(self, keys, timeout: float = 3.0) -> dict | None:
        """{(node, key): count} from diagnostics newer than now (each node's own)."""
        since = time.monotonic()
        got: dict = {}

        def have():
            for node, key in keys:
                if (node, key) in got:
                    continue
                for _, st in reversed(self.p.diagnostics(node, since=since)):
                    got[(node, key)] = int({kv.key: kv.value for kv in st.values}.get(key) or 0)
                    break
            return len(got) == len(keys)
        return got if self.p.wait_for(have, timeout) else None

    def garbage_burst(self, f: Fault) -> None:
        """Non-finite and absurd messages on every input, each refused and counted exactly
        (2 ms apart, so no KEEP_LAST queue overwrites one)."""
        nan, inf = float('nan'), float('inf')
        wheels = msg_defs.WHEEL_SETPOINTS.type()
        wheels.header.stamp = to_stamp(INJECTED_STAMP)
        wheels.name, wheels.velocity = list(msg_defs.WHEEL_JOINTS), [nan, 0.0, 0.0]
        plan = {
            ('agent', 'rejected_goal_pose'): (msg_defs.GOAL_POSE, [
                goal_msg(nan, 0.0), goal_msg(1e5, 0.0), goal_msg(0.0, 0.0, frame='nowhere')]),
            ('agent', 'rejected_odom'): (msg_defs.ODOM, [
                odom_msg(nan, 0.0, stamp=self.d.now()), odom_msg(1e9, 0.0, stamp=self.d.now())]),
            ('agent', 'rejected_cmd_vel_executed'): (msg_defs.CMD_VEL_EXECUTED, [
                executed_msg(nan, INJECTED_STAMP), executed_msg(1e9, INJECTED_STAMP)]),
            ('hwcomm', 'rejected_cmd_vel'): (msg_defs.CMD_VEL, [
                twist_msg(nan), twist_msg(0.0, inf), twist_msg(1e9), twist_msg(0.0, 0.0, 1e6)]),
            ('fake_odometry', 'setpoints_rejected'): (msg_defs.WHEEL_SETPOINTS, [wheels]),
        }
        before = self._fresh_counts(list(plan))
        for topic, msgs in plan.values():
            for m in msgs:
                self.p.publish(topic, m)
                time.sleep(0.002)
        want = None if before is None else {k: before[k] + len(plan[k][1]) for k in plan}
        after: dict = {}

        def counted():
            after.update(self._fresh_counts(list(plan), timeout=1.5) or {})
            return after == want
        ok = want is not None and self.p.wait_for(counted, 4.0)
        f.notes['every_burst_message_refused_ok'] = ok
        if not ok:
            f.notes['burst_counts'] = {'before': before, 'after': after}

    def param_storm(self, f: Fault) -> None:
        """Twelve ``ros2 param set`` calls, good and bad mixed; then the good ones restored."""
        calls = [self.rng.choice(GOOD + BAD) for _ in range(12)]
        wrong = []
        touched = set()
        for node, name, value in calls:
            res = self._set(node, name, value)
            good = (node, name, value) in GOOD
            if res is None or res != good:
                wrong.append(f'{node}.{name}={value!r}: {"accepted" if res else "refused"}')
            if good:
                touched.add((node, name))
        for node, name in touched:
            if not self._set(node, name, self._default(node, name)):
                wrong.append(f'{node}.{name}: not restored')
        f.notes.update(param_calls=len(calls), storm_ok=not wrong)
        if wrong:
            f.notes['wrong'] = wrong

    def _default(self, node: str, name: str):
        if name in self.defaults[node]:
            return self.defaults[node][name]
        from ...nodes import agent_params, fake_odometry_params, hwcomm_params
        specs = {'agent': agent_params.PARAMS, 'hwcomm': hwcomm_params.PARAMS,
                 'fake_odometry': fake_odometry_params.PARAMS}[node]
        return next(p.default for p in specs if p.name == name)

    def _set(self, node: str, name: str, value) -> bool | None:
        client = self.clients[node]
        if not client.wait_for_services(timeout_sec=5.0):
            return None
        fut = client.set_parameters([Parameter(name, value=value)])
        if not self.p.wait_for(fut.done, 5.0):
            return None
        return fut.result().results[0].successful

    # --- one round ------------------------------------------------------------------------
    def round(self) -> Fault:
        d, p = self.d, self.p
        goal = self.random_goal()
        p.send_goal(*goal, timeout=10.0)
        p.wait_for(lambda: False, self.rng.uniform(0.4, 1.5))   # under way
        kind = self.next_kind()
        f = Fault(kind, d.speed())
        t0 = d.now()
        clear = self.inject(kind)
        if kind == 'garbage_burst':
            self.garbage_burst(f)
        elif kind == 'param_storm':
            self.param_storm(f)
        bound = self.bounds.get(BOUND_OF.get(kind, ''), None)
        if bound is not None and f.onset_speed >= MEASURE_SPEED:
            f.bound_s = bound
            rest = d.wait_at_rest(timeout=5.0)
            f.stop_s, _ = d.stopping(t0)
            f.within_bound = rest and f.stop_s is not None and f.stop_s <= bound
        elif kind.startswith('kill_') or kind in BOUND_OF:
            p.wait_for(lambda: False, 0.5)     # the fault lasts a moment even when slow
        if kind in ('can_errors', 'can_gone', 'emergency_stop', 'odom_silence'):
            p.wait_for(lambda: d.now() > t0 + 1.0, 2.0)    # held for a second
        clear()
        if kind == 'emergency_stop':       # released: nothing moves until a new goal
            t_rel = d.now()
            p.wait_for(lambda: d.now() > t_rel + 0.5, 1.0)
            moved = [m for m in p.get(msg_defs.GROUND_TRUTH)
                     if to_sec(m.header.stamp) >= t_rel + 0.1
                     and speed_of(m) >= STOPPED]
            f.notes['stays_at_rest_after_release_ok'] = not moved
        f.cleared = self.healthy()
        f.next_goal_reached, f.reach_s = self.drive_to_new_goal()
        if not f.next_goal_reached:
            f.notes['unreached'] = self.graph_view()
        self.sample()
        return f

    def graph_view(self) -> dict:
        """What the drill sees of the graph when a goal was not reached: which nodes it
        discovers, whether each node's diagnostics still arrive (the node -> drill
        direction), how many readers its goal writer matches, and the end of each
        newest process's log."""
        since = time.monotonic() - 2.0
        names = sorted(n for n, _ in self.p.node.get_node_names_and_namespaces())
        view = {'nodes_seen': names, 'goal_readers': self.p.goal_readers()}
        for n in self.d.nodes:
            proc = self.d.graph.process(n)
            try:
                with open(proc.log_path, errors='replace') as fh:
                    tail = fh.read().splitlines()[-2:]
            except OSError:
                tail = []
            view[n] = {'pid': proc.proc.pid, 'running': proc.proc.poll() is None,
                       'diagnostics_fresh': bool(self.p.diagnostics(n, since=since)),
                       'log_tail': tail}
        return view

    def sample(self) -> None:
        now = time.monotonic()
        for n in self.d.nodes:
            proc = self.d.graph.process(n).proc
            if proc.poll() is None:
                self.rss[n].append((now - self.started[n], proc.pid, rss_kib(proc.pid)))
        buf = self.d.diag('agent', 'executed_buffer')
        if buf is not None:
            self.max_buffer = max(self.max_buffer, int(buf))

    def run(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self.sample()
        while time.monotonic() < end:
            f = self.round()
            self.faults.append(f)
            print(f'chaos: {f.kind:<20} onset {f.onset_speed:4.2f} m/s  stop '
                  f'{_s(f.stop_s)} / {_s(f.bound_s)}  next goal '
                  f'{"reached" if f.next_goal_reached else "NOT reached"} ({f.reach_s:.1f} s)'
                  f'{"" if f.ok else "  FAIL " + str(f.notes)}', flush=True)

    # --- the verdict ----------------------------------------------------------------------
    def frames(self):
        return can_frames_in(self.can_logs)

    def memory(self) -> dict:
        return memory_summary(self.rss, RSS_WARMUP)


def _s(v) -> str:
    return '  -  ' if v is None else f'{v:.3f}'


def run_chaos(seconds: float, base: str, domain_id: int, seed: int | None = None,
              params: str | None = None) -> DrillResult:
    seed = random.randrange(1 << 30) if seed is None else seed
    rng = random.Random(seed)
    os.makedirs(base, exist_ok=True)
    control = os.path.join(base, 'chaos_can_control')
    with open(control, 'w') as f:
        f.write('ok')
    r = DrillResult('chaos', f'{seconds:g} s of random goals with every fault at random '
                    f'times (seed {seed})')
    ov = {'hwcomm': {'can_interface': 'fault_injection', 'can_channel': control}}
    started = time.monotonic()
    with Drill(r, base, domain_id, overrides=ov, relay_odom=True, keep=6000,
               params=params) as d:
        ch = Chaos(d, rng, control)
        ch.run(seconds)
        r.checks['no_node_left_dead'] = d.graph.alive()
    fs = ch.faults
    frames = ch.frames()
    c = robot(params).max_wheel_speed
    worst = max((abs(v) for _, w in frames for v in w), default=0.0)
    mem = ch.memory()
    buffer_bound = int(2 * AgentCycle.HISTORY_HORIZON / node_values(
        'hwcomm', params)['cycle_period']) + 10
    stops = [f for f in fs if f.bound_s is not None]
    by_kind = {k: sum(f.kind == k for f in fs) for k in KINDS}
    r.measured.update(
        seconds=round(time.monotonic() - started, 1), seed=seed, faults=len(fs),
        faults_by_kind=by_kind,
        stops_measured=len(stops),
        worst_stop_over_bound=max((f.stop_s / f.bound_s for f in stops if f.stop_s is not None),
                                  default=None),
        goals_after_a_fault_reached=f'{sum(f.next_goal_reached for f in fs)}/{len(fs)}',
        can_frames=len(frames), can_processes=len(ch.can_logs), max_wheel_speed=worst,
        max_executed_buffer=ch.max_buffer, executed_buffer_bound=buffer_bound,
        rss_mib={n: {'max': round(m['max_kib'] / 1024, 1),
                     'growth': None if m['growth_kib'] is None else round(m['growth_kib'] / 1024, 1),
                     'over_s': round(m['longest_life_s'])} for n, m in mem.items()},
        failed_rounds=[{'kind': f.kind, 'stop_s': f.stop_s, 'bound_s': f.bound_s,
                        'reached': f.next_goal_reached, **f.notes} for f in fs if not f.ok])
    r.checks.update(
        can_frames_finite_and_within_C=bool(frames) and all(
            math.isfinite(v) and abs(v) <= c + 0.01 for _, w in frames for v in w),
        every_stop_within_its_bound=all(f.within_bound is not False for f in fs),
        every_fault_cleared=all(f.cleared for f in fs),
        next_goal_reached_after_every_fault=bool(fs) and all(f.next_goal_reached for f in fs),
        every_bad_message_and_parameter_refused=all(
            v for f in fs for k, v in f.notes.items() if k.endswith('_ok')),
        memory_bounded=all(m['max_kib'] <= RSS_MAX_KIB and (
            m['growth_kib'] is None or m['growth_kib'] <= RSS_GROWTH_KIB) for m in mem.values()),
        executed_buffer_bounded=ch.max_buffer <= buffer_bound,
        all_exit_0=bool(r.exit_codes) and all(v == 0 for v in r.exit_codes.values()))
    return r
