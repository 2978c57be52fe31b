"""Chord-arc compensation for discrete-time control (paper §2.1, Fig. 4).

A body twist held for one cycle while rotating draws an arc, not the intended straight
chord. The paper turns the linear velocity by the inscribed angle

    alpha = w * dt / 2

and lengthens it by the arc/chord ratio

    v_arc = alpha / sin(alpha) * v_line

so that the arc of every cycle starts and ends on the intended straight line. The turn
is *against* the rotation (by -alpha in base_link): over the cycle the world displacement
of a constant body velocity u is ``R(theta0) dt sinc(alpha) R(alpha) u``
(:func:`cambada_motion.core.geometry.integrate_twist`); setting it equal to
``R(theta0) v_line dt`` gives ``u = (alpha / sin alpha) R(-alpha) v_line``.
"""
from __future__ import annotations

import math

from .geometry import rotate, sinc


def chord_arc_compensate(vx: float, vy: float, w: float, dt: float) -> tuple[float, float]:
    """Linear body velocity that moves along the chord (vx, vy)*dt while rotating at w.

    Returns the compensated (vx, vy); w is unchanged. alpha/sin(alpha) -> 1 as alpha -> 0.
    Raises ValueError when |alpha| >= pi/2 (half a turn per cycle is not a control cycle).
    """
    alpha = 0.5 * w * dt
    if abs(alpha) >= 0.5 * math.pi:
        raise ValueError(f'rotation per cycle too large for chord-arc compensation: alpha={alpha}')
    k = 1.0 / sinc(alpha)  # alpha / sin(alpha)
    cx, cy = rotate(vx, vy, -alpha)
    return k * cx, k * cy


def chord_velocity(vx: float, vy: float, w: float, dt: float) -> tuple[float, float]:
    """The inverse: the straight-line (chord) velocity a held body twist achieves.

    Expressed in base_link at the start of the cycle.
    """
    alpha = 0.5 * w * dt
    k = sinc(alpha)
    cx, cy = rotate(vx, vy, alpha)
    return k * cx, k * cy
