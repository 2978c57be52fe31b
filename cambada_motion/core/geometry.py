"""SE(2) helpers: poses, rotations and the exact motion under a constant body twist.

Conventions (REP 103): x forward, y left, angles counter-clockwise positive, metres,
radians, seconds. A *body twist* (vx, vy, w) is expressed in the robot frame (base_link).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


def wrap_angle(a):
    """Angle wrapped to [-pi, pi): a float, or elementwise a numpy array (the one
    definition, for the nodes' floats and the analysis' arrays alike)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def rotate(x: float, y: float, angle: float) -> tuple[float, float]:
    """The vector (x, y) rotated counter-clockwise by ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    return c * x - s * y, s * x + c * y


def sinc(a: float) -> float:
    """sin(a)/a, continuous at 0 (Taylor series below 1e-4)."""
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the odom frame: position (m) and yaw (rad)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def distance_to(self, other: 'Pose2D') -> float:
        return math.hypot(other.x - self.x, other.y - self.y)


def integrate_twist(pose: Pose2D, vx: float, vy: float, w: float, dt: float) -> Pose2D:
    """Exact pose after holding the body twist (vx, vy, w) for ``dt`` seconds.

    With the heading theta(t) = theta0 + w t the world displacement is
    ``R(theta0) * integral_0^dt R(w t) dt * u = R(theta0) * dt * sinc(a) * R(a) * u``
    with ``a = w dt / 2``: the chord of the arc, turned by half the rotation. This is
    the relation §2.1 of the paper inverts.
    """
    a = 0.5 * w * dt
    k = dt * sinc(a)
    bx, by = rotate(vx * k, vy * k, a)
    wx, wy = rotate(bx, by, pose.theta)
    return Pose2D(pose.x + wx, pose.y + wy, wrap_angle(pose.theta + w * dt))
