"""core/navigation.py: arrival, the time remaining and the timeout, by hand."""
import math

import pytest

from cambada_motion.core import navigation
from cambada_motion.core.geometry import Pose2D


def test_rest_to_rest_by_hand():
    # 2 m at 2.2 m/s and 3 m/s^2: cruising, 2 / 2.2 + 2.2 / 3 = 1.6424 s
    assert navigation.rest_to_rest(2.0, 2.2, 3.0) == pytest.approx(2.0 / 2.2 + 2.2 / 3.0)
    # 1 m is shorter than 2.2^2 / 3 = 1.61 m: a triangle, 2 sqrt(1 / 3) = 1.1547 s
    assert navigation.rest_to_rest(1.0, 2.2, 3.0) == pytest.approx(2.0 * math.sqrt(1.0 / 3.0))
    assert navigation.rest_to_rest(-1.0, 2.2, 3.0) == navigation.rest_to_rest(1.0, 2.2, 3.0)
    assert navigation.rest_to_rest(0.0, 2.2, 3.0) == 0.0


def test_time_remaining_is_the_longer_of_translation_and_turn():
    # 0.1 m (0.365 s) against a half turn at 4 rad/s and 10 rad/s^2: pi/4 + 0.4 = 1.185 s
    t = navigation.time_remaining(Pose2D(0.1, 0.0, 0.0), Pose2D(0.0, 0.0, math.pi - 1e-9),
                                  2.2, 3.0, 4.0, 10.0)
    assert t == pytest.approx((math.pi - 1e-9) / 4.0 + 0.4)
    assert navigation.timeout(t) == pytest.approx(3.0 * t + 3.0)


def test_arrived_needs_both_poses_within_the_tolerance_and_the_robot_at_rest():
    goal = Pose2D(1.0, 2.0, 0.5)
    near = Pose2D(1.01, 2.01, 0.52)
    far = Pose2D(1.03, 2.0, 0.5)
    assert navigation.arrived(near, near, goal, (0.0, 0.0, 0.0), 0.02, 0.035)
    assert not navigation.arrived(near, far, goal, (0.0, 0.0, 0.0), 0.02, 0.035)
    assert not navigation.arrived(far, near, goal, (0.0, 0.0, 0.0), 0.02, 0.035)
    assert not navigation.arrived(near, near, goal, (0.06, 0.0, 0.0), 0.02, 0.035)  # crossing
    assert not navigation.arrived(near, near, goal, (0.0, 0.0, 0.3), 0.02, 0.035)
    assert navigation.arrived(near, near, goal, (0.01, 0.0, 0.05), 0.02, 0.035)  # noise
    assert not navigation.arrived(Pose2D(1.0, 2.0, 0.6), near, goal, (0.0,) * 3, 0.02, 0.035)


def test_arrival_holds_for_a_second_on_end():
    s = navigation.Settle()
    assert s.hold == 1.0
    assert not s.update(10.0, True)
    assert not s.update(10.99, True)
    assert s.update(11.0, True)
    assert not s.update(11.5, False)      # off the goal: it starts again
    assert not s.update(12.0, True)
    assert not s.update(12.9, True)
    s.reset()                             # a new goal
    assert not s.update(13.1, True)
    assert s.update(14.1, True)
