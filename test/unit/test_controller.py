"""The PID pose controller and the rotate-first baseline."""
import math

import pytest

from cambada_motion.core.controller import (ControllerConfig, Pid, PidGains, PoseController)
from cambada_motion.core.geometry import Pose2D


def ctl(**kw):
    cfg = dict(linear=PidGains(2.0), angular=PidGains(3.0), max_speed=2.2,
               max_angular_speed=4.0, approach_decel=0.0, approach_angular_decel=0.0)
    cfg.update(kw)
    return PoseController(ControllerConfig(**cfg))


def test_proportional_by_hand():
    assert ctl().compute(Pose2D(), Pose2D(0.5, 0.0, 0.2), 0.04) == pytest.approx((1.0, 0.0, 0.6))


def test_error_is_expressed_in_base_link():
    vx, vy, _ = ctl().compute(Pose2D(0.0, 0.0, math.pi / 2), Pose2D(0.5, 0.0, math.pi / 2), 0.04)
    assert (vx, vy) == pytest.approx((0.0, -1.0), abs=1e-12)


def test_output_limits_keep_the_direction():
    vx, vy, w = ctl().compute(Pose2D(), Pose2D(30.0, 40.0, 3.0), 0.04)
    assert math.hypot(vx, vy) == pytest.approx(2.2)
    assert vy / vx == pytest.approx(4.0 / 3.0)
    assert w == pytest.approx(4.0)


def test_braking_curve():
    vx, _, w = ctl(approach_decel=2.0, approach_angular_decel=8.0).compute(
        Pose2D(), Pose2D(0.25, 0.0, 1.0), 0.04)
    assert vx == pytest.approx(0.5)       # P: 2 * 0.25 = 0.5 is below sqrt(2 * 2 * 0.25) = 1
    assert w == pytest.approx(3.0)        # P: 3 * 1 is below min(4, sqrt(2 * 8 * 1) = 4)
    vx, _, _ = ctl(linear=PidGains(10.0), approach_decel=2.0).compute(
        Pose2D(), Pose2D(0.25, 0.0, 0.0), 0.04)
    assert vx == pytest.approx(1.0)       # 10 * 0.25 = 2.5 capped by sqrt(2*2*0.25) = 1


def test_rotate_first_rotates_before_moving():
    c = ctl(strategy='rotate_first', rotate_first_tolerance=0.05)
    vx, vy, w = c.compute(Pose2D(), Pose2D(1.0, 0.0, 1.0), 0.04)
    assert (vx, vy) == (0.0, 0.0) and w == pytest.approx(3.0)
    vx, vy, w = c.compute(Pose2D(0.0, 0.0, 0.98), Pose2D(1.0, 0.0, 1.0), 0.04)
    assert vx != 0.0


def test_anti_windup_stops_the_integral_while_saturated():
    c = ctl(linear=PidGains(1.0, ki=1.0, integral_limit=5.0), max_speed=0.5)
    for _ in range(100):
        c.compute(Pose2D(), Pose2D(10.0, 0.0, 0.0), 0.04)
    assert c._pid_x.integral == 0.0
    c2 = ctl(linear=PidGains(1.0, ki=1.0, integral_limit=0.3))
    for _ in range(100):
        c2.compute(Pose2D(), Pose2D(0.1, 0.0, 0.0), 0.04)
    assert c2._pid_x.integral == pytest.approx(0.3)    # bounded on its own


def test_derivative_term():
    p = Pid(PidGains(kp=0.0, kd=0.5))
    pd, _ = p.terms(1.0, 0.1)
    assert pd == 0.0                       # no derivative on the first sample
    p.commit(1.0, 0.0, False)
    pd, _ = p.terms(1.2, 0.1)
    assert pd == pytest.approx(1.0)        # 0.5 * 0.2 / 0.1


def test_unknown_strategy_is_refused():
    with pytest.raises(ValueError):
        ctl(strategy='fast')


def test_constant_angular_speed_leaves_the_heading_alone():
    c = ctl(constant_angular_speed=2.0, strategy='rotate_first')
    vx, vy, w = c.compute(Pose2D(0.0, 0.0, 1.0), Pose2D(0.5, 0.0, -2.0), 0.04)
    assert w == 2.0
    assert math.hypot(vx, vy) == pytest.approx(1.0)     # translating although misaligned


