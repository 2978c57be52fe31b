"""Node-level tests: the real executables of the colcon install, as processes, with the
config YAML, talking over real topics. Needs `. scripts/env.sh` after `colcon build`
(scripts/test.sh does both)."""
import bisect
import math
import os
import signal
import time

import can
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import msg_defs
from msg_defs.conversions import quaternion_to_yaw, to_sec, yaw_to_quaternion
from cambada_motion.can import WheelFrameCodec
from cambada_motion.tools.harness.launcher import NODES, RobotGraph, executable, params_file
from cambada_motion.tools.harness.probe import Probe

STARTUP = 20.0     # s: generous, 2 cores may be busy


def pose_of(odom):
    p = odom.pose.pose
    return p.position.x, p.position.y, quaternion_to_yaw(p.orientation)


def yaw_error(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


@pytest.fixture
def graphs():
    started = []
    yield started
    for g in started:
        codes = g.stop()
        assert all(c == 0 for c in codes.values()), codes


def start(graphs, tmp_path, domain_id, namespace='', **overrides):
    g = RobotGraph(str(tmp_path / 'logs'), namespace=namespace, domain_id=domain_id,
                   overrides=overrides, nodes=tuple(n for n in NODES if n in overrides
                                                    or not overrides.get('only'))).start()
    graphs.append(g)
    return g


#: The nodes' parameters on the simulated clock (docs/simulated-time.md).
SIM = {'use_sim_time': True, 'lockstep': True}


def start_sim(graphs, tmp_path, domain_id, namespace='', only=False, **overrides):
    """:func:`start` on the simulated clock: every node of the graph in lockstep."""
    nodes = [n for n in NODES if n in overrides or not only]
    return start(graphs, tmp_path, domain_id, namespace, only=only,
                 **{n: {**overrides.get(n, {}), **SIM} for n in nodes})


def sim_probe(*args, graphs=(), children=(), **kwargs):
    """A lockstep Probe (``args``/``kwargs`` as Probe's) with a clock driver for the nodes
    of ``graphs`` attached and started: from then on its waits run simulated time, and a
    timeout is a bound in simulated seconds, the same on every run. ``children``: the
    Probe keywords of further probes sharing its participant, returned after it."""
    from cambada_motion.tools.harness.clock import LockstepDriver
    probe = Probe(*args, lockstep=True, autostart=False, **kwargs)
    kids = [Probe(parent=probe, lockstep=True, **kw) for kw in children]
    probe.start()
    driver = LockstepDriver(probe.node, [f'{g.namespace}/{n}' for g in graphs for n in g.nodes],
                            observers=[k.node for k in kids])
    driver.start()
    for p in (probe, *kids):
        p.driver = driver
    return (probe, *kids) if kids else probe


def ready(probe, timeout=STARTUP):
    assert probe.wait_for(lambda: probe.goal_subscribed() and probe.last(msg_defs.ODOM) is not None
                          and probe.last(msg_defs.GROUND_TRUTH) is not None
                          and probe.last(msg_defs.CMD_VEL_EXECUTED) is not None, timeout)


def test_install_layout_through_the_ament_index():
    from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                             get_packages_with_prefixes)
    assert 'cambada_motion' in get_packages_with_prefixes()
    prefix = get_package_prefix('cambada_motion')
    for node in ('agent', 'hwcomm', 'fake_odometry'):
        path = os.path.join(prefix, 'lib', 'cambada_motion', node)
        assert os.access(path, os.X_OK), path
        assert executable(node) == path
    share = get_package_share_directory('cambada_motion')
    for f in ('package.xml', 'config/cambada_motion.yaml', 'config/cambada_wheels.dbc',
              'launch/cambada_motion.launch.py'):
        assert os.path.isfile(os.path.join(share, f)), f
    assert params_file().startswith(share)


