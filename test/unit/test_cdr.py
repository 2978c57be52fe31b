"""msg_defs/cdr.py reads what rclpy serializes, field for field (hypothesis over strings and
arrays of every length, so every alignment case comes up), and hands another encapsulation
to rclpy's own deserialization."""
import math

from geometry_msgs.msg import TwistStamped
from hypothesis import given, settings, strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from msg_defs import cdr

names = st.text(alphabet='abcdefgh_0123456789', max_size=9)
floats = st.floats(allow_nan=False, allow_infinity=False, width=64)
stamps = st.tuples(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))


def _stamped(msg, stamp, frame):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    return msg


@settings(max_examples=200, deadline=None)
@given(stamps, names, st.lists(floats, min_size=6, max_size=6))
def test_twist_stamped(stamp, frame, v):
    m = _stamped(TwistStamped(), stamp, frame)
    m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = v[:3]
    m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = v[3:]
    f = cdr.twist_stamped(serialize_message(m))
    assert f.stamp == stamp[0] + stamp[1] * 1e-9 and f.frame_id == frame
    assert f.linear == tuple(v[:3]) and f.angular == tuple(v[3:])


@settings(max_examples=300, deadline=None)
@given(stamps, names, st.lists(names, max_size=4), st.lists(floats, max_size=4),
       st.lists(floats, max_size=4), st.lists(floats, max_size=4))
def test_joint_state(stamp, frame, joint_names, pos, vel, eff):
    m = _stamped(JointState(), stamp, frame)
    m.name, m.position, m.velocity, m.effort = joint_names, pos, vel, eff
    f = cdr.joint_state(serialize_message(m))
    assert f.stamp == stamp[0] + stamp[1] * 1e-9 and f.frame_id == frame
    assert f.name == tuple(joint_names)
    assert (f.position, f.velocity, f.effort) == (tuple(pos), tuple(vel), tuple(eff))


def test_the_setpoints_hwcomm_sends_by_hand():
    m = _stamped(JointState(), (1765000000, 500_000_000), 'robot2/base_link')
    m.name = ['wheel_0_joint', 'wheel_1_joint', 'wheel_2_joint']
    m.velocity = [1.5, -2.25, math.pi]
    data = serialize_message(m)
    assert data[:4] == b'\x00\x01\x00\x00'              # CDR, little-endian
    f = cdr.joint_state(data)
    assert f == cdr.JointStateFields(1765000000.5, 'robot2/base_link', tuple(m.name),
                                     (), (1.5, -2.25, math.pi), ())


def test_another_encapsulation_goes_through_rclpy(monkeypatch):
    m = _stamped(TwistStamped(), (7, 8), 'odom')
    m.twist.angular.z = 2.0
    data = serialize_message(m)
    called = []
    real = cdr._twist_stamped_via_rclpy
    monkeypatch.setattr(cdr, '_twist_stamped_via_rclpy',
                        lambda d: called.append(d) or real(data))
    f = cdr.twist_stamped(b'\x00\x07' + data[2:])      # an XCDR2 header: not read here
    assert called and f.angular == (0.0, 0.0, 2.0) and f.stamp == 7 + 8e-9
