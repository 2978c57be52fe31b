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