def test_goal_3m_away_with_a_half_turn(graphs, tmp_path, domain_id):
    """Moves toward the goal; feedback reaches the agent; CAN frames match the setpoints;
    arrives within 2 cm and 2 deg; exits cleanly."""
    frames = str(tmp_path / 'frames.log')
    g = start_sim(graphs, tmp_path, domain_id, fake_odometry={'initial_x': 3.0},
                  hwcomm={'can_log_file': frames}, agent={})
    probe = sim_probe(domain_id=domain_id, graphs=[g])
    try:
        ready(probe)
        t_goal = probe.now()
        assert probe.send_goal(0.0, 0.0, math.pi)

        def at_goal():
            m = probe.last(msg_defs.GROUND_TRUTH)
            x, y, th = pose_of(m)
            return math.hypot(x, y) < 0.02 and yaw_error(th, math.pi) < math.radians(2.0)
        # toward the goal first
        assert probe.wait_for(lambda: pose_of(probe.last(msg_defs.GROUND_TRUTH))[0] < 2.5, 5.0)
        assert probe.wait_for(at_goal, 15.0)
        # stays there for a second
        n = len(probe.get(msg_defs.GROUND_TRUTH))
        assert probe.wait_for(lambda: len(probe.get(msg_defs.GROUND_TRUTH)) > n + 100, 5.0)
        truth = probe.get(msg_defs.GROUND_TRUTH)
        inside = [math.hypot(*pose_of(m)[:2]) < 0.02
                  and yaw_error(pose_of(m)[2], math.pi) < math.radians(2.0) for m in truth]
        assert all(inside[n:]), [(round(math.hypot(*pose_of(m)[:2]), 4),
                                  round(math.degrees(yaw_error(pose_of(m)[2], math.pi)), 2))
                                 for m, ok in zip(truth[n:], inside[n:]) if not ok][:5]
        first = max(i for i, ok in enumerate(inside) if not ok) + 1
        arrival = to_sec(truth[first].header.stamp) - t_goal
        x, y, th = pose_of(truth[-1])
        print(f'\n3 m + 180 deg: arrived {arrival:.2f} s after the goal; final error '
              f'{math.hypot(x, y) * 1000:.2f} mm, {math.degrees(yaw_error(th, math.pi)):.3f} deg')
        assert arrival < 5.0
        # the executed commands reached the agent
        assert probe.wait_for(
            lambda: int(probe.diagnostic('agent', 'executed_commands_received') or 0) > 100, 3.0)
        setpoints = probe.get(msg_defs.WHEEL_SETPOINTS)
    finally:
        probe.close()
    codes = g.stop()
    assert codes == {'agent': 0, 'hwcomm': 0, 'fake_odometry': 0}
    codec = WheelFrameCodec(os.path.join(os.path.dirname(__file__), '..', 'config',
                                         'cambada_wheels.dbc'))
    by_time = {round(f.timestamp, 6): f for f in can.LogReader(frames)}
    matched = 0
    frame_times = sorted(by_time)
    for js in setpoints:
        t = round(to_sec(js.header.stamp), 6)
        f = by_time.get(t)
        if f is None:
            # The writer's one-frame mailbox: a frame not yet sent when the next cycle's
            # arrived (a cycle on a fresh cmd_vel right after a regular one) is replaced
            # by it, so the newer setpoints reach the bus within a few milliseconds.
            nxt = frame_times[bisect.bisect_right(frame_times, t):][:1]
            assert nxt and nxt[0] - t < 0.005, f'setpoints of {t} without a CAN frame'
            continue
        assert f.arbitration_id == codec.frame_id
        assert codec.wheels(f.data) == pytest.approx(list(js.velocity), abs=0.005 + 1e-9)
        matched += 1
    assert matched > 200
    # the last frame turned the motors off
    last = max(by_time.values(), key=lambda f: f.timestamp)
    assert codec.decode(last.data)['Enable'] == 0


def test_time_optimal_sends_a_plan_that_hwcomm_follows_and_cmd_vel_takes_over(
        graphs, tmp_path, domain_id):
    """strategy time_optimal: the agent publishes motion_plan (MultiDOFJointTrajectory in
    odom, first point at stamp = its cycle + d_a), hwcomm drives by it and the robot
    arrives; a teleop cmd_vel afterwards takes over from the plan."""
    g = start_sim(graphs, tmp_path, domain_id, fake_odometry={'initial_x': 2.0},
                  agent={'strategy': 'time_optimal'}, hwcomm={})
    topics = (msg_defs.GROUND_TRUTH, msg_defs.ODOM, msg_defs.CMD_VEL_EXECUTED,
              msg_defs.MOTION_PLAN, msg_defs.PREDICTED_POSE, msg_defs.DIAGNOSTICS)
    probe = sim_probe(domain_id=domain_id, topics=topics, graphs=[g])
    try:
        ready(probe)
        assert probe.wait_for(lambda: probe.node.count_subscribers(
            msg_defs.MOTION_PLAN.name) >= 2, STARTUP)    # hwcomm's and this probe's
        assert probe.send_goal(0.0, 0.0, math.pi / 2)
        assert probe.wait_for(lambda: probe.last(msg_defs.MOTION_PLAN) is not None, 5.0)
        plan = probe.last(msg_defs.MOTION_PLAN)
        assert plan.header.frame_id == 'odom' and list(plan.joint_names) == ['base_link']
        assert len(plan.points) >= 10
        assert all(len(p.transforms) == 1 and len(p.velocities) == 1 for p in plan.points)
        assert probe.wait_for(lambda: probe.diagnostic('hwcomm', 'command_source') == 'plan'
                              and probe.diagnostic('agent', 'output') == 'motion_plan', 5.0)

        def at_goal():
            x, y, th = pose_of(probe.last(msg_defs.GROUND_TRUTH))
            return math.hypot(x, y) < 0.02 and yaw_error(th, math.pi / 2) < math.radians(2.0)
        assert probe.wait_for(at_goal, 10.0)
        assert int(probe.diagnostic('hwcomm', 'rejected_motion_plan') or 0) == 0
        # teleop at 100 Hz against the agent's plans at 25 Hz: hwcomm drives by the newest
        # input, so the teleop moves the robot off the goal
        moved = False
        for _ in range(300):
            probe.send_twist(1.0, 0.0, 0.0)
            if probe.wait_for(lambda: math.hypot(*pose_of(probe.last(msg_defs.GROUND_TRUTH))[:2])
                              > 0.05, 0.01, period=0.002):
                moved = True
                break
        assert moved
        # hwcomm counts the plans in its diagnostics, once a second: the next one that
        # comes after the drive
        assert probe.wait_for(lambda: int(probe.diagnostic('hwcomm', 'motion_plans_received')
                                          or 0) > 10, 3.0), probe.diagnostic('hwcomm')
    finally:
        probe.close()


