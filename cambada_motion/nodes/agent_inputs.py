"""The agent's inputs read from their messages and checked field by field
(:mod:`cambada_motion.core.validation`): each reader returns what the core takes, or the
reason the message is refused (a str)."""
from __future__ import annotations

import math

import msg_defs
from msg_defs import cdr
from msg_defs.conversions import quaternion_to_yaw, to_sec

from ..core.geometry import Pose2D
from ..core.predictor import ExecutedCommand
from ..core.validation import check_frame, check_position, check_quaternion, check_twist


def pose_error(field: str, position, orientation, max_coordinate: float) -> str | None:
    q = orientation
    return (check_position(f'{field}.position', position.x, position.y, max_coordinate)
            or check_quaternion(f'{field}.orientation', q.x, q.y, q.z, q.w))


def read_odom(msg, odom_frame: str, max_coordinate: float):
    """(pose, stamp, std_xy, std_yaw) of an odom message: the sensed pose, its header
    stamp, and the camera's noise from the covariance (x, y and yaw variances)."""
    name = msg_defs.ODOM.name
    p = msg.pose.pose
    err = (check_frame(f'{name}.header', msg.header.frame_id, ('', odom_frame))
           or pose_error(f'{name}.pose.pose', p.position, p.orientation, max_coordinate))
    if err:
        return err
    cov = msg.pose.covariance
    std_xy = math.sqrt(max(cov[0], cov[7])) if cov[0] >= 0.0 and cov[7] >= 0.0 else 0.0
    std_yaw = math.sqrt(cov[35]) if cov[35] >= 0.0 else 0.0
    return (Pose2D(p.position.x, p.position.y, quaternion_to_yaw(p.orientation)),
            to_sec(msg.header.stamp), std_xy, std_yaw)


def read_goal(msg, max_coordinate: float):
    """The goal pose of a goal_pose message, in its header's frame."""
    err = pose_error(f'{msg_defs.GOAL_POSE.name}.pose', msg.pose.position,
                     msg.pose.orientation, max_coordinate)
    if err:
        return err
    return Pose2D(msg.pose.position.x, msg.pose.position.y,
                  quaternion_to_yaw(msg.pose.orientation))


def read_executed(data: bytes, max_linear: float, max_angular: float):
    """The ExecutedCommand of a serialized cmd_vel_executed (read from the bytes,
    :mod:`msg_defs.cdr`: it comes with every hwcomm cycle)."""
    name = msg_defs.CMD_VEL_EXECUTED.name
    msg = cdr.twist_stamped(data)
    (vx, vy, _), (_, _, w) = msg.linear, msg.angular
    err = check_twist(name + '.twist', vx, vy, w, max_linear, max_angular)
    if err is None and not math.isfinite(msg.stamp):
        err = f'{name}.header.stamp is not finite'
    return err or ExecutedCommand(msg.stamp, vx, vy, w)
