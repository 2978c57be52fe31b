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
- a bag of the run (``soak.mcap``): its message count per topic against what the
  measuring probe received, and the gaps in its header stamps of the periodic topics
  (``odom`` at the camera rate, ``wheel_setpoints`` and ``cmd_vel_executed`` at hwcomm's):
  a lost message leaves a gap of two periods.
"""
from __future__ import annotations

import math
import os
import random
import statistics
import time

import msg_defs

from ..harness.launcher import node_values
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


def odom_to_can(odom, cmds, frames, sensing: float) -> list[float]:
    """s from each odom frame's publication (stamp + sensing) to the first setpoints of
    the first agent cycle at or after it (``cmds``: the cycles' times, ``frames``: the
    setpoints' stamps, both sorted)."""
    import bisect
    out = []
    for st in odom:
        pub = st + sensing
        i = bisect.bisect_left(cmds, pub)
        if i < len(cmds):
            j = bisect.bisect_left(frames, cmds[i])
            if j < len(frames):
                out.append(frames[j] - pub)
    return out


def _summary(lat) -> dict:
    if not lat:
        return {'count': 0}
    s = sorted(lat)
    return {'count': len(s), 'median_ms': round(1e3 * s[len(s) // 2], 3),
            'p99_ms': round(1e3 * s[min(len(s) - 1, int(0.99 * len(s)))], 3)}


def _gaps(stamps, period: float) -> int:
    s = sorted(stamps)
    return sum(1 for a, b in zip(s, s[1:]) if b - a > 1.9 * period)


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
            fut = self.client.send_goal_async(g)
            ok = self.p.wait_for(fut.done, 5.0) and fut.result().accepted
            if ok:
                res = fut.result().get_result_async()
                ok = self.p.wait_for(res.done, 15.0) and res.result().status == 4   # SUCCEEDED
        else:
            self.goals['topic'] += 1
            ok = self.p.send_goal(*goal, timeout=5.0) and self.d.reaches(goal, timeout=15.0,
                                                                          tol=0.03)
        self.goals['reached'] += bool(ok)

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
    sensing = float(node_values('fake_odometry', params)['sensing_delay'])
    d_a = float(node_values('agent', params)['actuation_delay'])
    cam = 1.0 / float(node_values('fake_odometry', params)['camera_rate'])
    hw = float(node_values('hwcomm', params)['cycle_period'])
    os.makedirs(base, exist_ok=True)
    bag = os.path.join(base, 'soak')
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
    # odometry to CAN per minute (ROS time is the system clock here; receive: monotonic)
    odom = sorted(st for _, st in stamps_rx[msg_defs.ODOM.name])
    cmds = sorted(st - d_a for _, st in stamps_rx[msg_defs.PREDICTED_POSE.name])
    frames = sorted(st for _, st in stamps_rx[msg_defs.WHEEL_SETPOINTS.name])
    lat_all = list(zip(odom, odom_to_can(odom, cmds, frames, sensing)))
    t_first = odom[0] if odom else 0.0
    span = (odom[-1] - t_first) if odom else 0.0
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
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    bag_stamps = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic.lstrip('/') in (msg_defs.ODOM.name, msg_defs.WHEEL_SETPOINTS.name,
                                          msg_defs.CMD_VEL_EXECUTED.name):
                m = reader.deserialize(raw, conn.msgtype)
                bag_stamps.setdefault(conn.topic.lstrip('/'), []).append(
                    m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
    gaps = {msg_defs.ODOM.name: _gaps(bag_stamps.get(msg_defs.ODOM.name, []), cam),
            msg_defs.WHEEL_SETPOINTS.name: _gaps(bag_stamps.get(msg_defs.WHEEL_SETPOINTS.name, []), hw),
            msg_defs.CMD_VEL_EXECUTED.name: _gaps(bag_stamps.get(msg_defs.CMD_VEL_EXECUTED.name, []), hw)}
    in_bag = {k.lstrip('/'): v for k, v in counts.items()}
    probe_counts = {msg_defs.ODOM.name: len(stamps_rx[msg_defs.ODOM.name]),
                    msg_defs.WHEEL_SETPOINTS.name: len(stamps_rx[msg_defs.WHEEL_SETPOINTS.name]),
                    msg_defs.PREDICTED_POSE.name: len(stamps_rx[msg_defs.PREDICTED_POSE.name])}
    r.measured.update(
        seconds=round(time.monotonic() - started, 1), seed=seed, goals=s.goals,
        teleop_bursts=s.bursts, emergency_stops=s.stops, cpu_percent=cpu, rss=rss,
        odom_to_can_first=_summary(first), odom_to_can_last=_summary(last),
        odom_to_can_minute_medians_ms=None if not medians else {
            'min': round(1e3 * min(medians), 3), 'max': round(1e3 * max(medians), 3)},
        overruns=overruns, bag_counts=in_bag, probe_counts=probe_counts, bag_gaps=gaps,
        wall_s=round(wall1 - wall0, 1))
    spread = (max(medians) - min(medians)) if medians else math.inf
    drift = abs(_summary(last).get('median_ms', 0) - _summary(first).get('median_ms', 0)) / 1e3
    r.checks.update(
        every_goal_reached=s.goals['sent'] > 0 and s.goals['reached'] == s.goals['sent'],
        rss_growth_within_5_mib=all(v['growth_mib'] <= RSS_GROWTH_MIB for v in rss.values()),
        latency_drift_within_spread=drift <= spread,
        nothing_lost_in_the_bag=all(v == 0 for v in gaps.values()) and all(
            in_bag.get(k, 0) >= v for k, v in probe_counts.items()),
        all_exit_0=bool(r.exit_codes) and all(v == 0 for v in r.exit_codes.values()))
    return r