def test_two_namespaced_robots_without_cross_talk(graphs, tmp_path, domain_id):
    g1 = start_sim(graphs, tmp_path, domain_id, '/robot1', agent={}, hwcomm={},
                   fake_odometry={'initial_x': 0.0, 'initial_y': 0.0})
    # robot2 speaks TwistStamped on cmd_vel, as Nav2 with enable_stamped_cmd_vel would
    g2 = start_sim(graphs, tmp_path, domain_id, '/robot2', agent={'cmd_vel_stamped': True},
                   hwcomm={'cmd_vel_stamped': True},
                   fake_odometry={'initial_x': 0.0, 'initial_y': 5.0})
    topics = (msg_defs.ODOM, msg_defs.GROUND_TRUTH, msg_defs.CMD_VEL_EXECUTED,
              msg_defs.PREDICTED_POSE)
    p1, p2 = sim_probe('probe1', '/robot1', domain_id, topics=topics, graphs=[g1, g2],
                       children=[dict(name='probe2', namespace='/robot2', topics=topics,
                                      publishes=(msg_defs.GOAL_POSE,))])
    try:
        ready(p1)
        ready(p2)
        assert p1.send_goal(1.0, 0.0, 0.0)
        assert p2.send_goal(-1.0, 5.0, math.pi / 2)

        def near(p, gx, gy, gth):
            x, y, th = pose_of(p.last(msg_defs.GROUND_TRUTH))
            return math.hypot(x - gx, y - gy) < 0.02 and yaw_error(th, gth) < math.radians(2)
        assert p1.wait_for(lambda: near(p1, 1.0, 0.0, 0.0), 15.0)
        assert p2.wait_for(lambda: near(p2, -1.0, 5.0, math.pi / 2), 15.0)
        assert max(abs(pose_of(m)[1]) for m in p1.get(msg_defs.GROUND_TRUTH)) < 0.05
        assert min(pose_of(m)[1] for m in p2.get(msg_defs.GROUND_TRUTH)) > 4.95
        types = dict(p1.node.get_topic_names_and_types())
        assert types['/robot2/cmd_vel'] == ['geometry_msgs/msg/TwistStamped'] or \
            'geometry_msgs/msg/TwistStamped' in types['/robot2/cmd_vel']
        # every endpoint of a robot's topics belongs to a node of that robot's namespace
        node = p1.node
        for ns in ('/robot1', '/robot2'):
            for topic in ('cmd_vel', 'cmd_vel_executed', 'wheel_setpoints', 'odom', 'goal_pose'):
                ends = node.get_publishers_info_by_topic(f'{ns}/{topic}') + \
                    node.get_subscriptions_info_by_topic(f'{ns}/{topic}')
                assert ends and {e.node_namespace for e in ends} == {ns}, (ns, topic)
            assert node.count_publishers(f'{ns}/odom') == 1
        for topic in ('/cmd_vel', '/odom'):   # nothing of theirs in the root namespace
            assert not {e.node_namespace for e in node.get_publishers_info_by_topic(topic)
                        } & {'/robot1', '/robot2'}
    finally:
        p2.close()
        p1.close()
    g1.signal_all(signal.SIGINT)      # both clocks have stopped: all at once
    g2.signal_all(signal.SIGTERM)
    assert g1.wait() == {'agent': 0, 'hwcomm': 0, 'fake_odometry': 0}
    assert g2.wait() == {'agent': 0, 'hwcomm': 0, 'fake_odometry': 0}


def _call(probe, future, timeout=5.0):
    assert probe.wait_for(future.done, timeout)
    return future.result()


def _services_ready(probe, client, timeout=STARTUP) -> bool:
    """The node's parameter services answer: found, then a harmless call answered. Found
    is not enough: the first request once got no reply at all (a fresh-clone CI run
    here; presumably sent before the server's reply writer had matched this client's
    reader), so ask again, a second at a time."""
    end = time.monotonic() + timeout
    if not client.wait_for_services(timeout_sec=timeout):
        return False
    while time.monotonic() < end:
        if probe.wait_for(client.get_parameters(['use_sim_time']).done, 1.0):
            return True
    return False


