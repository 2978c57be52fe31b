"""The time-stamped motion plan (core/motion_plan.py), HWcomm's sampling of it, and the
closed loop of the three core objects following it in virtual time."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cambada_motion.core.geometry import Pose2D, rotate, wrap_angle
from cambada_motion.core.hwcomm_cycle import HwcommConfig, HwcommCycle
from cambada_motion.core.motion_plan import (CROSS_EXCURSION, CROSS_SHARE_MAX, START_WITHIN,
                                              MotionPlan, PlanLimits, cross_return_time,
                                              fastest_speed, plan_motion, rotation_profile,
                                              within_wheels)
from cambada_motion.core.robot import DEFAULT_ROBOT as R
from cambada_motion.core.simulation import simulate

from test_timing import AGENT, ROBOT, agent_cycle, hwcomm_cycle, plant

KIN = R.kinematics()
LIMITS = PlanLimits(R.max_linear_accel, R.max_angular_accel,
                    fastest_speed(KIN, R.max_wheel_speed), R.max_angular_speed,
                    R.max_wheel_speed)
MOVES = [(1.0, 90.0, 0.0), (2.0, 0.0, 0.0), (2.0, 90.0, 0.0), (3.0, 170.0, 0.0),
         (4.0, 45.0, 0.0), (1.5, 180.0, 0.0), (3.0, 0.0, 90.0), (5.0, 90.0, 0.0)]


def _plan(m, deg, h0, velocity=(0.0, 0.0, 0.0)):
    start, goal = Pose2D(0.0, 0.0, math.radians(h0)), Pose2D(m, 0.0, math.radians(h0 + deg))
    return plan_motion(start, velocity, goal, t0=0.0, limits=LIMITS, kinematics=KIN), goal


def test_the_fastest_direction_is_rim_speed_over_cos_30():
    assert LIMITS.max_speed == pytest.approx(R.rim_speed / math.cos(math.radians(30.0)),
                                             rel=1e-4)


def test_rotation_profile_is_the_bang_bang_rotation_where_nothing_else_binds():
    """pi/2 from rest at alpha 10, w_max 4: 0.4 s up, cruise, 0.4 s down:
    t = angle / w_max + w_max / alpha = 0.3927 + 0.4 = 0.7927 s."""
    step = 0.01
    w, t_end = rotation_profile(math.pi / 2, 0.0, np.full(200, 4.0), 10.0, step)
    assert t_end == pytest.approx(math.pi / 8 + 0.4, abs=step)
    assert float(np.sum((w[1:] + w[:-1]) * 0.5) * step) == pytest.approx(math.pi / 2)
    assert np.max(w) <= 4.0 + 1e-9
    assert np.max(np.abs(np.diff(w))) <= 10.0 * step * 1.01


def test_a_rotation_turning_away_brakes_first_without_a_step():
    """0.5 rad to go while turning away at 0.3 rad/s (alpha 10, w_max 4): braked to rest
    in 0.03 s first (w -0.3, -0.2, -0.1, then 0), which adds 0.3^2 / 20 = 0.0045 rad,
    then the rotation of 0.5045 rad from rest: bang-bang, 2 sqrt(0.5045 / 10) = 0.449 s.
    A profile that began at 0 stepped w by 0.3 rad/s, three cycles of HWcomm's angular
    limit, and the robot turned behind its plan (5 m / 90 deg, combined robustness
    condition)."""
    step = 0.01
    w, t_end = rotation_profile(0.5, -0.3, np.full(200, 4.0), 10.0, step)
    assert w[:4] == pytest.approx([-0.3, -0.2, -0.1, 0.0], abs=1e-12)
    assert np.max(np.abs(np.diff(w))) <= 10.0 * step * 1.01
    assert float(np.sum((w[1:] + w[:-1]) * 0.5) * step) == pytest.approx(0.5)
    assert t_end == pytest.approx(0.03 + 2.0 * math.sqrt(0.5045 / 10.0), abs=step)


def test_pure_translation_in_an_idle_wheel_direction_is_the_bang_bang_time():
    """2 m along body x (wheel 2 at 180 deg is idle): 2 sqrt(d / a) = 1.633 s, peak
    2.45 m/s, above the rim speed 2.2 the old plan was held to."""
    plan, goal = _plan(2.0, 0.0, 0.0)
    assert plan.duration == pytest.approx(2.0 * math.sqrt(2.0 / 3.0), abs=0.02)
    assert max(plan.vx) == pytest.approx(math.sqrt(2.0 * 3.0), abs=0.03)
    assert plan.x[-1] == pytest.approx(2.0, abs=1e-3)


def test_sideways_is_the_slowest_direction_and_a_cruise_heading_beats_it():
    """3 m along body -y (heading 90 deg, travel along odom x), turning directly (there is
    no turn): capped at C r = 2.2 m/s, 2.2 / 3 + 3 / 2.2 = 2.097 s. Turning 30 deg to a
    heading where a wheel is idle while speeding up, and back while slowing down, is
    faster: up to 2.54 m/s."""
    start, goal = Pose2D(0.0, 0.0, math.pi / 2), Pose2D(3.0, 0.0, math.pi / 2)
    direct = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS,
                         kinematics=KIN, vias=(None,))
    assert max(direct.vx) == pytest.approx(2.2, abs=1e-3)
    assert direct.duration == pytest.approx(2.2 / 3.0 + 3.0 / 2.2, abs=0.02)
    cruise = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS, kinematics=KIN)
    assert cruise.via is not None
    assert abs(abs(wrap_angle(cruise.via - start.theta)) - math.radians(30.0)) < 1e-6
    assert max(cruise.vx) > 2.3 and cruise.duration < direct.duration - 0.03
    assert abs(wrap_angle(cruise.theta[-1] - goal.theta)) < math.radians(0.1)


@pytest.mark.parametrize('m,deg,h0', MOVES)
def test_each_standard_move_plan_is_feasible_and_ends_at_the_goal(m, deg, h0):
    """Along the plan's own heading every wheel stays within C, the acceleration over the
    floor within a_max and the angular one within its limit; it ends at rest on the goal."""
    plan, goal = _plan(m, deg, h0)
    t = np.array(plan.times)
    vx, vy, w, th = (np.array(v) for v in (plan.vx, plan.vy, plan.w, plan.theta))
    for k in range(len(t)):
        bx, by = rotate(vx[k], vy[k], -th[k])
        assert max(abs(s) for s in KIN.inverse(bx, by, w[k])) <= R.max_wheel_speed * 1.002
    dt = np.diff(t)
    assert np.max(np.hypot(np.diff(vx), np.diff(vy)) / dt) <= R.max_linear_accel * 1.02
    assert np.max(np.abs(np.diff(w)) / dt) <= R.max_angular_accel * 1.02
    assert math.hypot(plan.x[-1] - goal.x, plan.y[-1] - goal.y) < 1e-3
    assert abs(wrap_angle(th[-1] - goal.theta)) < math.radians(0.1)
    assert (vx[-1], vy[-1], w[-1]) == (0.0, 0.0, 0.0)
    # the heading is the integral of the angular velocity
    assert th[-1] - th[0] == pytest.approx(float(np.sum((w[1:] + w[:-1]) * 0.5 * dt)),
                                           abs=1e-6)


def test_cross_return_time_is_braking_then_back_over_the_excursion():
    """p0 = 0.6 m/s at 2 m/s^2: braked in 0.3 s, 0.09 m off the line; back from rest over
    0.09 m, half accelerating and half braking, in 2 sqrt(0.045 / 2) = 0.3 sqrt 2 s."""
    assert cross_return_time(0.6, 2.0) == pytest.approx(0.3 + 0.3 * math.sqrt(2.0))


def test_a_plan_from_motion_brakes_a_velocity_across_the_line():
    """1 m/s across a 2 m line: keeping within CROSS_EXCURSION would need a share of
    1 / (2 * 3 * 0.008) = 20.8 of a_max, so the share is CROSS_SHARE_MAX = 0.6: across at
    0.6 * 3 = 1.8 m/s^2 (off the line by 1 / (2 * 1.8) = 0.278 m at most), along at
    sqrt(1 - 0.36) * 3 = 2.4 m/s^2."""
    plan, goal = _plan(2.0, 0.0, 0.0, velocity=(0.0, 1.0, 0.0))
    assert plan.vy[0] == pytest.approx(1.0)
    assert plan.vy[-1] == 0.0 and plan.x[-1] == pytest.approx(2.0, abs=1e-3)
    dt = plan.times[1] - plan.times[0]
    assert (plan.vy[1] - plan.vy[0]) / dt == pytest.approx(-CROSS_SHARE_MAX * 3.0)
    assert (plan.vx[1] - plan.vx[0]) / dt == pytest.approx(0.8 * 3.0)
    assert max(plan.y) == pytest.approx(1.0 / (2.0 * 1.8), abs=1e-3)


def test_braking_with_a_velocity_across_the_line_keeps_within_the_disc():
    """A replan while braking, 0.39 m before the goal at 1.55 m/s, 1.5 cm off the line
    it drove (a camera's noise): the new line is 2.2 deg off the velocity, so 0.059 m/s
    of it is across. Braked at a_max across and at a_max along, the plan asked for
    sqrt(2) a_max = 4.24 m/s^2; the limiter took it from the braking along the line and the
    robot overshot. Now the two share the disc: within a_max at every sample, back on the
    line within CROSS_EXCURSION, and at rest on the goal."""
    start, goal = Pose2D(0.39, 0.015, 0.0), Pose2D(0.0, 0.0, 0.0)
    plan = plan_motion(start, (-1.55, 0.0, 0.0), goal, t0=0.0, limits=LIMITS,
                       kinematics=KIN)
    t, vx, vy = (np.array(v) for v in (plan.times, plan.vx, plan.vy))
    accel = np.hypot(np.diff(vx), np.diff(vy)) / np.diff(t)
    assert accel.max() <= R.max_linear_accel * 1.02
    ux, uy = -start.x / math.hypot(start.x, start.y), -start.y / math.hypot(start.x, start.y)
    off = [abs((x - start.x) * uy - (y - start.y) * ux) for x, y in zip(plan.x, plan.y)]
    assert max(off) <= CROSS_EXCURSION * 1.05
    assert math.hypot(plan.x[-1] - goal.x, plan.y[-1] - goal.y) < 1e-3


def test_within_wheels_scales_a_start_beyond_the_wheels_and_keeps_its_direction():
    """Facing 45 deg and moving at 2.28 m/s along -x of odom, wheel 0 turns at
    44.05 rad/s, above C = 44: scaled by 0.999 * 44 / 44.05 into the wheels. 2.2 m/s is
    within them and comes back unchanged."""
    th = math.radians(45.0)
    wheels = KIN.inverse(-2.28 * math.cos(th), 2.28 * math.sin(th), 0.0)
    top = max(abs(v) for v in wheels)
    assert top > R.max_wheel_speed
    vx, vy, w = within_wheels(th, (-2.28, 0.0, 0.0), KIN, R.max_wheel_speed)
    assert (vx, vy, w) == pytest.approx((-2.28 * START_WITHIN * R.max_wheel_speed / top,
                                         0.0, 0.0))
    assert within_wheels(th, (-2.2, 0.0, 0.3), KIN, R.max_wheel_speed) == (-2.2, 0.0, 0.3)


def test_a_replan_at_the_wheels_limit_keeps_its_speed():
    """A replan 2.2 m before the goal, cruising at the wheels' limit (2.28 m/s at 45 deg,
    a hair above C): unscaled, every speed cap starts beyond the wheels and the plan
    falls back to half speed, 1.27 m/s, arriving after 1.82 s. Scaled into the wheels
    (v0 = 2.2755 m/s) it cruises on and brakes at a_max:
    (2.2 - v0^2 / 6) / v0 + v0 / 3 = 1.346 s."""
    th = math.radians(45.0)
    plan = plan_motion(Pose2D(2.2, 0.0, th), (-2.28, 0.0, 0.0), Pose2D(0.0, 0.0, th),
                       t0=0.0, limits=LIMITS, kinematics=KIN)
    v0 = 2.28 * START_WITHIN * R.max_wheel_speed / max(
        abs(v) for v in KIN.inverse(-2.28 * math.cos(th), 2.28 * math.sin(th), 0.0))
    assert plan.duration == pytest.approx((2.2 - v0 * v0 / 6.0) / v0 + v0 / 3.0, abs=0.015)
    speed = np.hypot(plan.vx, plan.vy)
    assert speed[np.asarray(plan.times) < 0.55].min() > 2.27
    assert math.hypot(plan.x[-1], plan.y[-1]) < 1e-3


def test_a_replan_turning_away_at_the_wheels_limit_keeps_its_speed():
    """1.9 m before the goal at 2.3 m/s, facing 40 deg and turning away from the goal's
    45 deg at -0.5 rad/s: within C with that rotation (wheel 0 at 43.3 rad/s), beyond it
    without (45.3). Unscaled, every speed cap, which may stop the rotation at once, starts
    beyond the wheels and the plan falls back to 1.27 m/s (1.58 s). The translation
    scaled within the wheels without the rotation (v0 = 2.3 * 0.999 * 44 / 45.3 = 2.232 m/s), it
    cruises on and brakes at a_max: (1.9 - v0^2 / 6) / v0 + v0 / 3 = 1.223 s."""
    th = math.radians(40.0)
    plan = plan_motion(Pose2D(1.9, 0.0, th), (-2.3, 0.0, -0.5),
                       Pose2D(0.0, 0.0, math.radians(45.0)), t0=0.0, limits=LIMITS,
                       kinematics=KIN)
    body = (-2.3 * math.cos(th), 2.3 * math.sin(th))
    assert max(abs(v) for v in KIN.inverse(*body, -0.5)) < R.max_wheel_speed
    v0 = 2.3 * START_WITHIN * R.max_wheel_speed / max(abs(v) for v in KIN.inverse(*body, 0.0))
    assert math.hypot(plan.vx[0], plan.vy[0]) == pytest.approx(v0)
    assert plan.duration == pytest.approx((1.9 - v0 * v0 / 6.0) / v0 + v0 / 3.0, abs=0.03)
    assert math.degrees(plan.theta[-1]) == pytest.approx(45.0, abs=0.1)


def test_sample_is_linear_between_points_and_none_outside():
    p = MotionPlan(10.0, (0.0, 0.1, 0.3), (0.0, 1.0, 1.0), (0.0, 0.0, -2.0), (0.0, 0.5, 0.5),
                   (0.0, 0.0, 0.1))
    assert p.sample(10.05) == pytest.approx((0.5, 0.0, 0.25))
    assert p.sample(10.2) == pytest.approx((1.0, -1.0, 0.5))
    assert p.sample(9.99) is None and p.sample(10.31) is None
    d = p.decimated(2, 10.0)
    assert d.times == (0.0, 0.3) and d.vy == (0.0, -2.0)


def _cycle(**kw) -> HwcommCycle:
    cfg = replace(HwcommConfig(), limiter_frame='world', max_linear_accel=1e3,
                  max_angular_accel=1e4, chord_arc=False, **kw)
    return HwcommCycle(cfg, KIN)


def test_hwcomm_samples_the_plan_for_the_hold_it_starts_at_the_wheels():
    """A ramp v(tau) = 3 tau along odom x, the robot facing +y (theta 90 deg): the cycle
    at bus time t0 - d_a + 0.1 puts on the bus v at tau = 0.1 + dt/2 = 0.105 s, i.e.
    0.315 m/s, in base_link: (0, -0.315)."""
    d_a, dt = R.actuation_delay, 0.01
    times = tuple(k * 0.01 for k in range(101))
    plan = MotionPlan(5.0, times, tuple(3.0 * t for t in times), (0.0,) * 101, (0.0,) * 101,
                      (math.pi / 2,) * 101)
    c = _cycle()
    now = 5.0 - d_a + 0.1
    assert c.set_plan(plan, now) is None and c.source == 'plan'
    out = c.step(now)
    assert out.executed[0] == pytest.approx(0.0, abs=1e-9)
    assert out.executed[1] == pytest.approx(-3.0 * (0.1 + dt / 2), rel=1e-6)
    # after the plan's end: rest
    assert c.step(5.0 - d_a + 1.2).executed == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_the_newest_input_wins_and_bad_plans_are_refused():
    c = _cycle()
    plan = MotionPlan(1.0 + R.actuation_delay, (0.0, 1.0), (1.0, 1.0), (0.0, 0.0), (0.0, 0.0),
                      (0.0, 0.0))
    assert c.set_plan(plan, 1.0) is None and c.source == 'plan'
    assert c.set_command(0.5, 0.0, 0.0, 1.01)
    assert c.source == 'cmd_vel'
    assert c.step(1.02).executed[0] == pytest.approx(0.5)
    assert c.set_plan(plan, 1.03) is None and c.source == 'plan'
    assert c.step(1.04).executed[0] == pytest.approx(1.0)
    bad = [replace(plan, vx=(math.nan, 1.0)), replace(plan, times=(0.0, 0.0)),
           replace(plan, times=(0.1, 1.0)), replace(plan, vx=(1.0,)),
           replace(plan, t0=1.0 - 0.6 + R.actuation_delay),      # older than cmd_timeout
           replace(plan, t0=3.0 + R.actuation_delay)]            # another clock
    for b in bad:
        assert c.set_plan(b, 1.05) is not None, b
    assert c.source == 'plan'
    c.set_emergency_stop(True)
    assert c.set_plan(plan, 1.06) == 'emergency stop engaged'
    c.set_emergency_stop(False)
    # a plan ages like a cmd_vel: stale after cmd_timeout, then braking
    assert c.set_plan(replace(plan, t0=2.0 + R.actuation_delay, times=(0.0, 10.0),
                              vx=(1.0, 1.0), vy=(0.0, 0.0), w=(0.0, 0.0),
                              theta=(0.0, 0.0)), 2.0) is None
    assert not c.step(2.4).stale and c.step(2.6).stale


class LateAgent:
    """The agent's core, but its cycles between ``since`` and ``until`` never happen (a
    stalled agent process)."""

    def __init__(self, core, since: float, until: float):
        self.core, self.since, self.until = core, since, until

    def __getattr__(self, name):
        return getattr(self.core, name)

    def step(self, now, dt):
        return None if self.since <= now < self.until else self.core.step(now, dt)


@pytest.mark.parametrize('late', [None, (1.0, 1.13)])
def test_closed_loop_follows_the_plan_even_with_a_late_agent(late):
    """3 m with a 170 deg turn, world-frame limiter, in virtual time: the robot arrives as
    fast as the first plan said, stays on the line and does not overshoot; with the agent
    silent for 130 ms just before braking (the old plan held a cruise command then) the
    arrival is the same within a camera frame."""
    start, goal = Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(170.0))
    first = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS, kinematics=KIN)
    core = agent_cycle(strategy='time_optimal', plan_output='plan', plan_frame='world')
    agent = core if late is None else LateAgent(core, *late)
    tr = simulate(agent, hwcomm_cycle(limiter_frame='world'), plant(start),
                  agent_period=AGENT['control_period'], camera_period=1.0 / ROBOT['camera_rate'],
                  sensing_delay=ROBOT['sensing_delay'], duration=3.5, goal=goal, hop=0.0005,
                  hwcomm_offset=0.005, agent_trigger='odom', hwcomm_on_cmd=True)
    inside = [math.hypot(p.x, p.y) < 0.02 and abs(wrap_angle(p.theta - goal.theta))
              < math.radians(2.0) for p in tr.true_pose]
    assert inside[-1]
    k = max(i for i, ok in enumerate(inside) if not ok) + 1
    # the first plan starts when the first camera frame arrives and takes effect d_a later
    t_plan = ROBOT['sensing_delay'] + AGENT['actuation_delay'] + first.duration
    assert tr.t[k] <= t_plan + 0.04
    assert max(abs(p.y) for p in tr.true_pose) < 0.01                 # on the line
    assert min(p.x for p in tr.true_pose) > -0.005                     # no overshoot


def test_with_the_body_frame_limiter_the_plan_leaves_room_for_the_turn_of_the_velocity():
    """hwcomm's default limiter (body frame) also limits w x v: a plan made for the world
    frame bends 1.5 m with a half turn by 6.0 cm in this loop; the body-frame plan (the
    translation at a fraction of a_max where that is faster) stays on the line."""
    start, goal = Pose2D(1.5, 0.0, 0.0), Pose2D(0.0, 0.0, math.pi)
    devs = {}
    for frame in ('world', 'body'):
        tr = simulate(agent_cycle(strategy='time_optimal', plan_frame=frame),
                      hwcomm_cycle(limiter_frame='body'), plant(start),
                      agent_period=AGENT['control_period'],
                      camera_period=1.0 / ROBOT['camera_rate'],
                      sensing_delay=ROBOT['sensing_delay'], duration=3.0, goal=goal,
                      hop=0.0005, hwcomm_offset=0.005, agent_trigger='odom',
                      hwcomm_on_cmd=True)
        assert tr.true_pose[-1].distance_to(goal) < 0.02
        devs[frame] = max(abs(p.y) for p in tr.true_pose)
    assert devs['world'] > 0.02 and devs['body'] < 0.005, devs
    plan = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS, kinematics=KIN,
                       frame='body')
    assert plan.accel_fraction < 1.0
