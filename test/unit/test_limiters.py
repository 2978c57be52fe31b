"""The acceleration limiters (paper §2.2 Fig. 5, §3.1 Fig. 7): hand values and properties."""
import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from cambada_motion.core.limiters import angular_limit, classic_limit, direction_priority_limit

vel = st.tuples(st.floats(-5, 5, allow_nan=False), st.floats(-5, 5, allow_nan=False))
dvs = st.floats(0.001, 2.0)


def norm(v):
    return math.hypot(*v)


def cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1]


# --- hand values -------------------------------------------------------------------

def test_classic_by_hand():
    assert classic_limit((0.0, 0.0), (3.0, 4.0), 1.0) == pytest.approx((0.6, 0.8))
    assert classic_limit((1.0, 1.0), (1.2, 1.1), 1.0) == (1.2, 1.1)


def test_angular_by_hand():
    assert angular_limit(1.0, 5.0, 0.4) == pytest.approx(1.4)
    assert angular_limit(1.0, -5.0, 0.4) == pytest.approx(0.6)
    assert angular_limit(1.0, 1.1, 0.4) == pytest.approx(1.1)


def test_direction_priority_reaches_the_direction_fig7a():
    # v_cur (1,0), desired direction 45 deg, |dv| = 1: d = sin 45 = 0.707 < 1, the circle
    # meets the line at s = 0.707 + sqrt(1 - 0.5) = 1.414 -> (1, 1).
    assert direction_priority_limit((1.0, 0.0), (2.0, 2.0), 1.0) == pytest.approx((1.0, 1.0))


def test_direction_priority_steps_to_the_closest_point_fig7b():
    # v_cur (2,0), desired along (1,1): closest point (1,1), d = 1.414 > 0.5 -> step 0.5.
    out = direction_priority_limit((2.0, 0.0), (1.0, 1.0), 0.5)
    s = 0.5 / math.sqrt(2.0)
    assert out == pytest.approx((2.0 - s, s))


def test_direction_priority_never_past_the_desired_velocity():
    assert direction_priority_limit((1.0, 0.0), (0.5, 0.5), 1.0) == pytest.approx((0.5, 0.5))


def test_direction_priority_over_90_deg_is_classic():
    out = direction_priority_limit((1.0, 0.0), (-1.0, 1.0), 1.0)
    assert out == pytest.approx(classic_limit((1.0, 0.0), (-1.0, 1.0), 1.0))
    assert out == pytest.approx((1.0 - 2.0 / math.sqrt(5.0), 1.0 / math.sqrt(5.0)))


def test_classic_bends_where_direction_priority_does_not():
    # The paper's point: same case, the classic output is neither in the desired
    # direction nor at the desired speed.
    c = classic_limit((2.0, 0.0), (0.0, 2.0), 1.0)
    d = direction_priority_limit((2.0, 0.0), (0.3, 2.0), 1.0)
    assert abs(cross(c, (0.0, 2.0))) > 0.5
    assert d[1] > 0.0


# --- properties --------------------------------------------------------------------

@given(vel, vel, dvs)
def test_classic_stays_in_the_circle(cur, des, dv):
    out = classic_limit(cur, des, dv)
    assert norm((out[0] - cur[0], out[1] - cur[1])) <= dv * (1 + 1e-9) + 1e-12
    if norm((des[0] - cur[0], des[1] - cur[1])) <= dv:
        assert out == des


@given(vel, vel, dvs)
def test_direction_priority_stays_in_the_circle(cur, des, dv):
    out = direction_priority_limit(cur, des, dv)
    assert norm((out[0] - cur[0], out[1] - cur[1])) <= dv * (1 + 1e-9) + 1e-9


@given(vel, vel, dvs)
def test_direction_priority_keeps_the_direction_when_reachable(cur, des, dv):
    assume(norm(des) > 1e-3 and norm(cur) > 1e-3)
    along = dot(cur, des) / norm(des)
    d = abs(cross(des, cur)) / norm(des)       # |v_cur| sin(Theta)
    out = direction_priority_limit(cur, des, dv)
    if along >= 0.0 and d <= dv:
        # on the desired ray, at the speed closest to |v_des| inside the circle
        assert abs(cross(out, des)) / norm(des) <= 1e-9
        assert dot(out, des) >= -1e-12
        half = math.sqrt(max(0.0, dv * dv - d * d))
        # at tangency (d = dv) half = sqrt(dv^2 - d^2) turns the float rounding of d
        # (~1e-16 dv) into ~1e-8 dv: the tolerance is that square root
        assert norm(out) == pytest.approx(min(max(norm(des), along - half), along + half),
                                          abs=1e-7 * max(1.0, dv))
    elif along >= 0.0:
        # cannot reach it: the distance to the desired line shrinks by exactly dv
        dist = abs(cross(des, out)) / norm(des)
        assert dist == pytest.approx(d - dv, abs=1e-9)
    else:
        assert out == classic_limit(cur, des, dv)


@given(st.floats(0.0, 4.0), st.floats(0.05, 1.0), st.floats(0.0, 5.0),
       st.sampled_from([-1.0, 1.0]))
def test_direction_priority_is_continuous_where_its_branches_meet(along, dv, des_speed, side):
    """At d = dv (Fig. 7a meets 7b) both branches give the closest point of the line.

    Near the boundary the circle's crossing moves like sqrt(dv^2 - d^2): continuous,
    with a difference of order dv * sqrt(2 eps) for d = dv (1 -+ eps).
    """
    assume(des_speed > 1e-3)
    eps = 1e-10
    outs = [direction_priority_limit((along, side * d), (des_speed, 0.0), dv)
            for d in (dv * (1 - eps), dv, dv * (1 + eps))]
    for o in outs[::2]:
        gap = norm((o[0] - outs[1][0], o[1] - outs[1][1]))
        assert gap <= 2.0 * dv * math.sqrt(2 * eps) + 1e-9


@given(vel, dvs)
def test_both_limiters_agree_on_stopping(cur, dv):
    assert direction_priority_limit(cur, (0.0, 0.0), dv) == classic_limit(cur, (0.0, 0.0), dv)


@given(st.floats(-20, 20), st.floats(-20, 20), st.floats(0.001, 5))
def test_angular_limit_property(cur, des, dw):
    out = angular_limit(cur, des, dw)
    assert abs(out - cur) <= dw + 1e-12 * (1 + abs(cur))
    if abs(des - cur) <= dw:
        assert out == pytest.approx(des)
