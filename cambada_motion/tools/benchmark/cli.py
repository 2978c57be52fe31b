"""benchmark: what the pipeline costs — core stages, ROS hops against raw rclpy, jitter,
CPU and memory, and the highest control rates, with both rclpy executors.

    ros2 run cambada_motion benchmark [--json] [--quick]

* **Core stages**: microseconds per call of each stage of the paper's pipeline and of a
  whole agent and HWcomm cycle (``timeit``, best of 5), plus the same kinematics with a
  tiny numpy matrix for comparison.
* **Hops**: for each executor (``single`` = SingleThreadedExecutor, ``events`` =
  rclpy.experimental.EventsExecutor, chosen by ``CAMBADA_MOTION_EXECUTOR``), a minimal
  two-process rclpy ping of the message the graph passes (``cambada_motion.tools.benchmark.ping``),
  then the real graph driving to a goal: each node measures its stamped inputs' latency
  (publish stamp to callback: agent ``cmd_vel_executed``, hwcomm ``cmd_vel`` stamped,
  fake_odometry ``wheel_setpoints``). ``hop_ratio`` = the graph's median hop latency over
  the ping's median, measured in the same run (p99: the median over the per-second
  windows; worst: the worst second's). The better executor: within the 2x goal, the one
  using less CPU, then the smaller tails.
* **Odometry to CAN**: a step in the sensed pose (the benchmark plays the camera) until
  the first CAN frame that answers it (hwcomm's stamp of that cycle). It includes the
  wait for the agent's and hwcomm's next timer ticks (on average half of each period).
* **Jitter** of hwcomm's cycle at 25, 50 and 100 Hz (the executed commands' stamps), CPU
  (share of one core) and memory (RSS) of each node, and the **highest rate** each
  control node sustains (rate within 3 % of nominal, no overrun) in a sweep.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit

import msg_defs
from msg_defs.conversions import to_sec, to_stamp, yaw_to_quaternion

from ...core.cycle_monitor import latency_summary
from ... import dds_env
from ...process import EXECUTOR_ENV
from ...core.hwcomm_cycle import HwcommConfig
from ..harness.launcher import RobotGraph, node_values, robot as robot_description, ros_env
from ..harness.probe import Probe

EXECUTORS = ('single', 'events')
#: The robot's params file (``--params-file``; None = the installed config).
PARAMS_FILE: str | None = None


# --- core stages -----------------------------------------------------------------------

def core_costs(repeat: int = 5, calls: int = 2000) -> dict:
    """Microseconds per call: the best of ``repeat`` timings of ``calls`` calls (a hundredth
    of them for the plan builders and the optimiser)."""
    import numpy as np

    from ...core.agent_cycle import AgentCycle
    from ...core.compensation import chord_arc_compensate
    from ...core.controller import ControllerConfig, PidGains, PoseController
    from ...core.geometry import Pose2D
    from ...core.hwcomm_cycle import HwcommConfig, HwcommCycle
    from ...core.limiters import classic_limit, direction_priority_limit
    from ...core.motion_plan import PlanLimits, fastest_speed, plan_motion
    from ...core.predictor import CommandHistory, ExecutedCommand, predict_pose
    from ...core.saturation import scale_setpoints

    robot = robot_description(PARAMS_FILE)   # the config's robot
    kin = robot.kinematics()
    hist = CommandHistory()
    for k in range(200):                       # 2 s of 100 Hz executed commands
        hist.add(ExecutedCommand(k * 0.01, 1.5, 0.2, 1.0))
    pose = Pose2D(1.0, 2.0, 0.5)

    def ctl(strategy):
        return PoseController(ControllerConfig(
            PidGains(4.0), PidGains(6.0), max_speed=robot.rim_speed,
            max_angular_speed=robot.max_angular_speed, plan_linear_accel=robot.max_linear_accel,
            plan_angular_accel=robot.max_angular_accel, rim_speed=robot.rim_speed,
            robot_radius=robot.robot_radius, strategy=strategy))
    pid, to = ctl('pid'), ctl('time_optimal')
    limits = PlanLimits(robot.max_linear_accel, robot.max_angular_accel,
                        fastest_speed(kin, robot.max_wheel_speed), robot.max_angular_speed,
                        robot.max_wheel_speed)
    goal = Pose2D(0.0, 0.0, 3.0)
    hw = HwcommCycle(HwcommConfig(max_linear_accel=robot.max_linear_accel,
                                  max_angular_accel=robot.max_angular_accel,
                                  max_wheel_speed=robot.max_wheel_speed), kin)
    hw.set_command(1.5, 0.5, 2.0, 0.0)
    t_hw = [0.0]

    def hw_step():
        t_hw[0] += 0.01
        hw.step(t_hw[0])
    from ...core.optimal_plan import Job, OptimizerConfig, TrajectoryOptimizer
    optimizer = TrajectoryOptimizer(OptimizerConfig(limits, tuple(robot.wheel_angles),
                                                    robot.robot_radius, robot.wheel_radius))

    def job_for(start, goal):
        plan = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=limits,
                           kinematics=kin, frame='world', vias=(None,))
        d = math.hypot(goal.x - start.x, goal.y - start.y)
        return Job(0.0, (start.x, start.y, start.theta, 0.0, 0.0, 0.0),
                   (goal.x, goal.y, plan.theta[-1]),
                   (goal.x, goal.y, (goal.x - start.x) / d, (goal.y - start.y) / d), 0.003,
                   plan)
    turn = job_for(Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, 2.967))
    sideways = job_for(Pose2D(3.0, 0.0, math.pi / 2), Pose2D(0.0, 0.0, math.pi / 2))
    optimizer.solve(turn)                      # built once, as the agent's worker at start

    def refine():
        optimizer.solve(turn)

    def refine_sideways():
        optimizer.solve(sideways)
    agent = AgentCycle(ctl('pid'), robot.actuation_delay)
    agent.history = hist
    agent.on_pose(pose, 1.835)
    agent.set_goal(goal)
    m = np.array(kin._m)
    v = np.array([1.5, 0.5, 2.0])
    stages = {
        'chord-arc compensation': lambda: chord_arc_compensate(1.5, 0.5, 2.0, 0.01),
        'classic limiter': lambda: classic_limit((1.0, 0.5), (2.0, -0.5), 0.03),
        'direction-priority limiter': lambda: direction_priority_limit((1.0, 0.5), (2.0, -0.5),
                                                                       0.03),
        'saturation scaling': lambda: scale_setpoints((50.0, -20.0, 10.0),
                                                      robot.max_wheel_speed),
        'inverse kinematics': lambda: kin.inverse(1.5, 0.5, 2.0),
        'forward kinematics': lambda: kin.forward((10.0, -5.0, 3.0)),
        'inverse kinematics, numpy 3x3': lambda: m @ v,
        'predictor (0.165 s of 100 Hz commands)': lambda: predict_pose(pose, 1.835, 2.0, hist,
                                                                       robot.actuation_delay),
        'PID controller': lambda: pid.compute(pose, goal, 0.04),
        'time-optimal controller (plan_output cmd_vel)': lambda: to.compute(
            pose, goal, 0.04, (1.5, 0.2, 1.0)),
        'time-optimal plan, 3 m with a 170 deg turn, world frame': lambda: plan_motion(
            Pose2D(3.0, 0.0, 0.0), (0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 2.967), t0=0.0,
            limits=limits, kinematics=kin, frame='world'),
        'time-optimal plan, the same, body frame, one fraction of a_max': lambda: plan_motion(
            Pose2D(3.0, 0.0, 0.0), (0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 2.967), t0=0.0,
            limits=limits, kinematics=kin, frame='body', accel_fractions=(0.85,)),
        'plan optimiser (IPOPT, N = 40): the same move, from the plan above': refine,
        'plan optimiser (IPOPT, N = 40): 3 m sideways, from its plan': refine_sideways,
        'whole hwcomm cycle': hw_step,
        'whole agent cycle': lambda: agent.step(2.0, 0.04),
    }
    out = {}
    for name, fn in stages.items():
        n = calls if 'plan,' not in name and 'optimiser' not in name else max(1, calls // 100)
        best = min(timeit.repeat(fn, number=n, repeat=repeat)) / n
        out[name] = best * 1e6
    return out


# --- helpers ----------------------------------------------------------------------------

def _proc_stats(pid: int) -> tuple[float, int]:
    """(CPU seconds used so far, RSS KiB)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    rss = 0
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                rss = int(line.split()[1])
    return cpu, rss