def test_bad_parameters_are_rejected_and_the_last_good_value_kept(graphs, tmp_path, domain_id):
    g = start(graphs, tmp_path, domain_id, hwcomm={}, only=True)
    probe = Probe(domain_id=domain_id)
    try:
        client = AsyncParameterClient(probe.node, 'hwcomm')
        assert _services_ready(probe, client)
        res = _call(probe, client.set_parameters([Parameter('limiter', value='magic')]))
        assert not res.results[0].successful and 'not one of' in res.results[0].reason
        res = _call(probe, client.set_parameters([Parameter('cycle_period', value=5.0)]))
        assert not res.results[0].successful
        got = _call(probe, client.get_parameters(['limiter', 'cycle_period']))
        assert got.values[0].string_value == 'direction_priority'
        assert got.values[1].double_value == 0.01
        res = _call(probe, client.set_parameters([Parameter('limiter', value='classic')]))
        assert res.results[0].successful
        got = _call(probe, client.get_parameters(['limiter']))
        assert got.values[0].type == ParameterType.PARAMETER_STRING
        assert got.values[0].string_value == 'classic'
        # a new cycle period takes effect while running
        res = _call(probe, client.set_parameters([Parameter('cycle_period', value=0.02)]))
        assert res.results[0].successful
        n = len(probe.get(msg_defs.CMD_VEL_EXECUTED)) + 2
        assert probe.wait_for(lambda: len(probe.get(msg_defs.CMD_VEL_EXECUTED)) > n + 20, 5.0)
        stamps = [to_sec(m.header.stamp) for m in probe.get(msg_defs.CMD_VEL_EXECUTED)[n:]]
        gaps = sorted(b - a for a, b in zip(stamps, stamps[1:]))
        assert gaps[len(gaps) // 2] == pytest.approx(0.02, abs=0.003)
    finally:
        probe.close()
    assert g.alive()
    assert 'cycle_period rejected' not in g.processes[0].log()


#: (node, the value given in its params file, what the exit's reason must say)
BAD_AT_START_UP = [
    ('hwcomm', {'max_linear_accel': -5.0},
     'parameter max_linear_accel = -5.0 refused: -5.0 is below the minimum 0.01 '
     '(range [0.01, 100.0])'),
    ('hwcomm', {'cycle_period': 0.0}, 'parameter cycle_period = 0.0 refused'),
    ('hwcomm', {'wheel_angles': [0.0, 0.0, 0.0]}, 'singular'),
    ('hwcomm', {'cycle_period': 0.5}, 'cycle_period 0.5 s too long for chord-arc'),
    ('agent', {'sensing_delay': 5.0}, 'parameter sensing_delay = 5.0 refused: 5.0 is above '
     'the maximum'),
    ('agent', {'strategy': 'fastest'}, "parameter strategy = 'fastest' refused"),
    ('fake_odometry', {'max_wheel_speed': -1.0}, 'parameter max_wheel_speed = -1.0 refused'),
    ('hwcomm', {'thread_priority': 120}, 'parameter thread_priority = 120 refused'),
]


def test_a_bad_value_at_start_up_stops_the_node_with_the_reason(tmp_path, domain_id):
    """No node runs on defaults nobody chose: exit status 2, the field, value and range."""
    runs = []
    for k, (node, values, _) in enumerate(BAD_AT_START_UP):
        g = RobotGraph(str(tmp_path / f'logs{k}'), domain_id=domain_id,
                       overrides={node: values}, nodes=(node,)).start()
        runs.append(g)
    for g, (node, values, reason) in zip(runs, BAD_AT_START_UP):
        p = g.process(node)
        try:
            code = p.proc.wait(STARTUP)
        finally:
            g.stop()
        log = p.log()
        assert code == 2, (node, values, log)
        assert 'not started' in log and reason in log, (node, values, log)
        assert 'Traceback' not in log, log

def test_stale_cmd_vel_decelerates_to_zero_and_bad_twists_are_ignored(graphs, tmp_path, domain_id):
    g = start_sim(graphs, tmp_path, domain_id, hwcomm={'cmd_timeout': 0.3}, fake_odometry={},
                  only=True)
    probe = sim_probe(domain_id=domain_id, graphs=[g])
    try:
        assert probe.wait_for(lambda: probe.node.count_subscribers('cmd_vel') > 0
                              and probe.last(msg_defs.CMD_VEL_EXECUTED) is not None, STARTUP)
        probe.send_twist(float('nan'), 0.0, 0.0)      # refused, not crashed on
        assert probe.wait_for(lambda: probe.diagnostic('hwcomm', 'rejected_cmd_vel') == '1', 3.0)

        def speed():
            return probe.last(msg_defs.CMD_VEL_EXECUTED).twist.linear.x
        for _ in range(200):                            # teleop at 100 Hz until fast
            probe.send_twist(1.0, 0.0, 0.0)
            if probe.wait_for(lambda: speed() > 1.0 - 1e-9, 0.01):
                break
        assert speed() == pytest.approx(1.0)
        n = len(probe.get(msg_defs.CMD_VEL_EXECUTED))
        t_last = to_sec(probe.last(msg_defs.CMD_VEL_EXECUTED).header.stamp)
        # silence: after cmd_timeout it brakes through the limiter, 3 m/s^2 -> 0.33 s
        assert probe.wait_for(lambda: speed() == 0.0, 0.3 + 1.0 / 3.0 + 0.05)
        msgs = probe.get(msg_defs.CMD_VEL_EXECUTED)[n:]
        v = [m.twist.linear.x for m in msgs]
        t = [to_sec(m.header.stamp) for m in msgs]
        stopped = t[v.index(0.0)] - t_last
        # the timeout, then a_max = 3 m/s^2 from 1 m/s, to the cycle (10 ms)
        assert 0.3 + 1.0 / 3.0 - 0.011 <= stopped <= 0.3 + 1.0 / 3.0 + 0.011, stopped
        for i in range(1, len(v)):     # a_max = 3 m/s^2 per cycle
            assert -1e-9 <= v[i - 1] - v[i] <= 3.0 * (t[i] - t[i - 1]) + 1e-9
        assert sum(1 for a, b in zip(v, v[1:]) if a > b) > 20      # braked gradually
        assert g.alive()
    finally:
        probe.close()


def test_hwcomm_without_its_can_bus_stays_up_and_says_why(graphs, tmp_path, domain_id):
    g = start(graphs, tmp_path, domain_id, hwcomm={'can_interface': 'socketcan',
                                                   'can_channel': 'no_such_can9'}, only=True)
    probe = Probe(domain_id=domain_id)
    try:
        assert probe.wait_for(lambda: any(
            st.level == b'\x02' and 'unavailable' in st.message
            for arr in probe.get(msg_defs.DIAGNOSTICS) for st in arr.status), STARTUP)
        assert probe.wait_for(lambda: probe.last(msg_defs.CMD_VEL_EXECUTED) is not None, 5.0)
    finally:
        probe.close()
    assert g.alive()
    assert 'unavailable' in g.processes[0].log()


def test_the_readmes_robot_command_opens_the_bus_given_with_p(tmp_path, domain_id):
    """``hwcomm --ros-args --params-file <installed config> -p can_interface:=socketcan
    -p can_channel:=can0``, as the README gives it: the bus named on the command line is
    the one hwcomm opens (here there is no can0, so it says that, naming it), it says which
    bus at start, and a virtual bus with no simulated robot is a WARN, never a silent OK."""
    import subprocess
    from cambada_motion import dds_env
    env = dds_env.apply(dict(os.environ))
    env['ROS_DOMAIN_ID'] = str(domain_id)
    runs = {}
    for name, extra in (('can0', ['-p', 'can_interface:=socketcan', '-p', 'can_channel:=can0']),
                        ('virtual', ['-p', 'thread_priority:=0'])):
        log = open(tmp_path / f'{name}.log', 'w')
        runs[name] = (subprocess.Popen([executable('hwcomm'), '--ros-args', '--params-file',
                                        params_file(), *extra, '-r', f'__ns:=/{name}'],
                                       env=env, stdout=log, stderr=subprocess.STDOUT), log)
    probe = Probe(domain_id=domain_id, namespace='/can0')
    other = Probe(domain_id=domain_id, namespace='/virtual')
    try:
        assert probe.wait_for(lambda: probe.diagnostic('hwcomm', 'can_interface') == 'socketcan'
                              and probe.diagnostic('hwcomm', 'can_channel') == 'can0', STARTUP)
        assert probe.wait_for(lambda: (st := probe.diagnostic('hwcomm')) is not None
                              and st.level == b'\x02' and 'can0' in st.message, 5.0)
        assert other.wait_for(lambda: (st := other.diagnostic('hwcomm')) is not None
                              and st.level == b'\x01' and 'virtual' in st.message, STARTUP)
        # the default thread_priority 50: SCHED_FIFO where this user may, else a WARN and
        # the normal scheduler; -p thread_priority:=0 is the normal scheduler, silently
        fifo = probe.diagnostic('hwcomm', 'scheduling')
        assert fifo == 'SCHED_FIFO 50' if os.geteuid() == 0 else \
            fifo.startswith('normal (SCHED_FIFO 50 refused'), fifo
        assert other.diagnostic('hwcomm', 'scheduling') == 'normal'
    finally:
        probe.close()
        other.close()
        for proc, log in runs.values():
            proc.send_signal(signal.SIGINT)
            assert proc.wait(10.0) == 0
            log.close()
    text = (tmp_path / 'can0.log').read_text()
    assert 'CAN bus: interface socketcan, channel can0' in text, text
    assert 'CAN bus: interface virtual' in (tmp_path / 'virtual.log').read_text()


def test_a_killed_runner_leaves_no_nodes_behind(tmp_path, domain_id):
    import subprocess
    import sys
    import time
    code = ('import sys, time\n'
            'from cambada_motion.tools.harness.launcher import RobotGraph\n'
            f'g = RobotGraph({str(tmp_path)!r}, domain_id={domain_id}).start()\n'
            'print(" ".join(str(p.proc.pid) for p in g.processes), flush=True)\n'
            'time.sleep(60)\n')
    parent = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    pids = [int(x) for x in parent.stdout.readline().split()]
    assert len(pids) == 3
    parent.kill()
    parent.wait()

    def gone(pid):
        try:
            with open(f'/proc/{pid}/stat') as f:
                return f.read().split()[2] == 'Z'
        except FileNotFoundError:
            return True
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not all(map(gone, pids)):
        time.sleep(0.05)
    assert all(map(gone, pids))


def test_bad_parameters_of_each_kind_are_refused_live(graphs, tmp_path, domain_id):
    """A negative acceleration limit, a zero cycle period, a delay outside the supported
    range, a margin above 1, singular wheel geometry, a wrong type, through ``ros2 param
    set``: refused with the reason, last good values kept, the nodes go on."""
    g = start(graphs, tmp_path, domain_id, only=True, hwcomm={}, agent={})
    probe = Probe(domain_id=domain_id)
    try:
        hw = AsyncParameterClient(probe.node, 'hwcomm')
        ag = AsyncParameterClient(probe.node, 'agent')
        assert _services_ready(probe, hw)
        assert _services_ready(probe, ag)
        cases = [(hw, Parameter('max_linear_accel', value=-1.0), 'out of range'),
                 (hw, Parameter('cycle_period', value=0.0), 'out of range'),
                 (hw, Parameter('wheel_angles', value=[0.0, 0.0, 0.0]), 'singular'),
                 (hw, Parameter('wheel_angles', value=[0.0, 2.0, 4.0, 5.0]), 'needs 3'),
                 (hw, Parameter('cycle_period', value='fast'), ''),
                 (ag, Parameter('sensing_delay', value=5.0), 'out of range'),
                 (ag, Parameter('actuation_delay', value=-0.1), 'out of range'),
                 (ag, Parameter('plan_decel_fraction', value=1.5), 'out of range')]
        for client, prm, reason in cases:
            res = _call(probe, client.set_parameters([prm]))
            assert not res.results[0].successful, prm.name
            assert reason in res.results[0].reason, (prm.name, res.results[0].reason)
        got = _call(probe, hw.get_parameters(['max_linear_accel', 'cycle_period']))
        assert [v.double_value for v in got.values] == [3.0, 0.01]
        got = _call(probe, ag.get_parameters(['sensing_delay', 'actuation_delay']))
        assert [v.double_value for v in got.values] == [0.12, 0.045]
        assert probe.wait_for(lambda: probe.last(msg_defs.CMD_VEL_EXECUTED) is not None, 5.0)
        assert g.alive()
    finally:
        probe.close()
    logs = {p.name: p.log() for p in g.processes}
    assert 'singular' in logs['hwcomm']   # (out-of-range values rclpy refuses itself)


def test_every_node_reads_the_robot_from_the_params_files_shared_section(graphs, tmp_path,
                                                                         domain_id):
    """A params file with a_max 5 m/s^2 and C 40 rad/s in /** (test_robot.py checks the
    tools): each node that uses them declares them with those values."""
    import yaml
    with open(params_file()) as f:
        doc = yaml.safe_load(f)
    doc['/**']['ros__parameters'].update(max_linear_accel=5.0, max_wheel_speed=40.0)
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(doc))
    g = RobotGraph(str(tmp_path / 'logs'), domain_id=domain_id, params=str(path)).start()
    graphs.append(g)
    probe = Probe(domain_id=domain_id)
    try:
        for node, names in (('agent', ['max_linear_accel', 'max_wheel_speed']),
                            ('hwcomm', ['max_linear_accel', 'max_wheel_speed']),
                            ('fake_odometry', ['max_wheel_speed'])):
            client = AsyncParameterClient(probe.node, node)
            assert _services_ready(probe, client), node
            got = _call(probe, client.get_parameters(names), timeout=STARTUP)
            assert [v.double_value for v in got.values] == [5.0, 40.0][-len(names):], \
                (node, got.values)
    finally:
        probe.close()


