"""Actuator saturation (paper §2.3): hand values and properties."""
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cambada_motion.core.kinematics import OmniKinematics
from cambada_motion.core.saturation import clip_setpoints, saturation_factor, scale_setpoints

speeds = st.floats(-200.0, 200.0, allow_nan=False)


def test_hand_value():
    out, k = scale_setpoints((50.0, -25.0, 10.0), 40.0)
    assert k == pytest.approx(0.8)                    # C/|S| = 40/50
    assert out == pytest.approx((40.0, -20.0, 8.0))
    assert scale_setpoints((10.0, -20.0, 5.0), 40.0) == ((10.0, -20.0, 5.0), 1.0)
    assert clip_setpoints((50.0, -25.0, 10.0), 40.0) == (40.0, -25.0, 10.0)


@given(st.tuples(speeds, speeds, speeds), st.floats(1.0, 100.0))
def test_scaled_setpoints_within_limit_and_in_proportion(sp, c):
    out, k = scale_setpoints(sp, c)
    assert max(abs(v) for v in out) <= c * (1 + 1e-12)
    assert 0.0 < k <= 1.0
    for a, b in zip(sp, out):
        assert b == pytest.approx(k * a)
    if max(abs(v) for v in sp) <= c:
        assert out == tuple(sp)


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-10, 10))
def test_scaling_keeps_the_direction_of_motion(vx, vy, w):
    kin = OmniKinematics()
    out, k = scale_setpoints(kin.inverse(vx, vy, w), 30.0)
    assert kin.forward(out) == pytest.approx((k * vx, k * vy, k * w), abs=1e-9)


def test_limit_must_be_positive():
    with pytest.raises(ValueError):
        saturation_factor((1.0, 2.0, 3.0), 0.0)
