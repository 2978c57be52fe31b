"""The node tests' core cases with every fast path switched off
(``CAMBADA_MOTION_FAST_PATHS=off``, :mod:`cambada_motion.fastpaths`): hwcomm publishes in
its cycle through rclpy, the agent and fake_odometry deserialize through rclpy, nothing is
raised to SCHED_FIFO; the robot still reaches its goal, the CAN frames still match the
setpoints, a stale cmd_vel still brakes through the limiter, and each node says once what
it does instead."""
import glob

import pytest

import test_graph
import test_hwcomm_node
from cambada_motion import fastpaths


@pytest.fixture
def fast_paths_off(monkeypatch):
    monkeypatch.setenv(fastpaths.ENV, 'off')     # the nodes' environment (ros_env copies it)


def _logs(tmp_path) -> str:
    return ''.join(open(p).read() for p in glob.glob(str(tmp_path / 'logs' / '*.log')))


def test_a_goal_with_every_fast_path_off(fast_paths_off, graphs, tmp_path, domain_id):
    """On the simulated clock (hwcomm publishes in its cycle there anyway)."""
    test_graph.test_goal_3m_away_with_a_half_turn(graphs, tmp_path, domain_id)
    logs = _logs(tmp_path)
    for name in ('raw_cdr', 'scheduling'):
        assert f'fast path {name} off' in logs, name
    assert 'SCHED_FIFO' not in logs


def test_hwcomm_publishes_in_its_cycle_with_the_fast_path_off(fast_paths_off, graphs,
                                                              tmp_path, domain_id):
    """On the wall clock, where hwcomm otherwise hands its topics to a writer thread."""
    test_hwcomm_node.test_hwcomm_without_its_can_bus_stays_up_and_says_why(
        graphs, tmp_path, domain_id)
    assert 'fast path rcl_publish off' in _logs(tmp_path)


def test_the_stale_cmd_vel_brake_with_every_fast_path_off(fast_paths_off, graphs, tmp_path,
                                                          domain_id):
    test_hwcomm_node.test_stale_cmd_vel_decelerates_to_zero_and_bad_twists_are_ignored(
        graphs, tmp_path, domain_id)
    assert 'fast path raw_cdr off' in _logs(tmp_path)


def test_the_switch():
    import os
    old = os.environ.get(fastpaths.ENV)
    try:
        os.environ[fastpaths.ENV] = 'raw_cdr'
        assert fastpaths.enabled('raw_cdr') and not fastpaths.enabled('rcl_publish')
        os.environ[fastpaths.ENV] = 'off'
        assert not any(fastpaths.enabled(n) for n in fastpaths.NAMES)
        del os.environ[fastpaths.ENV]
        assert all(fastpaths.enabled(n) for n in fastpaths.NAMES)
    finally:
        if old is not None:
            os.environ[fastpaths.ENV] = old