def test_a_twist_publisher_to_a_stamped_hwcomm_is_reported(graphs, tmp_path, domain_id):
    """hwcomm set for TwistStamped never receives a plain Twist (DDS matches by type): it
    says so, naming the publisher, instead of ignoring it silently."""
    g = start(graphs, tmp_path, domain_id, hwcomm={'cmd_vel_stamped': True},
              fake_odometry={}, only=True)
    probe = Probe('teleop', domain_id=domain_id)     # publishes a plain Twist on cmd_vel
    try:
        assert probe.wait_for(lambda: (st := probe.diagnostic('hwcomm')) is not None
                              and st.level == b'\x01' and 'other type' in st.message
                              and '/teleop' in st.message, STARTUP)
    finally:
        probe.close()
    assert 'publishes /cmd_vel, but hwcomm takes geometry_msgs/msg/TwistStamped' in \
        g.process('hwcomm').log()


def test_tf_in_a_namespace_and_a_goal_in_map(graphs, tmp_path, domain_id):
    """/tf carries robot2/odom -> robot2/base_link at the camera rate (25 Hz) or faster,
    stamped as odom; a goal given in ``map``, with map -> robot2/odom on /tf_static, is
    taken into odom and reached; a goal in a frame /tf does not know is refused."""
    from geometry_msgs.msg import TransformStamped
    g = start_sim(graphs, tmp_path, domain_id, namespace='/robot2')
    probe = sim_probe('probe2', '/robot2', domain_id, graphs=[g],
                      topics=(msg_defs.GROUND_TRUTH, msg_defs.ODOM, msg_defs.TF,
                              msg_defs.DIAGNOSTICS, msg_defs.CMD_VEL_EXECUTED,
                              msg_defs.PREDICTED_POSE),
                      publishes=(msg_defs.GOAL_POSE, msg_defs.TF_STATIC))
    try:
        ready(probe)
        static = TransformStamped()          # map -> robot2/odom: 2 m ahead, turned 90 deg
        static.header.frame_id, static.child_frame_id = 'map', 'robot2/odom'
        static.transform.translation.x = 2.0
        static.transform.rotation = yaw_to_quaternion(math.pi / 2)
        probe.publish(msg_defs.TF_STATIC, msg_defs.TF_STATIC.type(transforms=[static]))
        def ours():
            return [(to_sec(t.header.stamp), t) for m in probe.get(msg_defs.TF)
                    for t in m.transforms if t.header.frame_id == 'robot2/odom'
                    and t.child_frame_id == 'robot2/base_link']
        t0 = probe.now()
        # stamped at the camera's exposure: up to the sensing delay (0.12 s) behind
        assert probe.wait_for(lambda: any(s >= t0 + 2.0 for s, _ in ours()), 2.2)
        recent = [s for s, _ in ours() if s >= t0]
        assert len(recent) / (max(recent) - min(recent)) >= 24.0       # >= the camera rate
        odom_stamps = {to_sec(m.header.stamp) for m in probe.get(msg_defs.ODOM)}
        assert all(s in odom_stamps for s, _ in ours()[-20:])      # stamped as the odom
        assert probe.last(msg_defs.ODOM).header.frame_id == 'robot2/odom'
        # map (0, 1) with yaw 0 is robot2/odom (1, 2) with yaw -90 deg
        assert probe.send_goal(0.0, 1.0, 0.0, frame='map', timeout=10.0)
        assert probe.wait_for(lambda: math.dist(pose_of(probe.last(msg_defs.GROUND_TRUTH))[:2],
                                                (1.0, 2.0)) < 0.02, 10.0)
        assert yaw_error(pose_of(probe.last(msg_defs.GROUND_TRUTH))[2], -math.pi / 2) < 0.05
        probe.send_goal(0.0, 0.0, 0.0, frame='nowhere', confirm=False)
        assert probe.wait_for(lambda: 'nowhere' in (probe.diagnostic('agent', 'last_rejection')
                                                    or ''), 3.0)
    finally:
        probe.close()


