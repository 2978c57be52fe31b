"""Checks of every input message's numbers, before any of them reaches the algorithms.

Each check returns None for a good value, or the reason it is refused, naming the field
(``'goal_pose.pose.orientation: zero quaternion'``), so a node can log it (throttled),
count it and carry on with its last safe behaviour. Nothing here raises on bad numbers,
and nothing here knows about ROS messages: the nodes pass the plain fields.

Bounds are the nodes' parameters (hwcomm ``max_cmd_linear_speed``, agent
``max_goal_distance``, ...); they reject the absurd (a goal 10 km away, a speed of 1e9),
while merely fast commands are the limiters' and saturation's business.
"""
from __future__ import annotations

import math
from collections import Counter
from typing import Iterable, Sequence

#: |q| may deviate this much from 1 (float32 round trips, hand-typed goals); beyond, malformed.
QUATERNION_NORM_TOLERANCE = 0.01
#: A planar robot's orientation has x, y ~ 0; this much of |q| is a tilt of about 11 degrees.
QUATERNION_TILT_LIMIT = 0.1


def _non_finite(field: str, names: Sequence[str], values: Iterable[float]) -> str | None:
    for name, v in zip(names, values):
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            return f'{field}.{name} is {v!r}, not a finite number'
    return None


def check_twist(field: str, vx: float, vy: float, w: float, max_linear: float,
                max_angular: float) -> str | None:
    """A body twist: finite, |(vx, vy)| <= max_linear (m/s), |w| <= max_angular (rad/s)."""
    err = _non_finite(field, ('linear.x', 'linear.y', 'angular.z'), (vx, vy, w))
    if err:
        return err
    speed = math.hypot(vx, vy)
    if speed > max_linear:
        return f'{field}.linear: speed {speed:.6g} m/s is above the accepted {max_linear:g} m/s'
    if abs(w) > max_angular:
        return (f'{field}.angular.z: {w:.6g} rad/s is above the accepted '
                f'{max_angular:g} rad/s')
    return None


def check_quaternion(field: str, x: float, y: float, z: float, w: float) -> str | None:
    """A unit quaternion of a rotation about z (a planar robot's heading)."""
    err = _non_finite(field, ('x', 'y', 'z', 'w'), (x, y, z, w))
    if err:
        return err
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n < 1e-9:
        return f'{field}: zero quaternion (no orientation)'
    if abs(n - 1.0) > QUATERNION_NORM_TOLERANCE:
        return f'{field}: quaternion norm {n:.6g} is not 1'
    if math.hypot(x, y) > QUATERNION_TILT_LIMIT:
        return f'{field}: quaternion tilts the robot out of the plane (x={x:.3g}, y={y:.3g})'
    return None


def check_position(field: str, x: float, y: float, max_coordinate: float) -> str | None:
    """A position in odom: finite, within +-max_coordinate (m) on each axis."""
    err = _non_finite(field, ('x', 'y'), (x, y))
    if err:
        return err
    if max(abs(x), abs(y)) > max_coordinate:
        return f'{field}: ({x:.6g}, {y:.6g}) m is beyond the accepted +-{max_coordinate:g} m'
    return None


def check_frame(field: str, frame: str, accepted: Sequence[str]) -> str | None:
    if frame not in accepted:
        shown = ', '.join(repr(f) for f in accepted)
        return f'{field}: frame {frame!r} is not known here (accepted: {shown})'
    return None


def check_goal_distance(field: str, x: float, y: float, robot: tuple[float, float] | None,
                        max_distance: float) -> str | None:
    """A goal no further than max_distance (m) from the robot (from the origin if unknown)."""
    rx, ry = robot if robot is not None else (0.0, 0.0)
    d = math.hypot(x - rx, y - ry)
    if not d <= max_distance:      # NaN is not within any bound
        return f'{field}: goal {d:.6g} m away is beyond the accepted {max_distance:g} m'
    return None


def check_wheels(field: str, values: Sequence[float], n: int, max_abs: float) -> str | None:
    if len(values) != n:
        return f'{field}: {len(values)} values, need {n}'
    err = _non_finite(field, [f'[{i}]' for i in range(n)], values)
    if err:
        return err
    worst = max(abs(v) for v in values)
    if worst > max_abs:
        return f'{field}: {worst:.6g} rad/s is above the accepted {max_abs:g} rad/s'
    return None


class Rejections:
    """Counts of refused messages per topic, for diagnostics."""

    def __init__(self):
        self.counts: Counter[str] = Counter()
        self.last: dict[str, str] = {}

    def add(self, topic: str, reason: str) -> None:
        self.counts[topic] += 1
        self.last[topic] = reason

    @property
    def total(self) -> int:
        return sum(self.counts.values())
