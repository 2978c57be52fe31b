"""Three-wheel kinematics against values worked by hand."""
import math

import pytest

from cambada_motion.core.kinematics import OmniKinematics

S60 = math.sin(math.radians(60.0))


def test_pure_translation_by_hand():
    kin = OmniKinematics(robot_radius=0.2, wheel_radius=0.05)   # wheels at 60, 180, 300 deg
    w0, w1, w2 = kin.inverse(1.0, 0.0, 0.0)
    # v_i = -sin(phi_i) * vx: -0.866, 0, +0.866 m/s at the rim; / 0.05 m
    assert w0 == pytest.approx(-S60 / 0.05)
    assert w1 == pytest.approx(0.0, abs=1e-12)
    assert w2 == pytest.approx(S60 / 0.05)
    w0, w1, w2 = kin.inverse(0.0, 1.0, 0.0)
    # cos(60) = 0.5, cos(180) = -1, cos(300) = 0.5
    assert (w0, w1, w2) == pytest.approx((10.0, -20.0, 10.0))


def test_pure_rotation_by_hand():
    kin = OmniKinematics(robot_radius=0.2, wheel_radius=0.05)
    assert kin.inverse(0.0, 0.0, 1.0) == pytest.approx((4.0, 4.0, 4.0))   # R w / r


@pytest.mark.parametrize('twist', [(1.0, 0.0, 0.0), (0.3, -1.2, 2.5), (0.0, 0.0, -3.0)])
def test_forward_inverts_inverse(twist):
    kin = OmniKinematics((0.3, 2.0, 4.4), robot_radius=0.25, wheel_radius=0.04)
    assert kin.forward(kin.inverse(*twist)) == pytest.approx(twist, abs=1e-12)


def test_singular_wheels_are_refused():
    with pytest.raises(ValueError):
        OmniKinematics((0.0, 0.0, 1.0))
    with pytest.raises(ValueError):
        OmniKinematics(wheel_radius=0.0)