def test_the_agent_measures_its_delay_while_driving(graphs, tmp_path, domain_id):
    """A robot of 0.200 s whole delay, an agent configured for 0.165 s, a camera stamping
    on receipt: driving random goals, the agent's diagnostics report the measured delay
    within 3 ms (on the simulated clock no hop adds to it), with its interval and
    state; with adapt, the delay in use follows."""
    import random
    g = start_sim(graphs, tmp_path, domain_id,
                  fake_odometry={'sensing_delay': 0.155, 'stamp_mode': 'receive'},
                  agent={'delay_estimation': 'adapt', 'use_odom_stamps': False})
    probe = sim_probe(domain_id=domain_id, graphs=[g])
    rng = random.Random(3)
    try:
        ready(probe)

        def state():
            return {k: probe.diagnostic('agent', k) for k in (
                'estimated_delay_s', 'estimated_delay_ci_s', 'delay_estimate_state',
                'delay_in_use_s')}
        deadline = probe.now() + 40.0
        while probe.now() < deadline:
            x, y, _ = pose_of(probe.last(msg_defs.GROUND_TRUTH))
            a = rng.uniform(-math.pi, math.pi)
            goal = (max(-3, min(3, x + 2 * math.cos(a))), max(-3, min(3, y + 2 * math.sin(a))),
                    rng.uniform(-math.pi, math.pi))
            probe.send_goal(*goal)
            probe.wait_for(lambda: math.dist(pose_of(probe.last(msg_defs.GROUND_TRUTH))[:2],
                                             goal[:2]) < 0.03, 6.0)
            s = state()
            if s['delay_estimate_state'] == 'locked' and s['delay_in_use_s'] and \
                    abs(float(s['delay_in_use_s']) - 0.2) < 0.004:
                break
        s = state()
        assert s['delay_estimate_state'] in ('converging', 'locked'), s
        assert abs(float(s['estimated_delay_s']) - 0.2) <= 0.003 + 0.002, s
        assert 0.0 <= float(s['estimated_delay_ci_s']) <= 0.003, s
        assert abs(float(s['delay_in_use_s']) - 0.2) < 0.004, s     # adapted from 0.165
    finally:
        probe.close()


