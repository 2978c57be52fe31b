"""core/frames.py: transforms and the transform tree, against hand-computed values."""
import math

import pytest

from cambada_motion.core.frames import Transform, TransformTree
from cambada_motion.core.geometry import Pose2D


def planar(x, y, yaw):
    return Transform.from_pose2d(Pose2D(x, y, yaw))


def test_apply_compose_inverse_by_hand():
    t = planar(2.0, 0.0, math.pi / 2)        # child x axis along parent y, origin at (2, 0)
    p = t.apply(Pose2D(1.0, 0.0, 0.0))
    assert (p.x, p.y, p.theta) == pytest.approx((2.0, 1.0, math.pi / 2))
    p = t.inverse().apply(Pose2D(0.0, 1.0, 0.0))     # the map goal of the node test
    assert (p.x, p.y, p.theta) == pytest.approx((1.0, 2.0, -math.pi / 2))
    both = t * planar(1.0, 0.0, math.pi / 2)          # (2,0)+R90(1,0) = (2,1), yaw 180
    assert (both.x, both.y, both.yaw) == pytest.approx((2.0, 1.0, math.pi))
    ident = t * t.inverse()
    assert (ident.x, ident.y, ident.yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_checked_normalises_and_refuses():
    t = Transform.checked(0, 0, 0, 0, 0, 0, 2.0)
    assert t.qw == 1.0
    for bad in ((math.nan, 0, 0, 0, 0, 0, 1), (0, 0, 0, 0, 0, 0, 0)):
        with pytest.raises(ValueError):
            Transform.checked(*bad)


def test_lookup_through_a_chain_loops_and_age():
    tree = TransformTree()
    assert tree.set('map', 'odom', planar(2.0, 0.0, math.pi / 2), 0.0, static=True) is None
    assert tree.set('odom', 'base_link', planar(1.0, 0.0, 0.0), 10.0) is None
    # base_link's origin in map: (2,0) + R90 (1,0) = (2, 1)
    t = tree.lookup('map', 'base_link', now=10.5, max_age=1.0)
    assert (t.x, t.y) == pytest.approx((2.0, 1.0))
    t = tree.lookup('odom', 'map', now=100.0, max_age=1.0)     # static: never ages
    assert t.apply(Pose2D(0.0, 1.0, 0.0)).x == pytest.approx(1.0)
    with pytest.raises(LookupError, match='old'):
        tree.lookup('map', 'base_link', now=12.0, max_age=1.0)
    with pytest.raises(LookupError, match='no transform'):
        tree.lookup('odom', 'elsewhere', now=10.0, max_age=1.0)
    assert 'loop' in tree.set('base_link', 'map', planar(0, 0, 0), 10.0)
    assert tree.set('odom', 'odom', planar(0, 0, 0), 10.0)
    tree.set('odom', 'base_link', planar(5.0, 0.0, 0.0), 9.0)   # older: the newer stays
    assert tree.lookup('odom', 'base_link', 10.0, 1.0).x == pytest.approx(1.0)


def test_the_launch_files_tf_remaps_are_msg_defs():
    """launch/cambada_motion.launch.py's namespaced_tf remaps are msg_defs' (the launch file
    spells them out: it runs where only launch_ros is imported)."""
    import ast
    import pathlib
    import re

    import msg_defs
    src = (pathlib.Path(__file__).parents[2] / 'launch' / 'cambada_motion.launch.py').read_text()
    m = re.search(r"remaps = (\[[^\]]*\])", src)
    assert m, 'no remaps list in the launch file'
    assert ast.literal_eval(m.group(1)) == list(msg_defs.NAMESPACED_TF_REMAPS)
    assert msg_defs.NAMESPACED_TF_REMAPS == (('/tf', 'tf'), ('/tf_static', 'tf_static'))


def test_header_stamp_reads_a_serialized_message():
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from msg_defs.conversions import header_stamp
    for msg in (PoseStamped(), JointState()):
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1765000123, 456789000
        msg.header.frame_id = 'robot2/odom'
        assert header_stamp(serialize_message(msg)) == pytest.approx(1765000123.456789, abs=1e-9)
