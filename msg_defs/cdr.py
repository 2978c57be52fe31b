"""Reading the two high-rate messages straight from their serialized bytes (a raw
subscription), without rclpy building Python message objects.

hwcomm sends ``cmd_vel_executed`` (TwistStamped) to the agent and ``wheel_setpoints``
(JointState) to fake_odometry with every cycle, 100-125 a second each. rclpy turns each into
nested message objects through their generated Python constructors, a good part of what
receiving one costs a node. These readers give the same fields as plain tuples. The layout is OMG CDR (XCDR1), what
ROS 2's middlewares use for ROS types: a 4-byte encapsulation header (its second byte 1 =
little-endian), then the fields in order, each aligned to its size (8 for a double)
counted from the end of that header; a string is a uint32 length (with its NUL) and the
bytes; a sequence a uint32 count and the elements. Anything else (another encapsulation)
goes through rclpy's own deserialization, so a reader never guesses.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

_ENDIAN = {0: '>', 1: '<'}     # CDR_BE, CDR_LE


class TwistStampedFields(NamedTuple):
    stamp: float            # s
    frame_id: str
    linear: tuple[float, float, float]
    angular: tuple[float, float, float]


class JointStateFields(NamedTuple):
    stamp: float            # s
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class _Reader:
    __slots__ = ('data', 'pos', 'e')

    def __init__(self, data: bytes, endian: str):
        self.data, self.pos, self.e = data, 4, endian

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from(self.e + 'I', self.data, self.pos)
        self.pos += 4
        return v

    def stamp(self) -> float:
        sec, nanosec = struct.unpack_from(self.e + 'iI', self.data, self.pos)
        self.pos += 8
        return sec + nanosec * 1e-9

    def string(self) -> str:
        n = self.u32()
        s = self.data[self.pos:self.pos + n - 1].decode() if n else ''
        self.pos += n
        return s

    def doubles(self, n: int) -> tuple[float, ...]:
        if n == 0:
            return ()
        self.align(8)
        v = struct.unpack_from(f'{self.e}{n}d', self.data, self.pos)
        self.pos += 8 * n
        return v


#: The raw readers in use; False: every message through rclpy's deserialization
#: (``cambada_motion.fastpaths`` switches them off at a node's start).
RAW = True


def set_raw(enabled: bool) -> None:
    global RAW
    RAW = bool(enabled)


def _reader(data: bytes) -> _Reader | None:
    if not RAW or len(data) < 4 or data[0] != 0 or data[1] not in _ENDIAN:
        return None
    return _Reader(data, _ENDIAN[data[1]])


def twist_stamped(data: bytes) -> TwistStampedFields:
    """The fields of a serialized geometry_msgs/TwistStamped."""
    r = _reader(data)
    if r is None:
        return _twist_stamped_via_rclpy(data)
    stamp = r.stamp()
    frame = r.string()
    v = r.doubles(6)
    return TwistStampedFields(stamp, frame, v[:3], v[3:])


def joint_state(data: bytes) -> JointStateFields:
    """The fields of a serialized sensor_msgs/JointState."""
    r = _reader(data)
    if r is None:
        return _joint_state_via_rclpy(data)
    stamp = r.stamp()
    frame = r.string()
    names = tuple(r.string() for _ in range(r.u32()))
    arrays = [r.doubles(r.u32()) for _ in range(3)]
    return JointStateFields(stamp, frame, names, *arrays)


def _twist_stamped_via_rclpy(data: bytes) -> TwistStampedFields:
    from geometry_msgs.msg import TwistStamped
    from rclpy.serialization import deserialize_message
    m = deserialize_message(data, TwistStamped)
    lin, ang = m.twist.linear, m.twist.angular
    return TwistStampedFields(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                              m.header.frame_id, (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z))


def _joint_state_via_rclpy(data: bytes) -> JointStateFields:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    m = deserialize_message(data, JointState)
    return JointStateFields(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                            m.header.frame_id, tuple(m.name), tuple(m.position),
                            tuple(m.velocity), tuple(m.effort))