#: A cyclictest-like probe, run as its own process under SCHED_FIFO 99 (above every node),
#: one per core, each pinned to its core: it sleeps 1 ms at a time and records each
#: wake-up more than 4 ms late, with its monotonic time. Such a wake-up means nothing on
#: that core could run then: the host of this virtual machine took it, or the kernel did
#: (one probe alone sees only the core it runs on). Prints JSON at the end.
_STALL_PROBE = '''
import json, os, sys, time
seconds, cpu = float(sys.argv[1]), int(sys.argv[2])
try:
    os.sched_setaffinity(0, {cpu})
except OSError:
    pass
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
    fifo = True
except OSError:
    fifo = False
stalls, end = [], time.monotonic() + seconds
t = time.monotonic()
while t < end:
    time.sleep(0.001)
    now = time.monotonic()
    if now - t > 0.005:
        stalls.append((t, now - t - 0.001))
    t = now
print(json.dumps({'fifo': fifo, 'stalls': stalls}))
'''


def _stall_probe(seconds: float) -> list[subprocess.Popen]:
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') \
        else range(os.cpu_count() or 1)
    return [subprocess.Popen([sys.executable, '-c', _STALL_PROBE, str(seconds), str(c)],
                             stdout=subprocess.PIPE, text=True) for c in cpus]


