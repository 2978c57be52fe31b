"""The match's pure parts: the teams, the goals, the per-goal metrics."""
import math

import numpy as np

from cambada_motion.analysis.bagio import RunData, Series
from cambada_motion.analysis.metrics import Limits
from cambada_motion.tools.experiment.match import (FIELD, GOAL_DISTANCE, goal_metrics, goal_sequence,
                                      namespaces, robot_summary, start_pose)


def test_two_teams_in_namespaces_of_their_own():
    assert namespaces(4) == ['/team_a/robot1', '/team_b/robot1', '/team_a/robot2',
                             '/team_b/robot2']
    a, b = start_pose(0), start_pose(1)
    assert a[0] < 0 < b[0] and a[2] == 0.0 and b[2] == math.pi     # facing each other
    assert len({start_pose(k)[:2] for k in range(10)}) == 10          # no two on one spot


def test_each_robot_has_its_own_repeatable_goals_inside_the_field():
    first = goal_sequence(0, 3, start_pose(3))
    goals = [next(first) for _ in range(20)]
    again = goal_sequence(0, 3, start_pose(3))
    assert goals == [next(again) for _ in range(20)]
    other = goal_sequence(0, 4, start_pose(4))
    assert goals[0] != next(other)
    prev = start_pose(3)[:2]
    for x, y, yaw in goals:
        assert abs(x) <= FIELD[0] and abs(y) <= FIELD[1] and -math.pi <= yaw <= math.pi
        d = math.hypot(x - prev[0], y - prev[1])
        assert GOAL_DISTANCE[0] <= d <= GOAL_DISTANCE[1]
        prev = (x, y)


def _series(t, **cols):
    return Series(np.asarray(t, float), {k: np.asarray(v, float) for k, v in cols.items()})


def test_each_goal_is_measured_on_its_own_window():
    """Two goals: 1 m along x, reached at 1.0 s; then back, not reached before the end."""
    t = np.arange(0.0, 3.0, 0.01)
    x = np.where(t < 1.0, t, np.where(t < 2.0, 1.0, 1.0 - 0.5 * (t - 2.0)))
    zeros = np.zeros_like(t)
    truth = _series(t, x=x, y=zeros, yaw=zeros, vx=zeros, vy=zeros, w=zeros)
    run = RunData(truth=truth, odom=truth, executed=_series([], vx=[], vy=[], w=[]),
                  predicted=_series([], x=[], y=[], yaw=[]),
                  setpoints=_series([], w0=[], w1=[], w2=[]),
                  goals=[(0.0, 1.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0)])
    lim = Limits(v_max=2.0, a_max=3.0, w_max=4.0, alpha_max=10.0, delay=0.165)
    first, second = goal_metrics(run, lim, optimum=lambda s, g: {'rest_optimum_s': 0.9})
    assert first['t_goal'] == 0.0 and abs(first['time_to_goal_s'] - 0.98) < 0.011
    assert first['max_line_deviation_m'] == 0.0
    assert second['t_goal'] == 2.0 and second['time_to_goal_s'] is None
    s = robot_summary({'robot': '/team_a/robot1', 'goals': [first, second]})
    assert s['goals'] == 1 and s['reached'] == 1      # the last one was still under way
    assert abs(s['ratio_median'] - first['time_to_goal_s'] / 0.9) < 1e-12
