"""Chord-arc compensation (paper §2.1)."""
import math

import pytest

from cambada_motion.core.compensation import chord_arc_compensate, chord_velocity
from cambada_motion.core.geometry import Pose2D, integrate_twist, rotate


def exact_endpoint(x0, y0, th0, ux, uy, w, dt):
    """Closed form of the motion under a constant body twist, derived independently:
    d/dt p = R(th0 + w t) u, antiderivative (1/w)(sin(phi) ux + cos(phi) uy,
    -cos(phi) ux + sin(phi) uy)."""
    def f(phi):
        return (math.sin(phi) * ux + math.cos(phi) * uy) / w, \
               (-math.cos(phi) * ux + math.sin(phi) * uy) / w
    a0, b0 = f(th0)
    a1, b1 = f(th0 + w * dt)
    return x0 + a1 - a0, y0 + b1 - b0


def test_hand_value():
    # w dt = pi/2 -> alpha = pi/4; factor (pi/4)/sin(pi/4); (1, 0) turned by -pi/4.
    vx, vy = chord_arc_compensate(1.0, 0.0, math.pi / 2.0, 1.0)
    assert (vx, vy) == pytest.approx((math.pi / 4.0, -math.pi / 4.0))


def test_limit_alpha_to_zero_is_identity():
    assert chord_arc_compensate(1.0, 2.0, 0.0, 0.04) == (1.0, 2.0)
    assert chord_arc_compensate(1.0, 2.0, 1e-12, 0.04) == pytest.approx((1.0, 2.0), abs=1e-12)


@pytest.mark.parametrize('w', [-6.0, -1.0, 0.3, 2.0, 8.0])
@pytest.mark.parametrize('dt', [0.01, 0.04, 0.1])
@pytest.mark.parametrize('heading', [0.0, 1.0, -2.5])
def test_compensated_arc_ends_on_the_line(w, dt, heading):
    v = (1.3, -0.7)
    ux, uy = chord_arc_compensate(*v, w, dt)
    x1, y1 = exact_endpoint(0.5, -0.2, heading, ux, uy, w, dt)
    gx, gy = rotate(v[0] * dt, v[1] * dt, heading)
    assert math.hypot(x1 - (0.5 + gx), y1 - (-0.2 + gy)) < 1e-9
    # ... and without compensation it does not.
    x2, y2 = exact_endpoint(0.5, -0.2, heading, *v, w, dt)
    assert math.hypot(x2 - (0.5 + gx), y2 - (-0.2 + gy)) > 1e-5


def test_integrate_twist_matches_independent_closed_form():
    p = integrate_twist(Pose2D(0.5, -0.2, 1.0), 1.1, 0.4, 3.0, 0.07)
    assert (p.x, p.y) == pytest.approx(exact_endpoint(0.5, -0.2, 1.0, 1.1, 0.4, 3.0, 0.07), abs=1e-12)
    assert p.theta == pytest.approx(1.21)


def test_chord_velocity_inverts_compensation():
    assert chord_velocity(*chord_arc_compensate(0.8, 0.1, 5.0, 0.04), 5.0, 0.04) == \
        pytest.approx((0.8, 0.1), abs=1e-12)


def test_half_turn_per_cycle_is_refused():
    with pytest.raises(ValueError):
        chord_arc_compensate(1.0, 0.0, 100.0, 0.04)
