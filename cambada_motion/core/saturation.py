"""Actuator saturation (paper §2.3).

When the largest wheel setpoint S exceeds the saturation value C, every setpoint is
multiplied by C/|S|: one wheel gets the largest possible input and the others keep
their proportion, so the direction of motion (and the ratio of linear to angular
velocity) is kept, only slower.
"""
from __future__ import annotations

from typing import Sequence


def saturation_factor(setpoints: Sequence[float], limit: float) -> float:
    """C/|S| when the largest |setpoint| S exceeds C = ``limit``, else 1."""
    if limit <= 0.0:
        raise ValueError('saturation limit must be positive')
    s = max(abs(v) for v in setpoints)
    return 1.0 if s <= limit else limit / s


def scale_setpoints(setpoints: Sequence[float], limit: float) -> tuple[tuple[float, ...], float]:
    """The setpoints scaled by :func:`saturation_factor`, and the factor."""
    k = saturation_factor(setpoints, limit)
    return tuple(k * v for v in setpoints), k


def clip_setpoints(setpoints: Sequence[float], limit: float) -> tuple[float, ...]:
    """What the motors do without the paper's scaling: each wheel clips on its own."""
    return tuple(max(-limit, min(limit, v)) for v in setpoints)