def test_ground_truth_stays_complete_when_the_simulator_pauses(graphs, tmp_path, domain_id):
    """fake_odometry stopped for 0.5 s (SIGSTOP, as a process blocked inside the
    middleware): once it runs again it publishes the ground_truth samples it missed, at
    their own times, so the record has no hole (the drills measure stops on it) and it
    says so in its log."""
    g = start(graphs, tmp_path, domain_id, fake_odometry={}, only=True)
    probe = Probe(domain_id=domain_id, topics=(msg_defs.GROUND_TRUTH,))
    try:
        assert probe.wait_for(lambda: len(probe.get(msg_defs.GROUND_TRUTH)) > 20, STARTUP)
        proc = g.process('fake_odometry').proc
        t_stop = time.time()
        proc.send_signal(signal.SIGSTOP)
        probe.wait_for(lambda: time.time() > t_stop + 0.5, 1.0)   # a pause, not a wait
        proc.send_signal(signal.SIGCONT)
        assert probe.wait_for(lambda: any(to_sec(m.header.stamp) > t_stop + 1.0
                                          for m in probe.get(msg_defs.GROUND_TRUTH)), 5.0)
        stamps = [to_sec(m.header.stamp) for m in probe.get(msg_defs.GROUND_TRUTH)]
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        assert max(gaps) < 0.05, max(gaps)      # 100 Hz: nothing of the 0.5 s is missing
        assert all(g_ > 0.0 for g_ in gaps)     # in order
    finally:
        probe.close()
    assert 'simulation paused for' in g.process('fake_odometry').log()


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir('/proc'):
        if d.isdigit():
            try:
                with open(f'/proc/{d}/stat') as f:
                    stat = f.read()
            except OSError:
                continue
            if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def test_a_killed_agent_leaves_no_worker_behind(graphs, tmp_path, domain_id):
    """The agent's delay estimation and time_optimal's plan optimiser run in worker
    processes. An agent killed with SIGKILL (a crash) takes them along instead of leaving
    orphans (66 MB each for the estimation's). The optimiser reports itself ready in the
    agent's diagnostics, and its plans drive the robot (optimizer_taken)."""
    g = start(graphs, tmp_path, domain_id,
              agent={'delay_window': 2.0, 'strategy': 'time_optimal'},
              hwcomm={}, fake_odometry={})
    probe = Probe(domain_id=domain_id)
    try:
        ready(probe)
        assert probe.wait_for(lambda: probe.diagnostic('agent', 'plan_optimizer_state')
                              == 'ready', 20.0), probe.diagnostic('agent')
        agent = g.process('agent').proc.pid
        workers: list[int] = []
        goals = [0]

        def workers_up():
            if len(workers) < 2:
                goals[0] += 1
                probe.send_goal(3.0 if goals[0] % 2 else 0.0, 0.0, 0.0, confirm=False)
            workers[:] = _children(agent)
            return len(workers) >= 2
        deadline = time.monotonic() + 30.0
        while not workers_up() and time.monotonic() < deadline:
            probe.wait_for(lambda: False, 2.0)    # drive back and forth meanwhile
        assert len(workers) >= 2, f'the agent started workers {workers}, not both'
        assert probe.wait_for(lambda: int(probe.diagnostic('agent', 'optimizer_taken') or 0)
                              >= 1, 10.0), probe.diagnostic('agent')
        g.kill('agent')
        assert probe.wait_for(lambda: not any(os.path.exists(f'/proc/{w}') for w in workers),
                              5.0), f'orphaned worker(s) {workers}'
        restarted = time.monotonic()
        g.restart('agent')
        # up again (its diagnostics) before the fixture stops it: a SIGINT during its
        # imports would end it with KeyboardInterrupt, not a clean exit
        assert probe.wait_for(lambda: probe.diagnostics('agent', restarted), 30.0)
    finally:
        probe.close()


def _idle_worker(agent: int) -> int | None:
    """The agent's spawned worker whose every thread runs SCHED_IDLE, or None."""
    for c in _children(agent):
        try:
            with open(f'/proc/{c}/cmdline') as f:
                cmd = f.read()
            tids = [int(t) for t in os.listdir(f'/proc/{c}/task')]
            idle = all(os.sched_getscheduler(t) == os.SCHED_IDLE for t in tids)
        except OSError:
            continue
        if 'spawn_main' in cmd and idle:
            return c
    return None


