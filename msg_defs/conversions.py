"""Conversions between the standard messages' fields and plain numbers: stamps (s),
yaw <-> quaternion (REP 103: a planar yaw about +z). Used by the nodes, the tools and the
tests alike; nothing here knows the suite's topics.
"""
from __future__ import annotations

import math
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion


def to_sec(stamp: Time) -> float:
    """A header stamp (or a Duration) in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def header_stamp(data: bytes) -> float:
    """The header stamp (s) of a serialized message that begins with a std_msgs/Header
    (a raw subscription's bytes): CDR puts a 4-byte encapsulation first (its second byte
    1 = little-endian), then the stamp's int32 sec and uint32 nanosec."""
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec + nanosec * 1e-9


def to_stamp(t: float) -> Time:
    """Seconds as a header stamp."""
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(999_999_999, int(round((t - sec) * 1e9))))


def yaw_to_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_to_yaw(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def pose_stamped(t: float, x: float, y: float, yaw: float, frame_id: str):
    """A geometry_msgs/PoseStamped of a planar pose at ``t`` in ``frame_id``."""
    from geometry_msgs.msg import PoseStamped
    msg = PoseStamped()
    msg.header.stamp = to_stamp(t)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation = yaw_to_quaternion(yaw)
    return msg


def body_twist(msg_type, twist, t: float, frame_id: str):
    """``twist`` (vx, vy, w) as a ``msg_type``: Twist, or TwistStamped at ``t`` in
    ``frame_id``."""
    msg = msg_type()
    body = msg
    if hasattr(msg, 'header'):
        msg.header.stamp = to_stamp(t)
        msg.header.frame_id = frame_id
        body = msg.twist
    body.linear.x, body.linear.y, body.angular.z = (float(v) for v in twist)
    return msg


def odom_to_tf(odom):
    """The TFMessage (parent = header.frame_id, child = child_frame_id) of an Odometry's
    pose, stamped as it: what a pose source publishes on /tf (REP 105 odom -> base_link)."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
    t = TransformStamped()
    t.header = odom.header
    t.child_frame_id = odom.child_frame_id
    p = odom.pose.pose
    t.transform.translation.x, t.transform.translation.y = p.position.x, p.position.y
    t.transform.translation.z = p.position.z
    t.transform.rotation = p.orientation
    return TFMessage(transforms=[t])


def plan_to_trajectory(t0: float, times, x, y, theta, vx, vy, w, frame_id: str,
                       child_frame_id: str):
    """A planar motion plan as trajectory_msgs/MultiDOFJointTrajectory (the ``motion_plan``
    topic's layout): header.stamp = t0, the instant the first point is in effect at the
    wheels; joint_names = [child_frame_id]; per point transforms[0] = the planned pose in
    frame_id, velocities[0] = the planned twist over the floor (linear in frame_id,
    angular.z), time_from_start = t - t0."""
    from builtin_interfaces.msg import Duration
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = to_stamp(t0)
    msg.header.frame_id = frame_id
    msg.joint_names = [child_frame_id]
    points = []
    for k, tk in enumerate(times):
        tf = Transform()
        tf.translation.x, tf.translation.y = float(x[k]), float(y[k])
        tf.rotation = yaw_to_quaternion(float(theta[k]))
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.angular.z = float(vx[k]), float(vy[k]), float(w[k])
        d = to_stamp(float(tk))
        points.append(MultiDOFJointTrajectoryPoint(
            transforms=[tf], velocities=[tw],
            time_from_start=Duration(sec=d.sec, nanosec=d.nanosec)))
    msg.points = points
    return msg


def trajectory_to_plan(msg) -> dict:
    """The fields of a ``motion_plan`` message as numbers: t0 (s), times (s after t0), x,
    y, theta (rad, wrapped), vx, vy, w. Raises ValueError for a point without exactly one
    transform and one velocity (the layout of :func:`plan_to_trajectory`)."""
    out = {k: [] for k in ('times', 'x', 'y', 'theta', 'vx', 'vy', 'w')}
    for k, p in enumerate(msg.points):
        if len(p.transforms) != 1 or len(p.velocities) != 1:
            raise ValueError(f'point {k}: needs one transform and one velocity, has '
                             f'{len(p.transforms)} and {len(p.velocities)}')
        tf, tw = p.transforms[0], p.velocities[0]
        out['times'].append(to_sec(p.time_from_start))
        out['x'].append(tf.translation.x)
        out['y'].append(tf.translation.y)
        out['theta'].append(quaternion_to_yaw(tf.rotation))
        out['vx'].append(tw.linear.x)
        out['vy'].append(tw.linear.y)
        out['w'].append(tw.angular.z)
    out['t0'] = to_sec(msg.header.stamp)
    return out
