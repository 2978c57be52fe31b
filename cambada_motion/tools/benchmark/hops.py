"""The graph's hops and rates, per rclpy executor: the raw ping, the graph's hop latencies,
odometry to CAN, hwcomm's jitter and the highest sustained rates; :func:`run` is the whole
``benchmark`` (the module doc of :mod:`.cli` says what each part measures)."""
from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import msg_defs
from msg_defs.conversions import to_sec, to_stamp, yaw_to_quaternion

from ... import dds_env
from ...core.cycle_monitor import latency_summary
from ...process import EXECUTOR_ENV
from ..harness.launcher import RobotGraph, ros_env
from ..harness.probe import Probe
from .machine import _proc_stats
from .stages import core_costs

EXECUTORS = ('single', 'events')


def raw_ping(executor: str, domain: int, seconds: float) -> dict:
    env = dict(ros_env(domain), **{EXECUTOR_ENV: executor})
    cmd = [sys.executable, '-m', 'cambada_motion.tools.benchmark.ping']
    with tempfile.NamedTemporaryFile(suffix='.json') as out:
        sub = subprocess.Popen(cmd + ['sub', '--seconds', str(seconds), '--out', out.name],
                               env=env, stdout=subprocess.DEVNULL)
        time.sleep(0.3)
        pub = subprocess.Popen(cmd + ['pub', '--seconds', str(seconds + 0.5)], env=env,
                               stdout=subprocess.DEVNULL)
        sub.wait(seconds + 30)
        pub.wait(30)
        with open(out.name) as f:
            return json.load(f)


def _graph(log_dir, domain, executor, overrides, nodes=('agent', 'hwcomm', 'fake_odometry'),
           remaps=None, params: str | None = None) -> RobotGraph:
    os.environ[EXECUTOR_ENV] = executor       # ros_env copies os.environ into the nodes
    return RobotGraph(log_dir, domain_id=domain, overrides=overrides, nodes=nodes,
                      params=params,
                      remaps=remaps or {}).start()


def _diag_series(probe: Probe, node: str, key: str, since: float) -> list[float]:
    """Every value of ``key`` in ``node``'s diagnostics received after ``since``."""
    return [float(kv.value) for _, st in probe.diagnostics(node, since) for kv in st.values
            if kv.key == key]


def graph_hops(executor: str, domain: int, base: str, seconds: float,
        params: str | None = None) -> dict:
    """The real graph driving to a goal 4 m away and holding it; hop latencies measured
    by the receiving nodes, CPU and memory of each node, hwcomm's jitter."""
    ov = {'agent': {'cmd_vel_stamped': True}, 'hwcomm': {'cmd_vel_stamped': True},
          'fake_odometry': {'initial_x': 4.0}}
    g = _graph(os.path.join(base, f'hops_{executor}'), domain, executor, ov,
               params=params)
    probe = Probe('bench', domain_id=domain, topics=(msg_defs.CMD_VEL_EXECUTED, msg_defs.DIAGNOSTICS,
                                                      msg_defs.ODOM, msg_defs.GROUND_TRUTH))
    try:
        if not probe.wait_for(lambda: probe.goal_subscribed() and probe.last(msg_defs.ODOM)
                              and probe.last(msg_defs.CMD_VEL_EXECUTED), 30.0):
            raise RuntimeError('the graph did not come up')
        probe.send_goal(0.0, 0.0, math.pi / 2)
        time.sleep(1.0)
        t0 = time.monotonic()
        usage0 = {p.name: _proc_stats(p.proc.pid) for p in g.processes}
        time.sleep(seconds)
        usage1 = {p.name: _proc_stats(p.proc.pid) for p in g.processes}
        dt = time.monotonic() - t0
        time.sleep(1.1)
        hops = {
            'cmd_vel (agent -> hwcomm)': ('hwcomm', 'cmd_vel_latency'),
            'cmd_vel_executed (hwcomm -> agent)': ('agent', 'executed_latency'),
            'wheel_setpoints (hwcomm -> fake_odometry)': ('fake_odometry', 'setpoint_latency'),
        }
        out = {'hops': {}}
        for name, (node, key) in hops.items():
            med = _diag_series(probe, node, f'{key}_median_ms', t0)
            p99 = _diag_series(probe, node, f'{key}_p99_ms', t0)
            # per-second windows: the typical second's median and p99, and the worst p99
            out['hops'][name] = {'median_ms': statistics.median(med) if med else None,
                                 'p99_ms': statistics.median(p99) if p99 else None,
                                 'worst_p99_ms': max(p99) if p99 else None}
        out['nodes'] = {n: {'cpu_percent': 100.0 * (usage1[n][0] - usage0[n][0]) / dt,
                            'rss_mib': usage1[n][1] / 1024.0} for n in usage1}
    finally:
        probe.close()
        g.stop()
    return out