def _stall_result(procs: list[subprocess.Popen]) -> dict:
    """The stalls of every core: count, longest (ms), their times."""
    res = [json.loads(p.communicate(timeout=30)[0]) for p in procs]
    stalls = sorted(st for r in res for st in r['stalls'])
    lat = [d for _, d in stalls]
    return {'fifo': all(r['fifo'] for r in res), 'stalls': len(lat), 'cores': len(res),
            'longest_ms': 1e3 * max(lat) if lat else 0.0,
            'times': [t for t, _ in stalls]}


def _steal() -> float:
    """CPU seconds this (virtual) machine's cores have lost to its host so far: time in
    which nothing here can run, whatever its priority."""
    with open('/proc/stat') as f:
        fields = f.readline().split()
    return int(fields[8]) / os.sysconf('SC_CLK_TCK') if len(fields) > 8 else 0.0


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
           remaps=None) -> RobotGraph:
    os.environ[EXECUTOR_ENV] = executor       # ros_env copies os.environ into the nodes
    return RobotGraph(log_dir, domain_id=domain, overrides=overrides, nodes=nodes,
                      params=PARAMS_FILE,
                      remaps=remaps or {}).start()


def _diag_series(probe: Probe, node: str, key: str, since: float) -> list[float]:
    """Every value of ``key`` in ``node``'s diagnostics received after ``since``."""
    return [float(kv.value) for _, st in probe.diagnostics(node, since) for kv in st.values
            if kv.key == key]


