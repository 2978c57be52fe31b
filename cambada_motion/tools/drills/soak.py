"""The soak (``fault_drill --soak SECONDS``): a match's length of ordinary use, measured.

One graph (agent, hwcomm, fake_odometry; wall clock) runs for SECONDS. Rounds follow each
other: a random goal 1-3 m away, through the ``navigate_to_pose`` action (even rounds) or
``goal_pose`` (odd ones); every fifth round a teleop burst on ``cmd_vel_teleop`` first
(1 s), every seventh an emergency stop of 1 s first. Measured:

- per node: RSS at the start (after :data:`WARMUP`) and at the end, its slope (a line
  through every sample, MiB per hour), CPU (share of one core over the run);
- odometry to CAN (each odom frame to the first wheel setpoints of the first agent cycle
  at or after it, as ``benchmark --robots`` measures it) in the first and the last
  :data:`EDGE` seconds, and its spread over the run's minutes;
- hwcomm's and the agent's overruns; the goals reached;
- a bag of the run (``soak_bag/``): per topic, its messages with header stamps inside the
  span both saw against those the measuring probe (a second, independent reliable
  reader) received: a message lost on the way to the bag is one fewer there.
"""
from __future__ import annotations

import math
import os
import random
import statistics
import time

import msg_defs

from ..harness.probe import Probe
from ..harness.recorder import BagRecorder
from .harness import Drill, DrillResult, rss_kib, twist_msg

WARMUP = 30.0           # s before the memory baseline
EDGE = 300.0            # s: the first and last five minutes
SAMPLE = 10.0           # s between samples
RSS_GROWTH_MIB = 5.0    # the goal per node over the run
ARENA = 3.0             # m