#: The paper's fixed-rate loop: the agent on its 25 Hz timer, hwcomm on its 100 Hz timer.
FIXED_RATE = {'agent': {'control_trigger': 'timer'}, 'hwcomm': {'cycle_on_cmd': False}}


def odom_to_can(executor: str, domain: int, base: str, steps: int,
                fixed_rate: bool = False, params: str | None = None) -> dict:
    """A step in the sensed pose (published here, as a 25 fps camera) to the first CAN
    frame that answers it. The predictor is off, so the answer to the step is its only
    cause. ``fixed_rate``: the paper's loop (:data:`FIXED_RATE`), which also waits for the
    agent's and hwcomm's next ticks; else the default, a cycle on each frame and command."""
    ov = {'agent': {'use_predictor': False}, 'hwcomm': {}}
    if fixed_rate:
        ov = {n: dict(ov.get(n, {}), **v) for n, v in FIXED_RATE.items()}
    g = _graph(os.path.join(base, f'e2e_{executor}{"_fixed" if fixed_rate else ""}'), domain,
               executor, ov,
               remaps={'fake_odometry': (f'{msg_defs.ODOM.name}:={msg_defs.ODOM_UNRELAYED.name}',)},
               params=params)
    probe = Probe('bench_e2e', domain_id=domain, topics=(msg_defs.WHEEL_SETPOINTS, msg_defs.PREDICTED_POSE))
    latencies = []
    try:
        pub = probe.advertise(msg_defs.ODOM)

        last = [0.0]

        def camera(x):
            m = msg_defs.ODOM.type()
            now = probe.node.get_clock().now().nanoseconds * 1e-9
            last[0] = time.monotonic()
            m.header.stamp = to_stamp(now - 0.12)
            m.header.frame_id = msg_defs.ODOM_FRAME
            m.pose.pose.position.x = x
            m.pose.pose.orientation = yaw_to_quaternion(0.0)
            pub.publish(m)
            return now
        if not probe.wait_for(lambda: probe.goal_subscribed() and pub.get_subscription_count()
                              and probe.last(msg_defs.WHEEL_SETPOINTS), 30.0):
            raise RuntimeError('the graph did not come up')
        camera(0.0)
        probe.send_goal(0.0, 0.0, 0.0, timeout=10.0)

        def still(since):
            msgs = [m for m in probe.get(msg_defs.WHEEL_SETPOINTS) if to_sec(m.header.stamp) > since]
            return len(msgs) >= 10 and not any(any(m.velocity) for m in msgs[-10:])
        for k in range(steps):
            t_ok = time.monotonic()
            while time.monotonic() - t_ok < 5.0:            # at rest, camera at x = 0
                now = camera(0.0)
                if still(now - 0.15):
                    break
                time.sleep(0.04)
            # the next frame at the camera's 25 fps, at a phase against the timers
            time.sleep(max(0.0, last[0] + 0.04 + 0.013 * (k % 3) - time.monotonic()))
            t0 = camera(0.3)
            ok = probe.wait_for(lambda: any(to_sec(m.header.stamp) >= t0 and any(m.velocity)
                                            for m in probe.get(msg_defs.WHEEL_SETPOINTS)), 1.0,
                                period=0.002)
            if ok:
                first = min(to_sec(m.header.stamp) for m in probe.get(msg_defs.WHEEL_SETPOINTS)
                            if to_sec(m.header.stamp) >= t0 and any(m.velocity))
                latencies.append(first - t0)
            camera(0.0)
    finally:
        probe.close()
        g.stop()
    return latency_summary(latencies)


def hwcomm_jitter(executor: str, domain: int, base: str, period: float, seconds: float,
        params: str | None = None) -> dict:
    g = _graph(os.path.join(base, f'jitter_{executor}_{period}'), domain, executor,
               {'hwcomm': {'cycle_period': period}}, nodes=('hwcomm',), params=params)
    probe = Probe('bench_jitter', domain_id=domain, topics=(msg_defs.CMD_VEL_EXECUTED, msg_defs.DIAGNOSTICS))
    try:
        probe.wait_for(lambda: len(probe.get(msg_defs.CMD_VEL_EXECUTED)) > 10, 30.0)
        n0 = len(probe.get(msg_defs.CMD_VEL_EXECUTED))
        time.sleep(seconds)
        stamps = [to_sec(m.header.stamp) for m in probe.get(msg_defs.CMD_VEL_EXECUTED)[n0:]]
    finally:
        probe.close()
        g.stop()
    intervals = [b - a for a, b in zip(stamps, stamps[1:])]
    dev = latency_summary(abs(i - period) for i in intervals)
    return {'rate_hz': len(intervals) / (stamps[-1] - stamps[0]),
            'jitter_std_ms': 1e3 * statistics.pstdev(intervals),
            'jitter_p99_ms': dev['p99_ms'], 'jitter_max_ms': dev['max_ms']}