def graph_hops(executor: str, domain: int, base: str, seconds: float) -> dict:
    """The real graph driving to a goal 4 m away and holding it; hop latencies measured
    by the receiving nodes, CPU and memory of each node, hwcomm's jitter."""
    ov = {'agent': {'cmd_vel_stamped': True}, 'hwcomm': {'cmd_vel_stamped': True},
          'fake_odometry': {'initial_x': 4.0}}
    g = _graph(os.path.join(base, f'hops_{executor}'), domain, executor, ov)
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
                fixed_rate: bool = False) -> dict:
    """A step in the sensed pose (published here, as a 25 fps camera) to the first CAN
    frame that answers it. The predictor is off, so the answer to the step is its only
    cause. ``fixed_rate``: the paper's loop (:data:`FIXED_RATE`), which also waits for the
    agent's and hwcomm's next ticks; else the default, a cycle on each frame and command."""
    ov = {'agent': {'use_predictor': False}, 'hwcomm': {}}
    if fixed_rate:
        ov = {n: dict(ov.get(n, {}), **v) for n, v in FIXED_RATE.items()}
    g = _graph(os.path.join(base, f'e2e_{executor}{"_fixed" if fixed_rate else ""}'), domain,
               executor, ov,
               remaps={'fake_odometry': (f'{msg_defs.ODOM.name}:={msg_defs.ODOM_UNRELAYED.name}',)})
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


def hwcomm_jitter(executor: str, domain: int, base: str, period: float, seconds: float) -> dict:
    g = _graph(os.path.join(base, f'jitter_{executor}_{period}'), domain, executor,
               {'hwcomm': {'cycle_period': period}}, nodes=('hwcomm',))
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
              seconds: float) -> dict:
    """Rate and overruns of ``node`` at ``period`` over ``seconds`` (agent: driving to
    a goal 50 m away, so every cycle predicts and controls)."""
    key = 'control_period' if node == 'agent' else 'cycle_period'
    ov = {node: {key: period}, 'fake_odometry': {'initial_x': 50.0}}
    if node == 'agent':     # on its own timer: on odom it would run at the camera's rate
        ov['agent']['control_trigger'] = 'timer'
    g = _graph(os.path.join(base, f'rate_{executor}_{node}_{period}'), domain, executor, ov)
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
         tf: str = 'namespaced') -> dict:
    """``n`` robots (namespaces /robot1 .. /robotN, three nodes each) in one domain on this
    machine, all driving toward a goal 40 m away; over ``seconds`` of driving: CPU and
    RSS of all nodes, hwcomm's and the agent's cycle overruns, and robot1's odometry-to-CAN
    latency (each odom frame's publish time, its stamp + sensing_delay, to the first CAN
    frame stamped at or after the first agent cycle at or after it: the stamp of a
    predicted_pose is its cycle's time + actuation_delay). ``tf``: 'namespaced' (a TF
    tree per robot) or 'shared' (one /tf)."""
    r = robot_description(PARAMS_FILE)
    sensing, d_a = r.sensing_delay, r.actuation_delay
    hw_period = float(node_values('hwcomm', PARAMS_FILE).get('cycle_period', HwcommConfig.cycle_period))
    ov = {'fake_odometry': {'initial_x': 40.0}}
    os.environ[EXECUTOR_ENV] = executor
    # a TF tree per robot (namespaced_tf): with one shared /tf each agent would read every
    # robot's transforms, N times its own
    rules = tuple(f'{a}:={b}' for a, b in msg_defs.NAMESPACED_TF_REMAPS) \
        if tf == 'namespaced' else ()
    remaps = {node: rules for node in ('agent', 'fake_odometry')}
    graphs = [RobotGraph(os.path.join(base, f'team{n}_{executor}'), namespace=f'/robot{i}',
                         domain_id=domain, overrides=ov, params=PARAMS_FILE, remaps=remaps).start()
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


def run_team(sizes, seconds: float, repeat: int = 1, tf: str = 'namespaced') -> dict:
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
                       tf)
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


