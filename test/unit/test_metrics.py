"""Metric functions on hand-made trajectories with known answers, and the bound by hand."""
import math

import numpy as np
import pytest

from cambada_motion.analysis.bagio import RunData, Series
from cambada_motion.analysis.metrics import (Limits, bang_bang_time, line_deviation, overshoot,
                                             prediction_errors, run_metrics,
                                             time_to_goal)


def test_bang_bang_by_hand():
    # 3 m at 2.2 m/s, 3 m/s^2: v^2/a = 1.613 < 3, so 3/2.2 + 2.2/3
    assert bang_bang_time(3.0, 2.2, 3.0) == pytest.approx(1.363636 + 0.733333, abs=1e-5)
    # 1 m: triangle, 2 sqrt(1/3)
    assert bang_bang_time(1.0, 2.2, 3.0) == pytest.approx(1.154701, abs=1e-6)
    # pi rad at 4 rad/s, 10 rad/s^2: 16/10 = 1.6 < pi, so pi/4 + 0.4
    assert bang_bang_time(math.pi, 4.0, 10.0) == pytest.approx(1.185398, abs=1e-6)
    assert bang_bang_time(0.0, 1.0, 1.0) == 0.0


def test_line_deviation_and_overshoot_by_hand():
    x = np.array([3.0, 2.0, 1.0, 0.0, -0.05, 0.0])
    y = np.array([0.0, 0.1, -0.2, 0.0, 0.0, 0.0])
    d = line_deviation(x, y, (3.0, 0.0), (0.0, 0.0))
    assert d == pytest.approx([0, 0.1, 0.2, 0, 0, 0])
    assert overshoot(x, y, (3.0, 0.0), (0.0, 0.0)) == pytest.approx(0.05)
    # a diagonal line: the point (1, 0) is 1/sqrt(2) from the line y = x
    assert line_deviation([1.0], [0.0], (0.0, 0.0), (2.0, 2.0))[0] == pytest.approx(1 / math.sqrt(2))


def test_time_to_goal_needs_staying():
    t = np.arange(0.0, 3.0, 0.5)             # 0 .. 2.5
    x = np.array([1.0, 0.5, 0.0, 0.05, 0.01, 0.0])
    zeros = np.zeros_like(t)
    # enters at 1.0 s, leaves at 1.5 s, back at 2.0 s and stays: 2.0 s from t0 = 0
    assert time_to_goal(t, x, zeros, zeros, (0, 0, 0), 0.0) == pytest.approx(2.0)
    # heading off by 3 deg at the end: never arrived ...
    yaw = zeros.copy()
    yaw[-1] = math.radians(3.0)
    assert time_to_goal(t, x, zeros, yaw, (0, 0, 0), 0.0) is None
    # ... unless the heading is not checked (Fig. 9)
    assert time_to_goal(t, x, zeros, yaw, (0, 0, 0), 0.0, check_yaw=False) == pytest.approx(2.0)


def test_prediction_error_interpolates_the_truth():
    e = prediction_errors([0.5, 1.5, 9.0], [0.5, 1.0, 0.0], [0.0, 0.1, 0.0],
                          np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 2.0]), np.zeros(3))
    assert e == pytest.approx([0.0, math.hypot(0.5, 0.1)])   # 9.0 is outside the truth


def _series(t, **cols):
    return Series(np.asarray(t, float), {k: np.asarray(v, float) for k, v in cols.items()})


