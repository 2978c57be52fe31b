"""A goal's progress, as the agent reports it to a ``navigate_to_pose`` client: when the
robot has arrived, how long the rest of the move takes at least, and when to give up.

- **Arrival.** The pose the camera saw and the pose predicted for the coming command
  are both within the goal's tolerance (the agent's ``goal_tolerance_xy`` and
  ``goal_tolerance_yaw``, the experiments' 2 cm and 2 deg), and the robot is slow (below
  :data:`REST_SPEED` and :data:`REST_TURN`), for :data:`SETTLE` s on end: it has stopped
  on the goal, not crossed it, and meanwhile the controller has corrected what was left
  (pid, 1/4 s time constant) and a noisy camera's pose, filtered, settled; the speeds
  a noisy pose makes the controller command at rest stay far below those bounds.
- **Time remaining.** The rest-to-rest time of the remaining translation at a_max and the
  speed limit, and of the remaining turn at the angular limits, whichever is longer: a
  lower bound of the robot's (the rest optimum of a robot that could translate and turn
  independently).
- **Timeout.** :data:`TIMEOUT_FACTOR` times that bound at the goal's start plus
  :data:`TIMEOUT_MARGIN`: a goal that takes longer has gone wrong (blocked, slipping).
"""
from __future__ import annotations

import math

from .geometry import Pose2D, wrap_angle

REST_SPEED = 0.05        # m/s: slower than this, it is not driving through
REST_TURN = 0.2          # rad/s
SETTLE = 1.0             # s
TIMEOUT_FACTOR = 3.0
TIMEOUT_MARGIN = 3.0     # s


def rest_to_rest(distance: float, v_max: float, a_max: float) -> float:
    """Least time to cover ``distance`` from rest to rest at most ``v_max`` and ``a_max``:
    accelerate, cruise, brake (a triangle when the distance is too short to cruise)."""
    d = abs(distance)
    if d <= v_max * v_max / a_max:
        return 2.0 * math.sqrt(d / a_max)
    return d / v_max + v_max / a_max


def time_remaining(pose: Pose2D, goal: Pose2D, v_max: float, a_max: float, w_max: float,
                   alpha_max: float) -> float:
    """A lower bound of the time the rest of the move takes (the module doc), s."""
    return max(rest_to_rest(math.hypot(goal.x - pose.x, goal.y - pose.y), v_max, a_max),
               rest_to_rest(wrap_angle(goal.theta - pose.theta), w_max, alpha_max))


def timeout(bound: float) -> float:
    """s after its start at which a goal whose move takes at least ``bound`` s is aborted."""
    return TIMEOUT_FACTOR * bound + TIMEOUT_MARGIN


def arrived(sensed: Pose2D, predicted: Pose2D, goal: Pose2D, velocity, tolerance_xy: float,
            tolerance_yaw: float) -> bool:
    """The robot stands on the goal (the module doc); ``velocity``: the newest executed
    body twist (vx, vy, w)."""
    def within(p: Pose2D) -> bool:
        return math.hypot(p.x - goal.x, p.y - goal.y) < tolerance_xy and \
            abs(wrap_angle(p.theta - goal.theta)) < tolerance_yaw
    vx, vy, w = velocity
    return within(sensed) and within(predicted) and math.hypot(vx, vy) < REST_SPEED and \
        abs(w) < REST_TURN


class Settle:
    """:func:`arrived` held for ``hold`` s on end (:data:`SETTLE`): the goal reached."""

    def __init__(self, hold: float = SETTLE):
        self.hold = hold
        self.since: float | None = None    # arrived on end since then

    def reset(self) -> None:
        self.since = None

    def update(self, now: float, arrived_now: bool) -> bool:
        """True once the robot has been on the goal for ``hold`` s up to ``now``."""
        if not arrived_now:
            self.since = None
        elif self.since is None:
            self.since = now
        return self.since is not None and now - self.since >= self.hold
