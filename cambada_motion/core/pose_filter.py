"""The sensed pose, filtered with the prediction (beyond the paper).

The paper's predictor starts each prediction from the newest camera pose, so the
camera's noise goes straight into the command. The commands executed since the previous
frame are known exactly, so the previous (filtered) pose carried through them to the new
frame's instant (:func:`~cambada_motion.core.predictor.predict_pose`) is a second,
independent estimate of the same pose. A constant-gain filter takes

    p = p_prior + K * (z - p_prior)

per position axis (gain ``K_xy``) and for the heading (``K_yaw``, on the wrapped
difference): K = 1 is the camera alone (the paper), a smaller K averages the noise over
about (2 - K) / K frames (the noise's standard deviation times sqrt(K / (2 - K))), at the
price of following an error of the motion model (slip, an unmodelled motor lag) about
(1 - K) / K frames late. A difference beyond ``max_innovation`` (the robot was moved, or
the camera jumped) takes the camera's pose as it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .geometry import Pose2D, wrap_angle


@dataclass(frozen=True)
class PoseFilterConfig:
    gain_xy: float = 0.1                 # K of x and y; 1 = the camera's pose alone
    gain_yaw: float = 0.1                # K of the heading
    max_innovation_xy: float = 0.2       # m; beyond: the camera's pose is taken as it is
    max_innovation_yaw: float = 0.5      # rad


def noise_factor(gain: float) -> float:
    """The filtered noise's standard deviation over the camera's, at steady state:
    sqrt(K / (2 - K)) for white noise."""
    return math.sqrt(gain / (2.0 - gain))


def fuse(prior: Pose2D, measured: Pose2D, config: PoseFilterConfig) -> Pose2D:
    """The filtered pose from the prediction ``prior`` and the camera's ``measured``,
    both for the same instant."""
    dx, dy = measured.x - prior.x, measured.y - prior.y
    dth = wrap_angle(measured.theta - prior.theta)
    if math.hypot(dx, dy) > config.max_innovation_xy or abs(dth) > config.max_innovation_yaw:
        return measured
    k, kth = config.gain_xy, config.gain_yaw
    return Pose2D(prior.x + k * dx, prior.y + k * dy, wrap_angle(prior.theta + kth * dth))
