"""Conversions between the standard messages' fields and plain numbers: stamps (s),
yaw <-> quaternion (REP 103: a planar yaw about +z). Used by the nodes, the tools and the
tests alike; nothing here knows the suite's topics.
"""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion


def to_sec(stamp: Time) -> float:
    """A header stamp in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def to_stamp(t: float) -> Time:
    """Seconds as a header stamp."""
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(999_999_999, int(round((t - sec) * 1e9))))


def yaw_to_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_to_yaw(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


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
