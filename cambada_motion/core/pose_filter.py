"""The sensed pose, filtered with the prediction (beyond the paper).

The paper's predictor starts each prediction from the newest camera pose, so the
camera's noise goes straight into the command. The commands executed since the previous
frame are known exactly, so the previous (filtered) pose carried through them to the new
frame's instant (:func:`~cambada_motion.core.predictor.predict_pose`) is a second,
independent estimate of the same pose. The filter takes

    p = p_prior + K * (z - p_prior)

per position axis and for the heading (on the wrapped difference), with the steady-state
Kalman gain of a pose that the motion model carries with an error of ``q`` per frame and
a camera of standard deviation ``r`` (from the odometry message's covariance):

    K = (sqrt(q^4 + 4 q^2 r^2) - q^2) / (2 r^2)      (K = 1 for r = 0)

A camera that reports no noise (a zero covariance, as a simulator without noise or a
source that does not say) is taken as it is; with r = 1 cm and q = 1 mm, K = 0.095: the
noise is averaged over about 20 frames and its standard deviation divided by 4.5
(sqrt(K / (2 - K))). A larger q follows an error of the motion model (slip, an unmodelled
motor lag) sooner and filters less. A difference beyond ``max_innovation`` (the robot was
moved, the localisation jumped) takes the camera's pose as it is.

The heading and the position are not independent: the prior's position is the previous
one carried through the commands turned by the previous heading, so a heading error turns
the carried displacement ``d`` (an error ``e`` turns it by ``e * d`` across). At speed this
matters: 0.5 deg at 2.6 m/s carries the position 2.3 cm/s across the motion, which the
position gain alone follows only late. :class:`PoseFilter` keeps the joint covariance
``P`` of (x, y, theta) (an extended Kalman filter): the carry's Jacobian

    F = [[1, 0, -d_y], [0, 1, d_x], [0, 0, 1]]       (d: the prior's displacement)

spreads the heading's variance into the position, and each camera pose corrects the
heading from the position's innovation as well. At rest (d = 0) its gains are the
steady-state ones above, axis by axis.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .geometry import Pose2D, wrap_angle


@dataclass(frozen=True)
class PoseFilterConfig:
    model_error_xy: float = 0.001        # q, m per camera frame (0 = no filter)
    model_error_yaw: float = 0.002       # q of the heading, rad per frame
    max_innovation_xy: float = 0.2       # m; beyond: the camera's pose is taken as it is
    max_innovation_yaw: float = 0.5      # rad


def steady_gain(model_error: float, camera_std: float) -> float:
    """The steady-state gain K for a model error ``q`` per frame and a camera noise ``r``
    (standard deviations, the same unit): 1 without camera noise or without a model."""
    q2, r2 = model_error * model_error, camera_std * camera_std
    if not r2 > 0.0 or not q2 > 0.0 or not math.isfinite(r2):
        return 1.0
    return (math.sqrt(q2 * q2 + 4.0 * q2 * r2) - q2) / (2.0 * r2)


def noise_factor(gain: float) -> float:
    """The filtered noise's standard deviation over the camera's, at steady state:
    sqrt(K / (2 - K)) for white noise."""
    return math.sqrt(gain / (2.0 - gain))


def fuse(prior: Pose2D, measured: Pose2D, gain_xy: float, gain_yaw: float,
         config: PoseFilterConfig = PoseFilterConfig()) -> Pose2D:
    """The filtered pose from the prediction ``prior`` and the camera's ``measured``,
    both for the same instant."""
    dx, dy = measured.x - prior.x, measured.y - prior.y
    dth = wrap_angle(measured.theta - prior.theta)
    if math.hypot(dx, dy) > config.max_innovation_xy or abs(dth) > config.max_innovation_yaw:
        return measured
    return Pose2D(prior.x + gain_xy * dx, prior.y + gain_xy * dy,
                  wrap_angle(prior.theta + gain_yaw * dth))


def _solve3(a: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    """x with x a = b for a symmetric positive-definite 3x3 ``a`` (rows of b: 3 wide)."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = a
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = ((c00, c01, c02), (c01, c11, c12), (c02, c12, c22))
    return [[sum(r[k] * inv[k][j] for k in range(3)) / det for j in range(3)] for r in b]


class PoseFilter:
    """The joint (x, y, theta) filter of the camera pose with the prior carried through
    the executed commands: one per pose stream; :meth:`reset` when the stream restarts."""

    def __init__(self, config: PoseFilterConfig = PoseFilterConfig()):
        self.config = config
        self.P: list[list[float]] | None = None    # m^2, m rad, rad^2

    def reset(self) -> None:
        self.P = None

    def fuse(self, previous: Pose2D | None, prior: Pose2D | None, measured: Pose2D,
             std_xy: float, std_yaw: float) -> Pose2D:
        """The filtered pose from ``prior`` (``previous``, the last filtered pose, carried
        to the camera's instant; None: none) and the camera's ``measured``, whose noise
        is ``std_xy``, ``std_yaw``. An axis the filter does not smooth (model error 0, or
        no camera noise) takes the camera's value."""
        c = self.config
        k_xy, k_yaw = steady_gain(c.model_error_xy, std_xy), steady_gain(c.model_error_yaw,
                                                                          std_yaw)
        R = (std_xy * std_xy, std_xy * std_xy, std_yaw * std_yaw)
        if prior is None or previous is None or (k_xy == 1.0 and k_yaw == 1.0):
            self.P = None
            return measured
        if k_xy == 1.0 or k_yaw == 1.0:       # one axis as measured: its gain alone
            self.P = None
            return fuse(prior, measured, k_xy, k_yaw, c)
        if self.P is None:
            self.P = [[R[0], 0.0, 0.0], [0.0, R[1], 0.0], [0.0, 0.0, R[2]]]
            return measured
        innov = (measured.x - prior.x, measured.y - prior.y,
                 wrap_angle(measured.theta - prior.theta))
        if math.hypot(innov[0], innov[1]) > c.max_innovation_xy or \
                abs(innov[2]) > c.max_innovation_yaw:
            self.P = [[R[0], 0.0, 0.0], [0.0, R[1], 0.0], [0.0, 0.0, R[2]]]
            return measured
        # predict: P = F P F^T + Q, F the carry's Jacobian (the heading turns d)
        f = (-(prior.y - previous.y), prior.x - previous.x)
        P = self.P
        FP = [[P[0][j] + f[0] * P[2][j] for j in range(3)],
              [P[1][j] + f[1] * P[2][j] for j in range(3)], list(P[2])]
        Pp = [[FP[i][0] + FP[i][2] * f[0], FP[i][1] + FP[i][2] * f[1], FP[i][2]]
              for i in range(3)]
        q = (c.model_error_xy ** 2, c.model_error_xy ** 2, c.model_error_yaw ** 2)
        for i in range(3):
            Pp[i][i] += q[i]
        # update: K = Pp (Pp + R)^-1, x = prior + K innov, P = (I - K) Pp
        S = [[Pp[i][j] + (R[i] if i == j else 0.0) for j in range(3)] for i in range(3)]
        K = _solve3(S, Pp)
        dx = [sum(K[i][k] * innov[k] for k in range(3)) for i in range(3)]
        self.P = [[Pp[i][j] - sum(K[i][k] * Pp[k][j] for k in range(3)) for j in range(3)]
                  for i in range(3)]
        return Pose2D(prior.x + dx[0], prior.y + dx[1], wrap_angle(prior.theta + dx[2]))
