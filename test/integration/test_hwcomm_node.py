"""hwcomm: the stale-cmd_vel brake, a missing CAN bus, the robot's bus from -p, a twist of
the other type. Node-level tests: the real executables of the colcon install, as
processes, with the config YAML, over real topics (scripts/test.sh builds and sources
them)."""
import os
import signal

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