def run(quick: bool = False) -> dict:
    dds_env.apply()   # the network rule
    base = tempfile.mkdtemp(prefix='benchmark_')
    domain = int(os.environ.get('ROS_DOMAIN_ID') or 50)
    seconds = 3.0 if quick else 6.0
    res = {'core_us': core_costs(), 'executors': {}}
    k = 0
    for ex in EXECUTORS:
        k += 1
        e = {'raw_ping': raw_ping(ex, (domain + k) % 100 + 1, seconds)}
        k += 1
        e.update(graph_hops(ex, (domain + k) % 100 + 1, base, seconds))
        k += 1
        e['odom_to_can'] = odom_to_can(ex, (domain + k) % 100 + 1, base, 10 if quick else 30)
        k += 1
        e['odom_to_can_fixed_rate'] = odom_to_can(ex, (domain + k) % 100 + 1, base,
                                                  10 if quick else 30, fixed_rate=True)
        e['jitter'] = {}
        for hz in (25, 50, 100):
            k += 1
            e['jitter'][f'{hz} Hz'] = hwcomm_jitter(ex, (domain + k) % 100 + 1, base, 1.0 / hz,
                                                    2.0 if quick else 4.0)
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
                                  2.0 if quick else 3.0))
        ok = [1.0 / r['period_s'] for r in rows if r['sustained']]
        res['rates'][node] = {'sweep': rows, 'highest_sustained_hz': max(ok) if ok else None}
    res['hwcomm_100hz_no_overruns'] = any(r['sustained'] and r['period_s'] == 0.01
                                          for r in res['rates']['hwcomm']['sweep'])
    res['logs'] = base
    return res


def _f(v, d=2):
    return '–' if v is None else f'{v:.{d}f}'


