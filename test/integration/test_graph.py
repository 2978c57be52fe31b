"""The whole graph: the install, a goal reached, time_optimal's plan, two robots, a killed
runner, the threads' scheduling, an outside clock. Node-level tests: the real executables
of the colcon install, as processes, with the config YAML, over real topics
(scripts/test.sh builds and sources them)."""
import bisect
import math
import os
import signal

import can
import pytest

import msg_defs
from msg_defs.conversions import to_sec
from cambada_motion.can import WheelFrameCodec
from cambada_motion.tools.harness.launcher import NODES, executable, params_file
from cambada_motion.tools.harness.probe import Probe
from graph_support import (STARTUP, pose_of, yaw_error, start, start_sim, sim_probe, ready,
                           _thread_policies)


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
    codec = WheelFrameCodec(os.path.join(os.path.dirname(__file__), '..', '..', 'config',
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
    assert g1.stop(signal.SIGINT) == {'agent': 0, 'hwcomm': 0, 'fake_odometry': 0}
    assert g2.stop(signal.SIGTERM) == {'agent': 0, 'hwcomm': 0, 'fake_odometry': 0}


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


def test_agent_and_fake_odometry_run_their_middleware_threads_real_time(graphs, tmp_path,
                                                                       domain_id):
    """middleware_priority 1 (the default): the Fast DDS threads of the agent and of
    fake_odometry run SCHED_FIFO 1 where this user may (a WARN and the normal scheduler
    where not); the agent's executor thread runs SCHED_FIFO 40 (control_priority) with
    SCHED_RESET_ON_FORK, its other threads stay on the normal scheduler, and the
    diagnostics say which; 0 leaves them all normal. fake_odometry's executor thread
    (the simulated motor boards and camera) runs SCHED_FIFO 45 (simulation_priority)
    whatever its middleware_priority."""
    g = start(graphs, tmp_path, domain_id, agent={}, fake_odometry={'middleware_priority': 0},
              only=True)
    probe = Probe(domain_id=domain_id)
    try:
        root = os.geteuid() == 0
        want = 'middleware SCHED_FIFO 1' if root else 'normal (SCHED_FIFO 1 refused'
        assert probe.wait_for(lambda: (probe.diagnostic('agent', 'scheduling') or '')
                              .startswith(want), STARTUP), probe.diagnostic('agent', 'scheduling')
        sim_want = 'normal; simulation SCHED_FIFO 45' if root else \
            'normal; normal (SCHED_FIFO 45 refused'
        assert probe.wait_for(lambda: (probe.diagnostic('fake_odometry', 'scheduling') or '')
                              .startswith(sim_want), STARTUP), \
            probe.diagnostic('fake_odometry', 'scheduling')
        if root:
            assert 'control SCHED_FIFO 40' in probe.diagnostic('agent', 'scheduling')
        agent = _thread_policies(g.process('agent').proc.pid)
        assert agent['own'] == {(os.SCHED_OTHER, 0)}, agent
        assert agent['main'] == ({(os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, 40)} if root
                                 else {(os.SCHED_OTHER, 0)}), agent
        assert agent['dds'] == ({(os.SCHED_FIFO, 1)} if root else {(os.SCHED_OTHER, 0)}), agent
        sim = _thread_policies(g.process('fake_odometry').proc.pid)
        assert sim['own'] | sim['dds'] == {(os.SCHED_OTHER, 0)}, sim
        assert sim['main'] == ({(os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, 45)} if root
                               else {(os.SCHED_OTHER, 0)}), sim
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
