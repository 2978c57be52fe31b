"""A team of robots on one machine (``benchmark --robots``): N namespaced robots driving at
once, their CPU, overruns and odometry-to-CAN latency, against what the machine alone does."""
from __future__ import annotations

import os
import tempfile
import time

import msg_defs

from ... import dds_env
from ...core.cycle_monitor import latency_summary
from ...core.hwcomm_cycle import HwcommConfig
from ...process import EXECUTOR_ENV
from ..harness.launcher import RobotGraph, node_values, robot as robot_description
from ..harness.probe import Probe
from .machine import _proc_stats, _stall_probe, _stall_result, _steal
from .report import _f


def _status_values(probe: Probe, since: float) -> dict:
    """{status name: [(receive time, {key: value}), ...]} of every node on /diagnostics."""
    out: dict = {}
    for t, arr in probe.received(msg_defs.DIAGNOSTICS):
        if t >= since:
            for st in arr.status:
                out.setdefault(st.name, []).append((t, {kv.key: kv.value for kv in st.values}))
    return out


#: The team benchmark's reader queues: 5 s of robot1's wheel_setpoints at 100 Hz, so a
#: measuring process held up for seconds still loses nothing.
TEAM_PROBE_DEPTH = 500


def team(executor: str, domain: int, base: str, n: int, seconds: float,
         tf: str = 'namespaced', params: str | None = None) -> dict:
    """``n`` robots (namespaces /robot1 .. /robotN, three nodes each) in one domain on this
    machine, all driving toward a goal 40 m away; over ``seconds`` of driving: CPU and
    RSS of all nodes, hwcomm's and the agent's cycle overruns, and robot1's odometry-to-CAN
    latency (each odom frame's publish time, its stamp + sensing_delay, to the first CAN
    frame stamped at or after the first agent cycle at or after it: the stamp of a
    predicted_pose is its cycle's time + actuation_delay). ``tf``: 'namespaced' (a TF
    tree per robot) or 'shared' (one /tf)."""
    r = robot_description(params)
    sensing, d_a = r.sensing_delay, r.actuation_delay
    hw_period = float(node_values('hwcomm', params).get('cycle_period', HwcommConfig.cycle_period))
    ov = {'fake_odometry': {'initial_x': 40.0}}
    os.environ[EXECUTOR_ENV] = executor
    # a TF tree per robot (namespaced_tf): with one shared /tf each agent would read every
    # robot's transforms, N times its own
    rules = tuple(f'{a}:={b}' for a, b in msg_defs.NAMESPACED_TF_REMAPS) \
        if tf == 'namespaced' else ()
    remaps = {node: rules for node in ('agent', 'fake_odometry')}
    graphs = [RobotGraph(os.path.join(base, f'team{n}_{executor}'), namespace=f'/robot{i}',
                         domain_id=domain, overrides=ov, params=params, remaps=remaps).start()
              for i in range(1, n + 1)]
    # One measuring participant: robot1's record, with reader queues deep enough that a
    # held-up measuring process loses nothing (the latency comes from the stamps, so a
    # late delivery does not count, a lost one would), and a node of it in each other
    # robot's namespace that sends that robot its goal. They all stay until the
    # measurement is over: a participant that leaves makes the others' publishers block
    # for about 330 ms now and then for some seconds after, and that must not fall in
    # the window.
    probe = Probe('bench_team', namespace='/robot1', domain_id=domain, depth=TEAM_PROBE_DEPTH,
                  topics=(msg_defs.ODOM, msg_defs.PREDICTED_POSE, msg_defs.WHEEL_SETPOINTS,
                          msg_defs.DIAGNOSTICS), stamps_only=True, autostart=False)
    goal_probes = [Probe(f'bench_goal{i}', namespace=f'/robot{i}', parent=probe,
                         topics=(msg_defs.PREDICTED_POSE,), keep=1) for i in range(2, n + 1)]
    probe.start()
    try:
        for i, (g, p) in enumerate(zip(graphs, [probe] + goal_probes), 1):
            if not (p.wait_for(p.goal_subscribed, 30.0)
                    and p.send_goal(0.0, 0.0, 0.0, timeout=30.0)):
                raise RuntimeError(f'robot{i} did not take its goal (logs: {g.log_dir})')
        names = {f'/robot{i}/{node}' for i in range(1, n + 1) for node in ('agent', 'hwcomm')}
        if not probe.wait_for(lambda: names <= set(_status_values(probe, 0.0)), 10.0):
            raise RuntimeError('no diagnostics from some nodes')
        time.sleep(1.5)                        # up to speed
        procs = [pr for g in graphs for pr in g.processes]
        t0, wall0 = time.monotonic(), time.time()
        usage0 = {pr.proc.pid: _proc_stats(pr.proc.pid) for pr in procs}
        own0 = _proc_stats(os.getpid())[0]
        steal0 = _steal()
        stall_probe = _stall_probe(seconds)
        time.sleep(seconds)
        usage1 = {pr.proc.pid: _proc_stats(pr.proc.pid) for pr in procs}
        own1 = _proc_stats(os.getpid())[0]
        steal1 = _steal()
        dt = time.monotonic() - t0
        stalls = _stall_result(stall_probe)
        time.sleep(1.1)
        alive = all(g.alive() for g in graphs)
        status = _status_values(probe, t0 - 1.2)
        # the odom frames published in the window (ROS time is the system clock here)
        odom = [st for _, st in probe.received(msg_defs.ODOM)
                if wall0 <= st + sensing <= wall0 + dt]
        cmds = sorted(st - d_a for _, st in probe.received(msg_defs.PREDICTED_POSE))
        frames = sorted(st for _, st in probe.received(msg_defs.WHEEL_SETPOINTS))
    finally:
        for p in goal_probes + [probe]:
            p.close()
        for g in graphs:
            g.stop()
    import bisect
    # Each odom frame: from its publication to the first CAN frame of the first agent
    # cycle at or after it, however late (a cycle that came after a newer frame still
    # was the first to bring this frame's news, or newer, to the wheels).
    lat = []
    for st in odom:
        pub = st + sensing
        i = bisect.bisect_left(cmds, pub)
        if i < len(cmds):
            j = bisect.bisect_left(frames, cmds[i])
            if j < len(frames):
                lat.append(frames[j] - pub)
    # wheel_setpoints of robot1 that the measuring probe missed: stamps further apart
    # than 1.5 hwcomm periods (a lost frame would lengthen the latency of the odom frames
    # before it; a late hwcomm cycle counts too, and shows as an overrun)
    window = [f for f in frames if wall0 <= f <= wall0 + dt]
    missed = sum(1 for a, b in zip(window, window[1:]) if b - a > 1.5 * hw_period)
    overruns, worst, late_windows = {}, {}, []
    for name, series in status.items():
        kind = name.rsplit('/', 1)[-1]
        if kind in ('agent', 'hwcomm') and len(series) >= 2:
            overruns[kind] = overruns.get(kind, 0) + int(series[-1][1]['overruns']) \
                - int(series[0][1]['overruns'])
            if kind == 'hwcomm':   # each window (the second before t) with late cycles
                for (_, a), (t, b) in zip(series, series[1:]):
                    if int(b['overruns']) > int(a['overruns']):
                        late_windows.append(t)
            for key in ('cycle_max_interval_ms', 'cycle_max_work_ms'):
                for _, v in series[1:]:
                    if key in v:
                        worst[f'{kind}_{key}'] = max(worst.get(f'{kind}_{key}', 0.0),
                                                     float(v[key]))
    # a late hwcomm window that a machine stall explains: one within it (1 s + slack)
    stalls['late_hwcomm_windows'] = len(late_windows)
    stalls['late_hwcomm_windows_with_a_stall'] = sum(
        any(t - 1.3 <= ts <= t for ts in stalls['times']) for t in late_windows)
    kinds = {}
    for g in graphs:
        for pr in g.processes:
            k = pr.proc.pid
            kinds[pr.name] = kinds.get(pr.name, 0.0) + 100.0 * (usage1[k][0] - usage0[k][0]) / dt
    return {'robots': n, 'nodes': len(procs), 'all_alive': alive,
            'cpu_percent': sum(100.0 * (usage1[k][0] - usage0[k][0]) / dt for k in usage1),
            'rss_mib': sum(v[1] for v in usage1.values()) / 1024.0,
            'hwcomm_overruns': overruns.get('hwcomm'), 'agent_overruns': overruns.get('agent'),
            'cpu_percent_by_node': kinds, 'worst_ms': worst,
            'steal_percent': 100.0 * (steal1 - steal0) / dt, 'machine_stalls': stalls,
            'odom_to_can': latency_summary(lat), 'probe_missed_frames': missed,
            'probe_cpu_percent': 100.0 * (own1 - own0) / dt}


