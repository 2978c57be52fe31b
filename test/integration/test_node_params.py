"""Parameters of every node: refused live, refused at start-up, the robot read from the
shared section. Node-level tests: the real executables of the colcon install, as
processes, with the config YAML, over real topics (scripts/test.sh builds and sources
them)."""

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import msg_defs
from msg_defs.conversions import to_sec
from cambada_motion.tools.harness.launcher import RobotGraph, params_file
from cambada_motion.tools.harness.probe import Probe
from graph_support import (STARTUP, start, _call, _services_ready)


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
        assert '[FATAL]' in log and f'[{node}]: not started' in log, log   # its own logger
        assert 'Traceback' not in log, log


@pytest.mark.parametrize('node', ['agent', 'hwcomm'])
def test_a_bad_command_line_is_one_line_not_a_traceback(node, tmp_path):
    """A mistyped --params-file: one FATAL line and exit 2; --ros-args --help: the usage,
    exit 0."""
    import subprocess
    from cambada_motion.tools.harness.launcher import executable, ros_env
    bad = subprocess.run([executable(node), '--ros-args', '--params-file',
                          str(tmp_path / 'no_such.yaml')], env=ros_env(), capture_output=True,
                         text=True, timeout=STARTUP)
    out = bad.stdout + bad.stderr
    assert bad.returncode == 2 and 'not started' in out and 'YAML' in out, out
    assert 'Traceback' not in out, out
    helped = subprocess.run([executable(node), '--ros-args', '--help'], env=ros_env(),
                            capture_output=True, text=True, timeout=STARTUP)
    out = helped.stdout + helped.stderr
    assert helped.returncode == 0 and 'usage:' in out and 'Traceback' not in out, out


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