def report(res: dict) -> str:
    lines = ['## Core stages (µs per call, best of 5)', '', '| stage | µs |', '|---|---|']
    lines += [f'| {k} | {v:.2f} |' for k, v in res['core_us'].items()]
    lines += ['', '## Hops and latency (ms)', '',
              '| | ' + ' | '.join(res['executors']) + ' |',
              '|---|' + '---|' * len(res['executors'])]

    def row(label, get):
        lines.append(f'| {label} | ' + ' | '.join(get(e) for e in res['executors'].values())
                     + ' |')
    row('raw rclpy ping, median / p99', lambda e: f"{_f(e['raw_ping']['median_ms'], 3)} / "
        f"{_f(e['raw_ping']['p99_ms'], 3)}")
    for hop in next(iter(res['executors'].values()))['hops']:
        row(f'{hop}, median / p99 / worst p99', lambda e, h=hop: (
            f"{_f(e['hops'][h]['median_ms'], 3)} / {_f(e['hops'][h]['p99_ms'], 3)} / "
            f"{_f(e['hops'][h].get('worst_p99_ms'), 3)}"))
    row('**hop_ratio** (graph hop median / ping median)', lambda e: f"**{e['hop_ratio']:.2f}**")
    row('CPU of the three nodes, % of one core', lambda e: (
        f"{sum(n['cpu_percent'] for n in e['nodes'].values()):.1f} %"))
    for key, label in (('odom_to_can', ''), ('odom_to_can_fixed_rate', ', fixed-rate loop')):
        row(f'odometry step to CAN frame{label}, median / p99 / max', lambda e, k=key: (
            f"{_f(e[k]['median_ms'], 1)} / {_f(e[k]['p99_ms'], 1)} / "
            f"{_f(e[k]['max_ms'], 1)} (n={e[k]['count']})"))
    for hz in ('25 Hz', '50 Hz', '100 Hz'):
        row(f'hwcomm at {hz}: rate, jitter std / p99 / max', lambda e, h=hz: (
            f"{e['jitter'][h]['rate_hz']:.1f} Hz, {_f(e['jitter'][h]['jitter_std_ms'], 3)} / "
            f"{_f(e['jitter'][h]['jitter_p99_ms'], 3)} / {_f(e['jitter'][h]['jitter_max_ms'], 3)}"))
    for node in ('agent', 'hwcomm', 'fake_odometry'):
        row(f'{node}: CPU % of a core, RSS MiB', lambda e, n=node: (
            f"{e['nodes'][n]['cpu_percent']:.1f} %, {e['nodes'][n]['rss_mib']:.1f}"))
    lines += ['', f"Better executor: **{res['best_executor']}**; hop_ratio "
              f"{res['hop_ratio']:.2f}.", '', '## Highest sustained control rate '
              f"({res['best_executor']} executor)", '',
              '| node | period (ms) | rate (Hz) | overruns | sustained |', '|---|---|---|---|---|']
    for node, r in res['rates'].items():
        for s in r['sweep']:
            lines.append(f"| {node} | {s['period_s'] * 1e3:g} | {s['rate_hz']:.1f} | "
                         f"{s['overruns']} | {'yes' if s['sustained'] else 'no'} |")
    lines += ['', '; '.join(f"{n}: highest sustained {_f(r['highest_sustained_hz'], 0)} Hz"
                            for n, r in res['rates'].items())]
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='benchmark', description=__doc__.split('\n\n')[0])
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    ap.add_argument('--quick', action='store_true', help='shorter windows (a smoke test)')
    ap.add_argument('--results', metavar='FILE', help='also write the tables into the '
                    'benchmark (or, with --robots, team) section of this results document')
    ap.add_argument('--params-file', help='the robot\'s params file (default: the installed '
                    'config); its /** section describes the robot')
    ap.add_argument('--robots', metavar='N,N,...', help='only the team benchmark: N '
                    'namespaced robots driving on this machine, for each N given (1,2,3,5)')
    ap.add_argument('--tf', choices=('namespaced', 'shared'), default='namespaced',
                    help='with --robots: a TF tree per robot (/tf remapped into each '
                    'namespace, the launch file\'s namespaced_tf:=true; default) or one '
                    'shared /tf that every agent reads')
    ap.add_argument('--startup', type=int, metavar='K',
                    help='only the start-up benchmark: K starts of the graph on the '
                    'simulated clock with the package\'s Fast DDS discovery profile and K '
                    'with Fast DDS\'s defaults')
    ap.add_argument('--repeat', type=int, default=1, metavar='K',
                    help='with --robots: run the whole list K times (default 1)')
    args = ap.parse_args(argv)
    global PARAMS_FILE
    PARAMS_FILE = os.path.abspath(args.params_file) if args.params_file else None
    if args.startup is not None:
        if not 1 <= args.startup <= 50:
            ap.error('--startup: K in 1..50')
        from . import startup
        dds_env.apply()   # the network rule
        res = startup.measure(args.startup)
        print(json.dumps(res) if args.json else startup.report(res))
        if args.results:
            from ..results import demote, write_section
            write_section(args.results, 'startup', 'Start-up (`benchmark --startup`)',
                          demote(startup.report(res), 2), argv)
        return 0
    if args.robots:
        try:
            sizes = [int(v) for v in args.robots.split(',')]
        except ValueError:
            ap.error(f'--robots {args.robots!r}: expected numbers like 1,2,3,5')
        if not sizes or min(sizes) < 1 or max(sizes) > 20:
            ap.error('--robots: each N in 1..20')
        if not 1 <= args.repeat <= 50:
            ap.error('--repeat: K in 1..50')
        res = run_team(sizes, 3.0 if args.quick else 8.0, args.repeat, args.tf)
        print(json.dumps(res) if args.json else report_team(res))
        if args.results:
            from ..results import demote, write_section
            # the shared-tree comparison keeps a section of its own
            name, title = (('team', 'A team on one machine (`benchmark --robots`)')
                           if args.tf == 'namespaced' else
                           ('team-shared-tf', 'A team on one machine, one shared TF tree '
                            '(`benchmark --robots --tf shared`)'))
            write_section(args.results, name, title, demote(report_team(res), 2), argv)
        return 0
    res = run(args.quick)
    print(json.dumps(res) if args.json else report(res))
    if args.results:
        from ..results import demote, write_section
        write_section(args.results, 'benchmark', 'Performance (`benchmark`)',
                      demote(report(res), 1), argv)
    return 0


if __name__ == '__main__':
    sys.exit(main())
