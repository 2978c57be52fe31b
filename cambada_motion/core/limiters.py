"""Acceleration limiters: the classic one (paper §2.2, Fig. 5) and the new
direction-priority one (paper §3.1, Fig. 7).

Velocities are 2-vectors (vx, vy) in m/s; ``dv_max = a_max * dt`` is the largest change
of velocity allowed in one cycle, the radius of the circle of Figs. 5 and 7.
"""
from __future__ import annotations

import math

Vec = tuple[float, float]

#: Below this speed (m/s) a velocity has no usable direction.
_EPS = 1e-12


def classic_limit(v_cur: Vec, v_des: Vec, dv_max: float) -> Vec:
    """Fig. 5: the desired velocity clipped to the disc of radius dv_max around v_cur."""
    dx, dy = v_des[0] - v_cur[0], v_des[1] - v_cur[1]
    n = math.hypot(dx, dy)
    if n <= dv_max:
        return (v_des[0], v_des[1])
    k = dv_max / n
    return (v_cur[0] + k * dx, v_cur[1] + k * dy)


def angular_limit(w_cur: float, w_des: float, dw_max: float) -> float:
    """The angular velocity change clipped to +-dw_max (the limiter beside Fig. 5)."""
    return w_cur + max(-dw_max, min(dw_max, w_des - w_cur))


def direction_priority_limit(v_cur: Vec, v_des: Vec, dv_max: float) -> Vec:
    """Fig. 7: prefer the desired *direction* over the desired speed.

    With Theta the angle between v_des and v_cur, the closest point of the desired
    direction's line to v_cur is its projection p = (v_cur . u) u (u = v_des/|v_des|),
    at the distance ``d = |v_cur| sin(Theta)``.

    * Theta > 90°: the perpendicular step would point backwards; use
      :func:`classic_limit` (the paper's exception).
    * d > dv_max (Fig. 7b): the direction cannot be reached this cycle; step dv_max from
      v_cur towards p, which turns the velocity as far as possible.
    * otherwise (Fig. 7a): the limit circle crosses the desired direction at
      ``s = (v_cur . u) +- sqrt(dv_max^2 - d^2)``; take the largest speed, but never past
      the desired velocity itself (and never below the near crossing), i.e.
      ``s = clip(|v_des|, s_near, s_far)``. A v_des inside the circle is returned as is.
    """
    des_speed = math.hypot(v_des[0], v_des[1])
    cur_speed = math.hypot(v_cur[0], v_cur[1])
    if des_speed < _EPS or cur_speed < _EPS:
        # No direction to prioritise (stopping, or starting from rest): both limiters agree.
        return classic_limit(v_cur, v_des, dv_max)
    ux, uy = v_des[0] / des_speed, v_des[1] / des_speed
    along = v_cur[0] * ux + v_cur[1] * uy          # |v_cur| cos(Theta)
    if along < 0.0:                                # Theta > 90°
        return classic_limit(v_cur, v_des, dv_max)
    px, py = along * ux, along * uy                # closest point of the desired line
    d = math.hypot(v_cur[0] - px, v_cur[1] - py)   # = |v_cur| sin(Theta)
    if d > dv_max:
        k = dv_max / d
        return (v_cur[0] + k * (px - v_cur[0]), v_cur[1] + k * (py - v_cur[1]))
    half_chord = math.sqrt(max(0.0, dv_max * dv_max - d * d))
    s = min(max(des_speed, along - half_chord), along + half_chord)
    return (s * ux, s * uy)


LIMITERS = {
    'classic': classic_limit,
    'direction_priority': direction_priority_limit,
}
