"""Three-wheel omni-directional kinematics (paper §2, Fig. 2).

Wheel i sits at angle ``phi_i`` around the robot centre, at ``robot_radius`` from it,
and drives tangentially (direction (-sin phi_i, cos phi_i) in base_link). Its rim speed
for a body twist (vx, vy, w) is::

    v_i = -sin(phi_i) * vx + cos(phi_i) * vy + robot_radius * w

and its angular speed is ``v_i / wheel_radius`` (rad/s, positive = pushes the robot
counter-clockwise). ``forward`` is the exact inverse of that 3x3 map (odometry).
"""
from __future__ import annotations

import math
from typing import Sequence

#: Default wheel positions (rad): 60°, 180°, 300° — 120° apart, front left open.
DEFAULT_WHEEL_ANGLES = (math.radians(60.0), math.radians(180.0), math.radians(300.0))


def _invert3(m: Sequence[Sequence[float]]) -> list[list[float]]:
    (a, b, c), (d, e, f), (g, h, i) = m
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if abs(det) < 1e-9:
        raise ValueError('wheel angles give a singular kinematic matrix (wheels not independent)')
    inv = [
        [e * i - f * h, c * h - b * i, b * f - c * e],
        [f * g - d * i, a * i - c * g, c * d - a * f],
        [d * h - e * g, b * g - a * h, a * e - b * d],
    ]
    return [[v / det for v in row] for row in inv]


class OmniKinematics:
    """Body twist <-> wheel angular speeds for three Swedish wheels."""

    def __init__(self, wheel_angles: Sequence[float] = DEFAULT_WHEEL_ANGLES,
                 robot_radius: float = 0.2, wheel_radius: float = 0.05):
        if len(wheel_angles) != 3:
            raise ValueError('exactly three wheel angles are needed')
        if robot_radius <= 0.0 or wheel_radius <= 0.0:
            raise ValueError('robot_radius and wheel_radius must be positive')
        self.wheel_angles = tuple(float(a) for a in wheel_angles)
        self.robot_radius = float(robot_radius)
        self.wheel_radius = float(wheel_radius)
        r = self.wheel_radius
        self._m = [[-math.sin(p) / r, math.cos(p) / r, self.robot_radius / r]
                   for p in self.wheel_angles]
        self._m_inv = _invert3(self._m)

    def inverse(self, vx: float, vy: float, w: float) -> tuple[float, float, float]:
        """Wheel angular speeds (rad/s) for the body twist (m/s, m/s, rad/s)."""
        m = self._m
        return (m[0][0] * vx + m[0][1] * vy + m[0][2] * w,
                m[1][0] * vx + m[1][1] * vy + m[1][2] * w,
                m[2][0] * vx + m[2][1] * vy + m[2][2] * w)

    def forward(self, wheels: Sequence[float]) -> tuple[float, float, float]:
        """Body twist (vx, vy, w) produced by the wheel angular speeds (rad/s)."""
        q = self._m_inv
        w0, w1, w2 = wheels
        return (q[0][0] * w0 + q[0][1] * w1 + q[0][2] * w2,
                q[1][0] * w0 + q[1][1] * w1 + q[1][2] * w2,
                q[2][0] * w0 + q[2][1] * w1 + q[2][2] * w2)