def test_run_metrics_on_a_hand_made_run():
    t = np.linspace(10.0, 13.0, 301)
    s = np.clip((t - 10.0) / 2.0, 0.0, 1.0)            # straight from (2, 0) to (0, 0) in 2 s
    x, y = 2.0 - 2.0 * s, 0.1 * np.sin(np.pi * s)       # with a 10 cm bump
    truth = _series(t, x=x, y=y, yaw=np.zeros_like(t), vx=0 * t, vy=0 * t, w=0 * t)
    pred = _series(t[::10] - 0.0, x=x[::10] + 0.01, y=y[::10], yaw=0 * t[::10])
    empty = _series([], vx=[], vy=[], w=[])
    run = RunData(truth, truth, empty, pred, _series([], w0=[], w1=[], w2=[]),
                  goals=[(10.0, 0.0, 0.0, 0.0)])
    m = run_metrics(run, Limits(2.2, 3.0, 4.0, 10.0, 0.165),
                    optimum=lambda start, goal: {'optimum_s': 1.5, 'start': start, 'goal': goal})
    assert m['max_line_deviation_m'] == pytest.approx(0.1, abs=1e-4)
    # the bump is a half sine: RMS over the move 0.1/sqrt(2) (arrival ends the window)
    assert m['rms_line_deviation_m'] == pytest.approx(0.1 / math.sqrt(2), rel=0.03)
    assert m['overshoot_m'] == 0.0 and m['final_error_m'] == pytest.approx(0.0, abs=1e-12)
    # within 2 cm once x < 0.02: s > 0.99, t > 11.98
    assert m['time_to_goal_s'] == pytest.approx(1.98, abs=0.011)
    assert m['prediction_error_m'] == pytest.approx(0.01, abs=1e-9)
    assert m['optimum_s'] == 1.5 and m['start'] == (2.0, 0.0, 0.0)   # the move handed over


def test_a_robot_bag_without_ground_truth_in_a_namespace(tmp_path):
    """As `ros2 bag record` on a robot writes it: /robot1/odom and /robot1/goal_pose only."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from cambada_motion.analysis.bagio import read_run
    ts = get_typestore(Stores.ROS2_JAZZY)
    Time, Header = ts.types['builtin_interfaces/msg/Time'], ts.types['std_msgs/msg/Header']
    Pose, Point = ts.types['geometry_msgs/msg/Pose'], ts.types['geometry_msgs/msg/Point']
    Quat = ts.types['geometry_msgs/msg/Quaternion']
    Vec = ts.types['geometry_msgs/msg/Vector3']

    def header(t):
        return Header(stamp=Time(sec=int(t), nanosec=int(round((t % 1) * 1e9))), frame_id='odom')

    def pose(x):
        return Pose(position=Point(x=x, y=0.0, z=0.0), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0))
    path = tmp_path / 'robot_bag'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        odom_c = w.add_connection('/robot1/odom', 'nav_msgs/msg/Odometry', typestore=ts)
        goal_c = w.add_connection('/robot1/goal_pose', 'geometry_msgs/msg/PoseStamped', typestore=ts)
        goal = ts.types['geometry_msgs/msg/PoseStamped'](header=header(100.0), pose=pose(0.0))
        w.write(goal_c, 100_000_000_000, ts.serialize_cdr(goal, 'geometry_msgs/msg/PoseStamped'))
        Odom = ts.types['nav_msgs/msg/Odometry']
        PwC = ts.types['geometry_msgs/msg/PoseWithCovariance']
        TwC = ts.types['geometry_msgs/msg/TwistWithCovariance']
        Tw = ts.types['geometry_msgs/msg/Twist']
        for i in range(101):                      # 1 m to the goal in 2 s, at 50 Hz
            t = 99.9 + i * 0.04
            x = max(0.0, 1.0 - max(0.0, t - 100.0) / 2.0)
            m = Odom(header=header(t), child_frame_id='base_link',
                     pose=PwC(pose=pose(x), covariance=np.zeros(36)),
                     twist=TwC(twist=Tw(linear=Vec(x=0.0, y=0.0, z=0.0),
                                        angular=Vec(x=0.0, y=0.0, z=0.0)),
                               covariance=np.zeros(36)))
            w.write(odom_c, int(t * 1e9), ts.serialize_cdr(m, 'nav_msgs/msg/Odometry'))
    run = read_run(str(path), '/robot1')
    assert run.truth_is_odom and len(run.truth) == 101
    m = run_metrics(run, Limits(2.2, 3.0, 4.0, 10.0, 0.165),
                    optimum=lambda start, goal: {'optimum_s': 1.5, 'start': start, 'goal': goal})
    assert m['time_to_goal_s'] == pytest.approx(1.96, abs=0.041)   # x < 2 cm from t = 101.96
    assert m['max_line_deviation_m'] == 0.0 and m['prediction_error_m'] is None