#: The team goal the report checks each run against: no hwcomm overrun at 100 Hz and an
#: odometry-to-CAN p99 within this (ms).
TEAM_P99_GOAL_MS = 15.0


def team_goal_met(row: dict) -> bool:
    return row['hwcomm_overruns'] == 0 and row['odom_to_can']['p99_ms'] <= TEAM_P99_GOAL_MS


def run_team(sizes, seconds: float, repeat: int = 1, tf: str = 'namespaced',
             params: str | None = None) -> dict:
    """The team benchmark for each N in ``sizes``, the whole list ``repeat`` times (a
    run's figures depend on what else the machine does then: say how often a goal holds,
    not what one run showed)."""
    dds_env.apply()   # the network rule
    base = tempfile.mkdtemp(prefix='benchmark_team_')
    domain = int(os.environ.get('ROS_DOMAIN_ID') or 50)
    ex = os.environ.get(EXECUTOR_ENV, 'events')
    rows, idle, k = [], [], 0
    for run in range(1, repeat + 1):
        # the machine alone first: how often it stalls with nothing of ours running
        stalls = _stall_result(_stall_probe(seconds))
        idle.append({'stalls': stalls['stalls'], 'longest_ms': stalls['longest_ms']})
        for n in sizes:
            k += 1
            row = team(ex, (domain + k) % 100 + 1, os.path.join(base, f'run{run}'), n, seconds,
                       tf, params)
            rows.append(dict(row, run=run))
    return {'executor': ex, 'seconds': seconds, 'repeat': repeat, 'tf': tf, 'team': rows,
            'idle_stalls': idle, 'logs': base}