def test_bang_bang_profiles_by_hand():
    from cambada_motion.core.trajectory import duration, profile, stretch, time_to, velocity_at
    # rest to rest, 1 m at 2 m/s^2 under 10 m/s: a triangle, 2*sqrt(1/2) s, peak sqrt(2)
    ph = profile(1.0, 0.0, 10.0, 2.0)
    assert duration(ph) == pytest.approx(2 * math.sqrt(0.5))
    assert velocity_at(ph, 0.0, math.sqrt(0.5)) == pytest.approx(math.sqrt(2.0))
    # 3 m at 3 m/s^2 under 2.2 m/s: trapezoid d/v + v/a
    assert time_to(3.0, 0.0, 2.2, 3.0) == pytest.approx(3 / 2.2 + 2.2 / 3)
    # moving away at 1 m/s from a target 1 m ahead: stop (1/3 s, 1/6 m back), then 7/6 m
    assert time_to(1.0, -1.0, 10.0, 3.0) == pytest.approx(1 / 3 + 2 * math.sqrt(7 / 6 / 3))
    # too fast to stop: brake to 0 past the target, come back
    assert time_to(0.1, 2.0, 10.0, 2.0) == pytest.approx(1.0 + 2 * math.sqrt(0.9 / 2.0))
    # mirrored
    assert time_to(-3.0, 0.0, 2.2, 3.0) == pytest.approx(time_to(3.0, 0.0, 2.2, 3.0))
    # stretched to take 3 s instead
    v = stretch(3.0, 0.0, 2.2, 3.0, 3.0)
    assert time_to(3.0, 0.0, v, 3.0) == pytest.approx(3.0, abs=1e-6) and v < 2.2


def test_time_optimal_strategy_synchronises_and_respects_the_wheels():
    from cambada_motion.core.trajectory import plan_step
    kw = dict(dt=0.04, a=2.4, alpha=8.0, v_max=2.2, w_max=4.0, rim_speed=2.2,
              robot_radius=0.2, kp_linear=4.0, kp_angular=6.0)
    p = plan_step(3.0, 0.0, math.radians(170), 0.0, **kw)
    assert p.t_trans == pytest.approx(p.t_rot, rel=1e-3) or p.t_rot < p.t_trans
    assert p.v_limit + 0.2 * p.w_limit <= 2.2 + 1e-9       # |v| + R|w| within the rim speed
    assert p.v_along == pytest.approx(2.4 * 0.04) and p.w > 0.0   # accelerating at a
    near = plan_step(0.0005, 0.0, 0.0, 0.0, **kw)           # a plan shorter than a cycle
    assert near.t_trans < 0.04 and near.v_along == pytest.approx(0.002)   # kp * d
    c = ctl(strategy="time_optimal")
    vx, vy, w = c.compute(Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0), 0.04)
    assert vx < 0.0 and abs(vy) < 1e-12 and w == 0.0        # straight at the goal


def test_bang_bang_speeds_up_and_slows_down_at_different_rates():
    from cambada_motion.core.trajectory import profile, time_to
    # 3 m under 2.2 m/s, up at 3, down at 2.4: 2.2/3 + 2.2/2.4 + cruise
    cruise = (3.0 - 2.2 ** 2 / 6.0 - 2.2 ** 2 / 4.8) / 2.2
    assert time_to(3.0, 0.0, 2.2, 3.0, 2.4) == pytest.approx(2.2 / 3 + 2.2 / 2.4 + cruise)
    # a triangle: vp^2 = s / (1/(2a) + 1/(2d))
    ph = profile(0.5, 0.0, 10.0, 3.0, 2.0)
    vp = math.sqrt(0.5 / (1 / 6 + 1 / 4))
    assert ph == [(pytest.approx(vp / 3.0), 3.0), (pytest.approx(vp / 2.0), -2.0)]


def test_time_optimal_terminal_gain_caps_the_last_centimetres():
    from cambada_motion.core.trajectory import plan_step
    kw = dict(dt=0.04, a=3.0, alpha=10.0, v_max=2.2, w_max=4.0, rim_speed=2.2,
              robot_radius=0.2, kp_linear=4.0, kp_angular=6.0, decel=2.4, angular_decel=8.0)
    free = plan_step(0.05, 0.5, 0.0, 0.0, **kw)
    capped = plan_step(0.05, 0.5, 0.0, 0.0, terminal_gain=8.0, **kw)
    assert capped.v_along == pytest.approx(0.4) and capped.v_along < free.v_along   # 8/s * 5 cm
    far = plan_step(2.0, 0.0, 0.0, 0.0, terminal_gain=8.0, **kw)
    assert far.v_along == pytest.approx(3.0 * 0.04)                 # no effect far away


def test_old_strategy_name_still_works_with_a_deprecation_warning():
    import warnings
    from cambada_motion.core.controller import ControllerConfig, PidGains, PoseController
    from cambada_motion.core.geometry import Pose2D
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        old = PoseController(ControllerConfig(PidGains(4.0), PidGains(6.0), strategy='predictive'))
    assert any(issubclass(w.category, DeprecationWarning) for w in caught)
    new = PoseController(ControllerConfig(PidGains(4.0), PidGains(6.0), strategy='pid'))
    assert old.config.strategy == 'pid'
    args = (Pose2D(1.0, 0.5, 0.3), Pose2D(0.0, 0.0, 2.0), 0.04)
    assert old.compute(*args) == new.compute(*args)