def _cpu_s(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _slope(samples) -> float | None:
    """MiB per hour of a line through (s, KiB) samples."""
    if len(samples) < 3:
        return None
    t = [s for s, _ in samples]
    m = [k / 1024.0 for _, k in samples]
    mt, mm = statistics.fmean(t), statistics.fmean(m)
    den = sum((x - mt) ** 2 for x in t)
    return None if den == 0 else 3600.0 * sum((x - mt) * (y - mm) for x, y in zip(t, m)) / den


def odom_to_can(odom, cycles, frames, active: float = 0.1) -> list[tuple[float, float]]:
    """(t, s) for each odom frame received at t: to the first setpoints received after the
    first agent cycle's prediction received at or after it (all receive times of one
    probe, sorted); frames with no agent cycle within ``active`` s (the robot at rest, the
    agent quiet) are left out."""
    import bisect
    out = []
    for t in odom:
        i = bisect.bisect_left(cycles, t)
        if i < len(cycles) and cycles[i] - t <= active:
            j = bisect.bisect_left(frames, cycles[i])
            if j < len(frames):
                out.append((t, frames[j] - t))
    return out


def _summary(lat) -> dict:
    if not lat:
        return {'count': 0}
    s = sorted(lat)
    return {'count': len(s), 'median_ms': round(1e3 * s[len(s) // 2], 3),
            'p99_ms': round(1e3 * s[min(len(s) - 1, int(0.99 * len(s)))], 3)}


def _in(stamps, lo: float, hi: float) -> int:
    return sum(1 for v in stamps if lo <= v <= hi)


class Soak:
    def __init__(self, d: Drill, rng: random.Random, stamps: Probe):
        from rclpy.action import ActionClient
        self.d, self.p, self.rng, self.stamps = d, d.probe, rng, stamps
        self.client = ActionClient(self.p.node, msg_defs.NAVIGATE_TO_POSE.type,
                                   msg_defs.NAVIGATE_TO_POSE.name)
        self.t0 = time.monotonic()
        self.rss = {n: [] for n in d.nodes}
        self.cpu0 = {n: _cpu_s(d.graph.process(n).proc.pid) for n in d.nodes}
        self.goals = {'sent': 0, 'reached': 0, 'action': 0, 'topic': 0}
        self.bursts = self.stops = 0
        self.misses: list[dict] = []
        for t in (msg_defs.CMD_VEL_TELEOP, msg_defs.EMERGENCY_STOP):
            self.p.advertise(t)          # matched long before the first message

    def sample(self) -> None:
        now = time.monotonic() - self.t0
        for n in self.d.nodes:
            self.rss[n].append((now, rss_kib(self.d.graph.process(n).proc.pid)))

    def _goal(self):
        x, y = self.d.pose()
        for _ in range(100):
            r, a = self.rng.uniform(1.0, 3.0), self.rng.uniform(-math.pi, math.pi)
            gx, gy = x + r * math.cos(a), y + r * math.sin(a)
            if abs(gx) <= ARENA and abs(gy) <= ARENA:
                return gx, gy, self.rng.uniform(-math.pi, math.pi)
        return 0.0, 0.0, 0.0

    def _teleop(self) -> None:
        a = self.rng.uniform(-math.pi, math.pi)
        for _ in range(10):
            self.p.publish(msg_defs.CMD_VEL_TELEOP, twist_msg(0.5 * math.cos(a),
                                                               0.5 * math.sin(a)))
            time.sleep(0.1)
        self.bursts += 1

    def _stop(self) -> None:
        msg = msg_defs.EMERGENCY_STOP.type()
        msg.data = True
        self.p.publish(msg_defs.EMERGENCY_STOP, msg)
        time.sleep(1.0)
        msg.data = False
        self.p.publish(msg_defs.EMERGENCY_STOP, msg)
        time.sleep(0.3)
        self.stops += 1

    def round(self, k: int) -> None:
        if k % 5 == 4:
            self._teleop()
        if k % 7 == 6:
            self._stop()
        goal = self._goal()
        self.goals['sent'] += 1
        if k % 2 == 0 and self.client.wait_for_server(timeout_sec=2.0):
            self.goals['action'] += 1
            from msg_defs.conversions import yaw_to_quaternion
            g = msg_defs.NAVIGATE_TO_POSE.type.Goal()
            g.pose.header.frame_id = msg_defs.ODOM_FRAME
            g.pose.pose.position.x, g.pose.pose.position.y = goal[0], goal[1]
            g.pose.pose.orientation = yaw_to_quaternion(goal[2])
            fut = None
            for _ in range(3):    # rclpy's client drops a response that beats its own
                try:                                     # bookkeeping of the request, or
                    fut = self.client.send_goal_async(g)  # fails on it (ValueError):
                except ValueError:                       # send again (the agent then
                    continue                             # preempts the first)
                if self.p.wait_for(fut.done, 2.0):
                    break
            ok = fut is not None and fut.done() and fut.result().accepted
            why = 'not accepted'
            if ok:
                res = fut.result().get_result_async()
                ok = self.p.wait_for(res.done, 15.0) and res.result().status == 4   # SUCCEEDED
                why = 'no result' if not res.done() else \
                    f'status {res.result().status}: {res.result().result.error_msg}'
        else:
            self.goals['topic'] += 1
            ok = self.p.send_goal(*goal, timeout=5.0) and self.d.reaches(goal, timeout=15.0,
                                                                          tol=0.03)
            why = 'not reached within 15 s'
        self.goals['reached'] += bool(ok)
        if not ok:
            self.misses.append({'round': k, 'at_s': round(time.monotonic() - self.t0, 1),
                                'how': 'action' if k % 2 == 0 else 'topic', 'why': why})

    def run(self, seconds: float) -> None:
        end, k, next_sample = self.t0 + seconds, 0, 0.0
        while time.monotonic() < end:
            if time.monotonic() - self.t0 >= next_sample:
                self.sample()
                next_sample += SAMPLE
            self.round(k)
            k += 1
        self.sample()

    def cpu_percent(self) -> dict:
        dt = time.monotonic() - self.t0
        return {n: round(100.0 * (_cpu_s(self.d.graph.process(n).proc.pid) - c) / dt, 1)
                for n, c in self.cpu0.items()}


def run_soak(seconds: float, base: str, domain_id: int, seed: int | None = None,
             params: str | None = None) -> DrillResult:
    seed = random.randrange(1 << 30) if seed is None else seed
    r = DrillResult('soak', f'{seconds:g} s of random goals (action and topic), teleop bursts '
                    f'and emergency stops (seed {seed})')
    os.makedirs(base, exist_ok=True)
    bag = os.path.join(base, 'soak_bag')
    stamps = Probe('soak_stamps', domain_id=domain_id, stamps_only=True,
                   topics=(msg_defs.ODOM, msg_defs.PREDICTED_POSE, msg_defs.WHEEL_SETPOINTS),
                   publishes=())
    recorder_probe = Probe('soak_recorder', domain_id=domain_id, topics=(), publishes=())
    started = time.monotonic()
    topics = (msg_defs.ODOM, msg_defs.CMD_VEL_EXECUTED, msg_defs.WHEEL_SETPOINTS,
              msg_defs.CMD_VEL, msg_defs.PREDICTED_POSE)
    recorder = None
    try:
        with Drill(r, base, domain_id, keep=3000, params=params) as d:
            recorder = BagRecorder(recorder_probe.node, bag, topics=topics)
            recorder.start()
            s = Soak(d, random.Random(seed), stamps)
            s.run(seconds)
            wall0, wall1 = s.t0, time.monotonic()
            cpu = s.cpu_percent()
            overruns = {n: d.diag(n, 'overruns') for n in ('agent', 'hwcomm')}
            time.sleep(1.0)
        time.sleep(1.0)                   # the last messages into the bag
        recorder.close()
    finally:
        stamps_rx = {t.name: stamps.received(t) for t in (msg_defs.ODOM, msg_defs.PREDICTED_POSE,
                                                         msg_defs.WHEEL_SETPOINTS)}
        stamps.close()
        recorder_probe.close()
    # odometry to CAN, per minute of the run (the probe's receive times)
    rx = {k: sorted(t for t, _ in v) for k, v in stamps_rx.items()}
    lat_all = odom_to_can(rx[msg_defs.ODOM.name], rx[msg_defs.PREDICTED_POSE.name],
                          rx[msg_defs.WHEEL_SETPOINTS.name])
    t_first = lat_all[0][0] if lat_all else 0.0
    span = (lat_all[-1][0] - t_first) if lat_all else 0.0
    first = [v for t, v in lat_all if t - t_first <= EDGE]
    last = [v for t, v in lat_all if t - t_first >= span - EDGE]
    minutes = {}
    for t, v in lat_all:
        minutes.setdefault(int((t - t_first) // 60), []).append(v)
    medians = [statistics.median(v) for v in minutes.values() if len(v) > 100]
    rss = {}
    for n, samples in s.rss.items():
        base_s = [k for t, k in samples if t >= WARMUP] or [k for _, k in samples]
        rss[n] = {'start_mib': round(base_s[0] / 1024, 1), 'end_mib': round(samples[-1][1] / 1024, 1),
                  'growth_mib': round((samples[-1][1] - base_s[0]) / 1024, 2),
                  'slope_mib_per_h': (lambda v: None if v is None else round(v, 2))(
                      _slope([(t, k) for t, k in samples if t >= WARMUP]))}
    counts = dict(recorder.counts) if recorder else {}
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    kept = (msg_defs.ODOM.name, msg_defs.WHEEL_SETPOINTS.name, msg_defs.PREDICTED_POSE.name)
    bag_stamps = {k: [] for k in kept}
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic.lstrip('/') in kept]
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            bag_stamps[conn.topic.lstrip('/')].append(
                m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
    lost = {}
    for k in kept:
        probe_st = [st for _, st in stamps_rx[k]]
        if bag_stamps[k] and probe_st:
            lo = max(min(bag_stamps[k]), min(probe_st)) + 1.0
            hi = min(max(bag_stamps[k]), max(probe_st)) - 1.0
            lost[k] = {'probe': _in(probe_st, lo, hi), 'bag': _in(bag_stamps[k], lo, hi)}
    in_bag = {k.lstrip('/'): v for k, v in counts.items()}
    r.measured.update(
        seconds=round(time.monotonic() - started, 1), seed=seed, goals=s.goals,
        teleop_bursts=s.bursts, emergency_stops=s.stops, cpu_percent=cpu, rss=rss,
        odom_to_can_first=_summary(first), odom_to_can_last=_summary(last),
        odom_to_can_minute_medians_ms=None if not medians else {
            'min': round(1e3 * min(medians), 3), 'max': round(1e3 * max(medians), 3)},
        missed_goals=s.misses, overruns=overruns, bag_counts=in_bag, bag_against_probe=lost,
        wall_s=round(wall1 - wall0, 1))
    spread = (max(medians) - min(medians)) if medians else math.inf
    drift = abs(_summary(last).get('median_ms', 0) - _summary(first).get('median_ms', 0)) / 1e3
    r.checks.update(
        every_goal_reached=s.goals['sent'] > 0 and s.goals['reached'] == s.goals['sent'],
        rss_growth_within_5_mib=all(v['growth_mib'] <= RSS_GROWTH_MIB for v in rss.values()),
        latency_drift_within_spread=drift <= spread,
        nothing_lost_in_the_bag=len(lost) == len(kept) and all(
            v['bag'] >= v['probe'] for v in lost.values()),
        all_exit_0=bool(r.exit_codes) and all(v == 0 for v in r.exit_codes.values()))
    return r