def report_team(res: dict) -> str:
    repeat = res.get('repeat', 1)
    lines = [f"## A team on one machine ({res['executor']} executor, "
             f"{res.get('tf', 'shared')} TF, {res['seconds']:g} s of driving each"
             + (f", {repeat} runs of each size" if repeat > 1 else '') + ')', '',
             '| robots | run | nodes | CPU, % of one core (agents / hwcomms / fake_odometry) | '
             'RSS (MiB) | hwcomm overruns | agent overruns | worst hwcomm cycle interval / '
             'work (ms) | odometry to CAN, median / p99 / max (ms) | machine stalls > 4 ms '
             '(longest) | host steal (% of one core) | measuring process: CPU (% of one '
             'core) / robot1 frames missed | all alive |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    rows = sorted(res['team'], key=lambda r: (r['robots'], r.get('run', 1)))
    for r in rows:
        o, by, w = r['odom_to_can'], r.get('cpu_percent_by_node', {}), r.get('worst_ms', {})
        st = r.get('machine_stalls', {})
        lines.append(
            f"| {r['robots']} | {r.get('run', 1)} | {r['nodes']} | {r['cpu_percent']:.0f} % ("
            + ' / '.join(f"{by.get(k, 0.0):.0f}" for k in ('agent', 'hwcomm', 'fake_odometry'))
            + f") | {r['rss_mib']:.0f} | {r['hwcomm_overruns']} | {r['agent_overruns']} | "
            f"{_f(w.get('hwcomm_cycle_max_interval_ms'), 1)} / "
            f"{_f(w.get('hwcomm_cycle_max_work_ms'), 1)} | "
            f"{_f(o['median_ms'], 1)} / {_f(o['p99_ms'], 1)} / {_f(o['max_ms'], 1)} "
            f"(n={o['count']}) | {st.get('stalls', '-')} ({_f(st.get('longest_ms'), 1)}) | "
            f"{_f(r.get('steal_percent'), 1)} | "
            f"{_f(r.get('probe_cpu_percent'), 0)} / {r.get('probe_missed_frames', '-')} | "
            f"{'yes' if r['all_alive'] else 'no'} |")
    lines += ['', 'hwcomm runs under SCHED_FIFO (its `thread_priority`, default 50) when this '
              'user may, and the agents\' and fake_odometry\'s middleware threads at 1 '
              '(`middleware_priority`); the machine-stall probe is a SCHED_FIFO 99 process '
              'on each core, pinned to it, that sleeps 1 ms at a time and counts wake-ups '
              'more than 4 ms late (nothing on that core could run then). An overrun: a '
              'cycle starting more than half a period late, or working longer than a '
              'period. The measuring process (one DDS participant: robot1\'s record and a '
              'goal sender in each namespace) is not among the nodes\' CPU; a missed frame '
              'is a gap of more than 1.5 hwcomm periods between the wheel_setpoints stamps '
              'it received (which would lengthen the latency it computes). Odometry to CAN, '
              'per odom frame of robot1: from its publication (stamp + sensing_delay) to the '
              'first wheel_setpoints of the first agent cycle at or after it, however late.',
              '']
    idle = res.get('idle_stalls')
    if idle:
        lines += [f"The machine alone, nothing of this package running, for {res['seconds']:g} s "
                  f"before each round of runs: machine stalls > 4 ms "
                  f"{', '.join(str(i['stalls']) for i in idle)} (longest "
                  f"{max(i['longest_ms'] for i in idle):.1f} ms). A stall of more than about "
                  f"5 ms when a hwcomm cycle is due makes it late (an overrun), at any "
                  f"number of robots.", '']
    for n in sorted({r['robots'] for r in rows}):
        runs = [r for r in rows if r['robots'] == n]
        met = [r for r in runs if team_goal_met(r)]
        missed = [r for r in runs if not team_goal_met(r)]
        stalled = sum(1 for r in missed if r.get('machine_stalls', {}).get('stalls'))
        lines.append(
            f"- {n} robot{'s' if n > 1 else ''}: no hwcomm overrun and odometry to CAN p99 "
            f"≤ {TEAM_P99_GOAL_MS:g} ms in **{len(met)} of {len(runs)}** run"
            f"{'s' if len(runs) > 1 else ''}"
            + (f"; of the {len(missed)} that missed, {stalled} had a machine stall"
               if missed else '') + '.')
    return '\n'.join(lines)