def test_the_delay_worker_starts_with_the_agent_and_runs_on_idle_time(graphs, tmp_path,
                                                                      domain_id):
    """The delay estimation's worker is started with the agent, before any goal: its own
    start (its imports, before it can lower its priority) must not fall on the first
    motion. Then every thread of it runs SCHED_IDLE: in the team benchmark the lazily
    started worker took the CPU from the agents. (Its one BLAS thread: test_process.py.)"""
    g = start(graphs, tmp_path, domain_id, agent={'delay_estimation': 'monitor'}, only=True)
    agent = g.process('agent').proc.pid
    probe = Probe(domain_id=domain_id)
    try:
        assert probe.wait_for(lambda: _idle_worker(agent), STARTUP), \
            f'no SCHED_IDLE worker among {_children(agent)}'
    finally:
        probe.close()


def test_turning_the_delay_estimation_on_starts_its_worker_at_once(graphs, tmp_path,
                                                                   domain_id):
    """Off at start: no worker. Turned on by the parameter: the worker starts then, not at
    the first estimate of a motion, and runs SCHED_IDLE."""
    g = start(graphs, tmp_path, domain_id, agent={'delay_estimation': 'off'}, only=True)
    agent = g.process('agent').proc.pid
    probe = Probe(domain_id=domain_id)
    try:
        client = AsyncParameterClient(probe.node, 'agent')
        assert _services_ready(probe, client)
        assert _idle_worker(agent) is None, 'a worker with the estimation off'
        res = _call(probe, client.set_parameters([Parameter('delay_estimation',
                                                            value='monitor')]))
        assert res.results[0].successful, res.results[0].reason
        assert probe.wait_for(lambda: _idle_worker(agent), STARTUP), \
            f'no SCHED_IDLE worker among {_children(agent)}'
    finally:
        probe.close()


def _thread_policies(pid: int) -> dict:
    """{thread name: {(policy, priority), ...}} of a process (from /proc)."""
    out: dict = {}
    for t in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{t}/comm') as f:
                name = f.read().strip()
            p = (os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority)
        except OSError:
            continue
        kind = 'dds' if name.startswith('dds.') else 'main' if int(t) == pid else 'own'
        out.setdefault(kind, set()).add(p)
    return out


def test_agent_and_fake_odometry_run_their_middleware_threads_real_time(graphs, tmp_path,
                                                                       domain_id):
    """middleware_priority 1 (the default): the Fast DDS threads of the agent and of
    fake_odometry run SCHED_FIFO 1 where this user may (a WARN and the normal scheduler
    where not); the agent's executor thread runs SCHED_FIFO 40 (control_priority) with
    SCHED_RESET_ON_FORK, its other threads stay on the normal scheduler, and the
    diagnostics say which; 0 leaves them all normal."""
    g = start(graphs, tmp_path, domain_id, agent={}, fake_odometry={'middleware_priority': 0},
              only=True)
    probe = Probe(domain_id=domain_id)
    try:
        root = os.geteuid() == 0
        want = 'middleware SCHED_FIFO 1' if root else 'normal (SCHED_FIFO 1 refused'
        assert probe.wait_for(lambda: (probe.diagnostic('agent', 'scheduling') or '')
                              .startswith(want), STARTUP), probe.diagnostic('agent', 'scheduling')
        assert probe.wait_for(lambda: probe.diagnostic('fake_odometry', 'scheduling')
                              == 'normal', STARTUP)
        if root:
            assert 'control SCHED_FIFO 40' in probe.diagnostic('agent', 'scheduling')
        agent = _thread_policies(g.process('agent').proc.pid)
        assert agent['own'] == {(os.SCHED_OTHER, 0)}, agent
        assert agent['main'] == ({(os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, 40)} if root
                                 else {(os.SCHED_OTHER, 0)}), agent
        assert agent['dds'] == ({(os.SCHED_FIFO, 1)} if root else {(os.SCHED_OTHER, 0)}), agent
        sim = _thread_policies(g.process('fake_odometry').proc.pid)
        assert sim['own'] | sim['main'] | sim['dds'] == {(os.SCHED_OTHER, 0)}, sim
    finally:
        probe.close()


def test_nodes_on_an_outside_simulators_clock_and_without_one(graphs, tmp_path, domain_id):
    """use_sim_time without lockstep: no /clock, and every node says so (a WARN status
    within a few seconds) and publishes no odometry; then a /clock from another program (as
    Gazebo's) and the simulated robot runs on it, its stamps in simulated time."""
    sim = {'use_sim_time': True}
    start(graphs, tmp_path, domain_id, agent=sim, hwcomm=sim, fake_odometry=sim)
    probe = Probe(domain_id=domain_id)
    try:
        def warned(node):
            st = probe.diagnostic(node)
            return st is not None and st.level == b'\x01' and 'no /clock' in st.message
        assert probe.wait_for(lambda: all(warned(n) for n in NODES), STARTUP)
        assert probe.last(msg_defs.ODOM) is None
        clock = probe.advertise(msg_defs.CLOCK)
        from rosgraph_msgs.msg import Clock
        t_ns = 1_000_000_000

        def tick() -> bool:       # 10 ms of simulated time per call
            nonlocal t_ns
            t_ns += 10_000_000
            m = Clock()
            m.clock.sec, m.clock.nanosec = divmod(t_ns, 1_000_000_000)
            clock.publish(m)
            return probe.last(msg_defs.ODOM) is not None
        assert probe.wait_for(tick, 10.0, period=0.005)
        stamp = to_sec(probe.last(msg_defs.ODOM).header.stamp)
        assert 0.0 < stamp <= t_ns * 1e-9          # simulated time, not the wall clock
    finally:
        probe.close()
