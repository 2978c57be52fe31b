"""hwcomm: the stale-cmd_vel brake, a missing CAN bus, the robot's bus from -p, a twist of
the other type. Node-level tests: the real executables of the colcon install, as
processes, with the config YAML, over real topics (scripts/test.sh builds and sources
them)."""
import math
import os
import signal
import time

import pytest

import msg_defs
from msg_defs.conversions import to_sec
from cambada_motion.tools.harness.launcher import executable, params_file
from cambada_motion.tools.harness.probe import Probe
from graph_support import (STARTUP, start, start_sim, sim_probe)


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


def _lifecycle(probe, node='hwcomm'):
    from lifecycle_msgs.srv import ChangeState, GetState
    get = probe.node.create_client(GetState, f'{node}/get_state')
    change = probe.node.create_client(ChangeState, f'{node}/change_state')
    assert get.wait_for_service(timeout_sec=STARTUP) and change.wait_for_service(timeout_sec=5.0)

    def state() -> str:
        fut = get.call_async(GetState.Request())
        assert probe.wait_for(fut.done, 5.0)
        return fut.result().current_state.label

    def transition(label: str) -> bool:
        from lifecycle_msgs.msg import Transition
        req = ChangeState.Request()
        req.transition.id = getattr(Transition, f'TRANSITION_{label.upper()}')
        fut = change.call_async(req)
        assert probe.wait_for(fut.done, 5.0)
        return fut.result().success
    return state, transition


def test_hwcomm_is_a_managed_node_that_stops_and_restarts_the_robot_safely(
        graphs, tmp_path, domain_id):
    """autostart: false: unconfigured, nothing moves although the agent has a goal (and it
    sends nothing); configure, activate: the robot drives; deactivate at speed: it brakes
    to rest through the limiter (within v / a_max and the delay) and hwcomm holds zero,
    the agent silent; activate: it drives on to its goal; cleanup: a motors-off frame last,
    the bus closed. Through the lifecycle services, as `ros2 lifecycle set` calls them."""
    import can
    from cambada_motion.can import WheelFrameCodec
    from cambada_motion.share import package_share_file
    log = str(tmp_path / 'can.log')
    start(graphs, tmp_path, domain_id, hwcomm={'autostart': False, 'can_log_file': log},
          agent={}, fake_odometry={})
    probe = Probe(domain_id=domain_id)
    try:
        state, transition = _lifecycle(probe)
        assert state() == 'unconfigured'
        assert probe.wait_for(lambda: probe.last(msg_defs.ODOM) is not None, STARTUP)
        probe.sleep(1.0)                       # the goal's reader matched meanwhile
        probe.send_goal(3.0, 0.0, 0.0, confirm=False)
        probe.sleep(1.0)
        assert not probe.get(msg_defs.CMD_VEL) and not probe.get(msg_defs.CMD_VEL_EXECUTED)
        assert transition('configure') and state() == 'inactive'
        assert transition('activate') and state() == 'active'

        def speed():
            m = probe.last(msg_defs.GROUND_TRUTH)
            return math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y) if m else 0.0
        assert probe.wait_for(lambda: speed() > 1.0, 5.0)
        v, t0 = speed(), time.monotonic()
        assert transition('deactivate') and state() == 'inactive'
        assert probe.wait_for(lambda: speed() < 0.005, 3.0)
        assert time.monotonic() - t0 < v / 3.0 + 0.165 + 0.3       # + the wall clock's hops
        probe.sleep(1.0)
        n_cmd, n_exec = len(probe.get(msg_defs.CMD_VEL)), len(probe.get(msg_defs.CMD_VEL_EXECUTED))
        probe.sleep(1.0)
        assert len(probe.get(msg_defs.CMD_VEL)) == n_cmd          # the agent sends nothing
        assert len(probe.get(msg_defs.CMD_VEL_EXECUTED)) == n_exec
        assert speed() < 0.005
        assert transition('activate')
        assert probe.wait_for(lambda: math.dist(pose_xy(probe), (3.0, 0.0)) < 0.02, 10.0)
        assert transition('deactivate') and transition('cleanup') and state() == 'unconfigured'
        codec = WheelFrameCodec(package_share_file('config', 'cambada_wheels.dbc'))
        frames = list(can.LogReader(log))
        assert frames and int(codec.decode(frames[-1].data)['Enable']) == 0
    finally:
        probe.close()


def pose_xy(probe):
    p = probe.last(msg_defs.GROUND_TRUTH).pose.pose.position
    return p.x, p.y