def sustained(executor: str, domain: int, base: str, node: str, period: float,
              seconds: float, params: str | None = None) -> dict:
    """Rate and overruns of ``node`` at ``period`` over ``seconds`` (agent: driving to
    a goal 50 m away, so every cycle predicts and controls)."""
    key = 'control_period' if node == 'agent' else 'cycle_period'
    ov = {node: {key: period}, 'fake_odometry': {'initial_x': 50.0}}
    if node == 'agent':     # on its own timer: on odom it would run at the camera's rate
        ov['agent']['control_trigger'] = 'timer'
    g = _graph(os.path.join(base, f'rate_{executor}_{node}_{period}'), domain, executor, ov,
               params=params)
    probe = Probe('bench_rate', domain_id=domain, topics=(msg_defs.DIAGNOSTICS, msg_defs.ODOM,
                                                           msg_defs.CMD_VEL_EXECUTED))
    try:
        probe.wait_for(lambda: probe.goal_subscribed() and probe.last(msg_defs.ODOM)
                       and probe.last(msg_defs.CMD_VEL_EXECUTED), 30.0)
        probe.send_goal(0.0, 0.0, 0.0)
        time.sleep(1.5)
        t0 = time.monotonic()
        time.sleep(seconds)
        time.sleep(1.1)
        rates = _diag_series(probe, node, 'cycle_rate_hz', t0)
        overruns = _diag_series(probe, node, 'overruns', t0 - 1.2)
    finally:
        probe.close()
        g.stop()
    over = int(overruns[-1] - overruns[0]) if len(overruns) >= 2 else None
    rate = statistics.median(rates) if rates else 0.0
    return {'period_s': period, 'rate_hz': rate, 'overruns': over,
            'sustained': over == 0 and rate >= 0.97 / period}


def run(quick: bool = False, params: str | None = None) -> dict:
    dds_env.apply()   # the network rule
    base = tempfile.mkdtemp(prefix='benchmark_')
    domain = int(os.environ.get('ROS_DOMAIN_ID') or 50)
    seconds = 3.0 if quick else 6.0
    res = {'core_us': core_costs(params=params), 'executors': {}}
    k = 0
    for ex in EXECUTORS:
        k += 1
        e = {'raw_ping': raw_ping(ex, (domain + k) % 100 + 1, seconds)}
        k += 1
        e.update(graph_hops(ex, (domain + k) % 100 + 1, base, seconds, params=params))
        k += 1
        e['odom_to_can'] = odom_to_can(ex, (domain + k) % 100 + 1, base, 10 if quick else 30,
                                        params=params)
        k += 1
        e['odom_to_can_fixed_rate'] = odom_to_can(ex, (domain + k) % 100 + 1, base,
                                                  10 if quick else 30, fixed_rate=True,
                                                  params=params)
        e['jitter'] = {}
        for hz in (25, 50, 100):
            k += 1
            e['jitter'][f'{hz} Hz'] = hwcomm_jitter(ex, (domain + k) % 100 + 1, base, 1.0 / hz,
                                                    2.0 if quick else 4.0, params=params)
        meds = [h['median_ms'] for h in e['hops'].values() if h['median_ms'] is not None]
        e['graph_hop_median_ms'] = statistics.median(meds)
        e['hop_ratio'] = e['graph_hop_median_ms'] / e['raw_ping']['median_ms']
        res['executors'][ex] = e
    # The better executor: within the 2x hop goal, the one using less CPU (the robust
    # difference here, run after run; tails vary from run to run on 2 cores), then the
    # smaller tails (hop p99 plus the 100 Hz jitter p99).
    def score(x):
        e = res['executors'][x]
        tail = max(h['p99_ms'] or 0.0 for h in e['hops'].values()) \
            + e['jitter']['100 Hz']['jitter_p99_ms']
        return (e['hop_ratio'] > 2.0, round(sum(n['cpu_percent'] for n in e['nodes'].values())),
                tail)
    best = min(EXECUTORS, key=score)
    res['best_executor'] = best
    res['hop_ratio'] = res['executors'][best]['hop_ratio']
    sweeps = {'hwcomm': (0.01, 0.005, 0.0025, 0.002, 0.001),
              'agent': (0.04, 0.02, 0.01, 0.005, 0.0025)}
    if quick:
        sweeps = {'hwcomm': (0.01, 0.002), 'agent': (0.04, 0.01)}
    res['rates'] = {}
    for node, periods in sweeps.items():
        rows = []
        for period in periods:
            k += 1
            rows.append(sustained(best, (domain + k) % 100 + 1, base, node, period,
                                  2.0 if quick else 3.0, params=params))
        ok = [1.0 / r['period_s'] for r in rows if r['sustained']]
        res['rates'][node] = {'sweep': rows, 'highest_sustained_hz': max(ok) if ok else None}
    res['hwcomm_100hz_no_overruns'] = any(r['sustained'] and r['period_s'] == 0.01
                                          for r in res['rates']['hwcomm']['sweep'])
    res['logs'] = base
    return res
