"""The sensed pose, filtered with the prediction (beyond the paper).

The paper's predictor starts each prediction from the newest camera pose, so the
camera's noise goes straight into the command. The commands executed since the previous
frame are known exactly, so the previous (filtered) pose carried through them to the new
frame's instant (:func:`~cambada_motion.core.predictor.predict_pose`) is a second,
independent estimate of the same pose. The filter takes

    p = p_prior + K * (z - p_prior)

per position axis and for the heading (on the wrapped difference), a scalar Kalman
filter (:func:`kalman_step`) of a pose that the motion model carries with an error of
``q`` per frame, seen by a camera of standard deviation ``r`` (from the odometry
message's covariance), whose variance P goes from frame to frame as

    P_prior = P + n q^2,   K = P_prior / (P_prior + r^2),   P = K r^2

(n: the frame intervals since the last frame, more than 1 after lost frames). The first
frame (and the first after a gap, or a jump) is taken as it is (P = r^2), the next ones
are averaged with it (K = 1/2, about 1/3, ...), and K settles to the steady state
(:func:`steady_gain`)

    K = (sqrt(q^4 + 4 q^2 r^2) - q^2) / (2 r^2)      (K = 1 for r = 0)

A filter that used the steady gain from the first frame on would carry that frame's
error for as long as the gain takes to forget it: with the heading's K = 0.028, 0.4 of it
after 32 frames (1.3 s). A camera that reports no noise (a zero covariance, as a simulator
without noise or a source that does not say) is taken as it is; with r = 1 cm and q =
1 mm, K = 0.095: the noise is averaged over about 20 frames and its standard deviation
divided by 4.5 (sqrt(K / (2 - K))). A larger q follows an error of the motion model
(slip, an unmodelled motor lag) sooner and filters less. A difference beyond
``max_innovation`` (the robot was moved, the localisation jumped) takes the camera's pose
as it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .geometry import Pose2D, wrap_angle


@dataclass(frozen=True)
class PoseFilterConfig:
    model_error_xy: float = 0.001        # q, m per camera frame (0 = no filter)
    model_error_yaw: float = 0.0005      # q of the heading, rad per frame
    max_innovation_xy: float = 0.2       # m; beyond: the camera's pose is taken as it is
    max_innovation_yaw: float = 0.5      # rad


def steady_gain(model_error: float, camera_std: float) -> float:
    """The steady-state gain K for a model error ``q`` per frame and a camera noise ``r``
    (standard deviations, the same unit): 1 without camera noise or without a model."""
    q2, r2 = model_error * model_error, camera_std * camera_std
    if not r2 > 0.0 or not q2 > 0.0 or not math.isfinite(r2):
        return 1.0
    return (math.sqrt(q2 * q2 + 4.0 * q2 * r2) - q2) / (2.0 * r2)


def kalman_step(variance: float, model_error: float, camera_std: float,
                frames: float = 1.0) -> tuple[float, float]:
    """This frame's gain K and the filtered variance after it, from the filtered
    ``variance`` before it (inf: no estimate yet), the model error ``q`` per frame, the
    camera's noise ``r`` (standard deviations) and the ``frames`` the prior was carried
    over (more than 1 after lost frames): K = 1 (the camera's pose as it is) without
    camera noise or without a model."""
    r2 = camera_std * camera_std
    if not r2 > 0.0 or not model_error > 0.0 or not math.isfinite(r2):
        return 1.0, r2 if math.isfinite(r2) else 0.0
    prior = variance + frames * model_error * model_error   # P_prior = P + n q^2
    gain = 1.0 if not math.isfinite(prior) else prior / (prior + r2)
    return gain, gain * r2                              # P = (1 - K) P_prior = K r^2


def jumped(prior: Pose2D, measured: Pose2D, config: PoseFilterConfig) -> bool:
    """The camera's pose is beyond ``max_innovation`` of the prior: take it as it is."""
    return math.hypot(measured.x - prior.x, measured.y - prior.y) > config.max_innovation_xy \
        or abs(wrap_angle(measured.theta - prior.theta)) > config.max_innovation_yaw


def noise_factor(gain: float) -> float:
    """The filtered noise's standard deviation over the camera's, at steady state:
    sqrt(K / (2 - K)) for white noise."""
    return math.sqrt(gain / (2.0 - gain))


def fuse(prior: Pose2D, measured: Pose2D, gain_xy: float, gain_yaw: float,
         config: PoseFilterConfig = PoseFilterConfig()) -> Pose2D:
    """The filtered pose from the prediction ``prior`` and the camera's ``measured``,
    both for the same instant."""
    return measured if jumped(prior, measured, config) else \
        blend(prior, measured, gain_xy, gain_yaw)


def blend(prior: Pose2D, measured: Pose2D, gain_xy: float, gain_yaw: float) -> Pose2D:
    """p = prior + K (measured - prior), per axis and on the wrapped heading (no gate)."""
    dx, dy = measured.x - prior.x, measured.y - prior.y
    dth = wrap_angle(measured.theta - prior.theta)
    return Pose2D(prior.x + gain_xy * dx, prior.y + gain_xy * dy,
                  wrap_angle(prior.theta + gain_yaw * dth))
