"""The optimiser that refines time_optimal's plans (core/optimal_plan.py), the plan helpers
it splices with (core/motion_plan.py), and the agent keeping the plan it made
(core/agent_cycle.py), checked in the closed loop of the core objects in virtual time."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cambada_motion.core.geometry import Pose2D, wrap_angle
from cambada_motion.core.motion_plan import MotionPlan, plan_motion
from cambada_motion.core.optimal_plan import (InlineSolver, Job, OptimizerConfig, Pending,
                                              PlanRefiner, TrajectoryOptimizer)
from cambada_motion.core.robot import DEFAULT_ROBOT as R
from cambada_motion.core.simulation import simulate

from test_motion_plan import KIN, LIMITS
from test_timing import AGENT, ROBOT, agent_cycle, hwcomm_cycle, plant

pytest.importorskip('casadi')

CONFIG = OptimizerConfig(LIMITS, tuple(R.wheel_angles), R.robot_radius, R.wheel_radius)
OPT = TrajectoryOptimizer(CONFIG)


def _job(start: Pose2D, goal: Pose2D, guess: MotionPlan | None = None) -> Job:
    guess = guess or plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS,
                                 kinematics=KIN)
    d = math.hypot(goal.x - start.x, goal.y - start.y)
    line = (goal.x, goal.y, (goal.x - start.x) / d, (goal.y - start.y) / d) if d else \
        (goal.x, goal.y, 1.0, 0.0)
    gth = guess.theta[-1] + wrap_angle(goal.theta - guess.theta[-1])
    return Job(0.0, (start.x, start.y, start.theta, 0.0, 0.0, 0.0), (goal.x, goal.y, gth),
               line, 0.005, guess)


def test_pure_rotation_is_the_closed_form_bang_bang_time():
    """pi/2 from rest to rest at alpha 10, w_max 4: 0.4 s up, cruise, 0.4 s down:
    pi/8 + 0.4 = 0.7927 s (the heuristic plan is the guess; the optimum is the same)."""
    plan = OPT.solve(_job(Pose2D(0.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.pi / 2)))
    assert plan is not None
    assert plan.duration == pytest.approx(math.pi / 8 + 0.4, abs=2e-3)
    assert plan.theta[-1] == pytest.approx(math.pi / 2, abs=1e-6)


def test_translation_where_a_wheel_is_idle_is_the_closed_form_bang_bang_time():
    """2 m along body -x (wheel 2 at 180 deg idle, the base's fastest direction, 2.54 m/s):
    the peak sqrt(d a) = 2.45 m/s stays below it, so 2 sqrt(d / a) = 1.633 s."""
    plan = OPT.solve(_job(Pose2D(2.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0)))
    assert plan is not None
    assert plan.duration == pytest.approx(2.0 * math.sqrt(2.0 / 3.0), abs=2e-3)
    assert plan.x[-1] == pytest.approx(0.0, abs=1e-6)


def test_sideways_the_optimum_swings_the_heading_and_beats_the_heuristic_plan():
    """3 m along the body's y axis, the wheels' slowest direction: plan_motion cruises at a
    cruise heading 30 deg off; the optimum turns 30 deg, then swings through 60 deg at its
    peak (a rotating base is faster than C r / cos 30 in some directions), and turns back.
    Every wheel stays within C at every 10 ms sample, and the acceleration within a_max."""
    start, goal = Pose2D(3.0, 0.0, math.pi / 2), Pose2D(0.0, 0.0, math.pi / 2)
    heuristic = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS,
                            kinematics=KIN)
    plan = OPT.solve(_job(start, goal, heuristic))
    assert plan is not None
    assert plan.duration < heuristic.duration - 0.02
    speed = np.hypot(plan.vx, plan.vy)
    assert speed.max() > LIMITS.max_speed + 0.1           # beyond C r / cos 30 deg
    th = np.asarray(plan.theta)
    assert th.max() - th.min() > math.radians(50.0)
    for vx, vy, w, t in zip(plan.vx, plan.vy, plan.w, plan.theta):
        c, s = math.cos(t), math.sin(t)
        wheels = KIN.inverse(c * vx + s * vy, -s * vx + c * vy, w)
        assert max(abs(v) for v in wheels) <= R.max_wheel_speed * 1.002
    acc = np.hypot(np.diff(plan.vx), np.diff(plan.vy)) / np.diff(plan.times)
    assert acc.max() <= R.max_linear_accel * 1.001
    assert max(abs(v) for v in plan.y) <= 0.006   # on the line: 5 mm at the nodes, a little more between


@pytest.mark.parametrize('dist,turn_deg', [(5.0, 90.0), (4.0, 45.0), (3.0, 170.0)])
def test_of_the_paths_of_about_the_least_time_the_optimum_is_the_one_nearest_the_line(
        dist, turn_deg):
    """Where the turn sets the time, min T alone leaves the path anywhere in the band (the
    5 mm of the job: out to 5.2-5.8 mm); T + line_weight * mean(d^2) at the default
    (1000 s/m^2) keeps it within 1.9 mm, at most 2 ms slower (measured: 1.5, 1.1 and 0.4 ms)."""
    job = _job(Pose2D(dist, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(turn_deg)))
    free = TrajectoryOptimizer(replace(CONFIG, line_weight=0.0)).solve(job)
    near = OPT.solve(job)
    assert CONFIG.line_weight == 1000.0
    assert max(abs(y) for y in free.y) > 0.005
    assert max(abs(y) for y in near.y) < 0.0019
    assert 0.0 <= near.duration - free.duration < 0.002


def test_the_warm_up_times_a_job_from_rest_and_one_from_a_moving_state(monkeypatch):
    """The warm-up, whose time tells the refiner how far ahead to ask, solves WARM_UP_MOVE
    from rest and from its plan's state ``lead`` into the move, as a goal's first job
    (moving: such jobs take more iterations than one from rest), and returns the longer."""
    from cambada_motion.core import optimal_plan
    jobs, clock = [], iter([0.0, 0.05, 1.0, 1.12])
    monkeypatch.setattr(optimal_plan, 'solve_job', lambda config, job: jobs.append(job))
    monkeypatch.setattr('time.perf_counter', lambda: next(clock))
    assert optimal_plan.warm_up(CONFIG, lead=0.25) == pytest.approx(0.12)
    rest, moving = jobs
    assert rest.t0 == 0.0 and rest.state[3:] == (0.0, 0.0, 0.0)
    assert moving.t0 == 0.25 and math.hypot(moving.state[3], moving.state[4]) > 0.3
    assert moving.guess.t0 == 0.0 and moving.goal == rest.goal


def test_since_and_spliced_keep_the_plan_and_join_another_at_its_start():
    plan = plan_motion(Pose2D(1.0, 0.0, 0.0), (0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 1.0),
                       t0=10.0, limits=LIMITS, kinematics=KIN)
    rest = plan.since(10.235)
    assert rest.t0 == 10.235 and rest.times[0] == 0.0
    assert all(b > a for a, b in zip(rest.times, rest.times[1:]))
    assert rest.end == pytest.approx(plan.end)
    for t in (10.235, 10.4, 10.77, plan.end - 1e-3):
        assert rest.state(t) == pytest.approx(plan.state(t), abs=1e-9)
    other = MotionPlan(10.5, (0.0, 0.2), (0.3, 0.0), (0.0, 0.0), (0.0, 0.0), (1.0, 1.0),
                       (0.7, 0.73), (0.0, 0.0))
    joined = plan.spliced(other)
    assert joined.state(10.3) == pytest.approx(plan.state(10.3))
    assert joined.state(10.6) == pytest.approx(other.state(10.6))
    assert joined.end == pytest.approx(10.7)


BODY = replace(CONFIG, frame='body')


def test_the_body_frame_disc_is_the_world_disc_without_rotation():
    """2 m along body -x, no turn: w = 0, so |a - w x v| = |a| and the body-frame optimum
    is the same closed-form 2 sqrt(d / a) = 1.633 s."""
    plan = TrajectoryOptimizer(BODY).solve(_job(Pose2D(2.0, 0.0, 0.0), Pose2D(0.0, 0.0, 0.0)))
    assert plan is not None
    assert plan.duration == pytest.approx(2.0 * math.sqrt(2.0 / 3.0), abs=2e-3)


def test_a_body_frame_plan_leaves_room_for_the_turn_of_the_velocity():
    """1.5 m with a half turn: the world-frame plan asks |a - w x v| up to far beyond
    a_max (the turn of its velocity); the body-frame plan keeps it within a_max at every
    10 ms sample (within 3 %: the disc holds at the nodes, 25 ms apart here), and is
    slower for it."""
    start, goal = Pose2D(1.5, 0.0, 0.0), Pose2D(0.0, 0.0, math.pi)

    def body_accel(plan):
        vx, vy, w, t = (np.asarray(v) for v in (plan.vx, plan.vy, plan.w, plan.times))
        ax, ay = np.diff(vx) / np.diff(t), np.diff(vy) / np.diff(t)
        return np.hypot(ax + w[:-1] * vy[:-1], ay - w[:-1] * vx[:-1])
    world = OPT.solve(_job(start, goal))
    body = TrajectoryOptimizer(BODY).solve(_job(start, goal, plan_motion(
        start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS, kinematics=KIN, frame='body')))
    assert world is not None and body is not None
    assert body_accel(world).max() > 1.5 * R.max_linear_accel
    assert body_accel(body).max() <= 1.03 * R.max_linear_accel
    assert body.duration > world.duration


def _loop(start, goal, *, refiner=None, hop=0.0005, duration=4.0, agent=None, frame='world'):
    agent = agent or agent_cycle(strategy='time_optimal', plan_output='plan',
                                 plan_frame=frame)
    agent.refiner = refiner
    tr = simulate(agent, hwcomm_cycle(limiter_frame=frame), plant(start),
                  agent_period=AGENT['control_period'], camera_period=1.0 / ROBOT['camera_rate'],
                  sensing_delay=ROBOT['sensing_delay'], duration=duration, goal=goal, hop=hop,
                  hwcomm_offset=0.005, agent_trigger='odom', hwcomm_on_cmd=True)
    inside = [math.hypot(p.x - goal.x, p.y - goal.y) < 0.02
              and abs(wrap_angle(p.theta - goal.theta)) < math.radians(2.0)
              for p in tr.true_pose]
    assert inside[-1]
    k = max(i for i, ok in enumerate(inside) if not ok) + 1
    return agent, tr, tr.t[k]


@pytest.mark.parametrize('move', [(3.0, 0.0, 90.0), (4.0, 45.0, 0.0), (3.0, 170.0, 0.0)])
def test_the_refined_plan_takes_over_and_arrives_sooner_on_the_line(move):
    """In the loop (the answer 50 ms after the job, taken 0.25 s into the plan): one job,
    taken, no replan while driving; sooner than plan_motion's plan alone by >= 1 %,
    within 1 cm of the line, no overshoot."""
    m, deg, h0 = move
    start = Pose2D(m, 0.0, math.radians(h0))
    goal = Pose2D(0.0, 0.0, math.radians(h0 + deg))
    _, _, t_plain = _loop(start, goal)
    refiner = PlanRefiner(InlineSolver(CONFIG, latency=0.05))
    agent, tr, t_opt = _loop(start, goal, refiner=refiner)
    assert (refiner.sent, refiner.taken, refiner.late, refiner.failed) == (1, 1, 0, 0)
    assert t_opt < t_plain - 0.01 * t_plain, (t_opt, t_plain)
    assert max(abs(p.y) for p in tr.true_pose) < 0.01
    assert min(p.x for p in tr.true_pose) > -0.005


@pytest.mark.parametrize('move', [(4.0, 45.0, 0.0), (3.0, 170.0, 0.0)])
def test_with_the_body_frame_limiter_the_refined_plan_takes_over_too(move):
    """The same with hwcomm's body-frame limiter and the optimiser in that frame: taken,
    sooner than plan_motion's body-frame plan by >= 2 %, within 1 cm of the line, no
    overshoot."""
    m, deg, h0 = move
    start = Pose2D(m, 0.0, math.radians(h0))
    goal = Pose2D(0.0, 0.0, math.radians(h0 + deg))
    _, _, t_plain = _loop(start, goal, frame='body')
    refiner = PlanRefiner(InlineSolver(BODY, latency=0.05))
    _, tr, t_opt = _loop(start, goal, refiner=refiner, frame='body')
    assert (refiner.sent, refiner.taken, refiner.late, refiner.failed) == (1, 1, 0, 0)
    assert t_opt < t_plain - 0.02 * t_plain, (t_opt, t_plain)
    assert max(abs(p.y) for p in tr.true_pose) < 0.01
    assert min(p.x for p in tr.true_pose) > -0.005


def test_an_answer_that_comes_too_late_is_not_taken_and_the_plan_goes_on():
    """A solve that never answers: the robot arrives on the plan it had (made with the
    direct turn: the optimiser finds the cruise headings, so none are tried first; 1.4 %
    slower here than with them). One slower than the lead: the answer is refused (its
    start has passed), asked once more further ahead, and taken then."""
    start, goal = Pose2D(3.0, 0.0, math.pi / 2), Pose2D(0.0, 0.0, math.pi / 2)
    _, _, t_plain = _loop(start, goal)
    never = PlanRefiner(InlineSolver(CONFIG, latency=5.0))
    _, tr, t = _loop(start, goal, refiner=never)
    assert never.taken == 0 and never.late == 0 and never.sent == 1
    assert t <= t_plain * 1.02
    assert min(p.x for p in tr.true_pose) > -0.005
    slow = PlanRefiner(InlineSolver(CONFIG, latency=0.3))
    _, _, t_slow = _loop(start, goal, refiner=slow)
    assert slow.late == 1 and slow.sent == 2 and slow.taken == 1
    assert t_slow < t


def test_a_slow_optimiser_is_asked_ahead_of_its_answer_and_the_plan_stands_alone():
    """Answers 0.6 s after the job, later than the lead (0.25 s): told so by its warm-up
    (``slowest``), the refiner asks for the plan from 2 * 0.6 + MIN_AHEAD = 1.22 s
    ahead, and the agent's own plan searches the cruise headings meanwhile. The answer is
    taken, and 4 m / 45 deg arrives as with answers in time. Without the warm-up's time
    the first answer comes too late, the robot drives the direct turn meanwhile, and the
    move is slower by more than 2 %."""
    start, goal = Pose2D(4.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(45.0))
    _, _, t_fast = _loop(start, goal, refiner=PlanRefiner(InlineSolver(CONFIG, latency=0.05)))
    told = PlanRefiner(InlineSolver(CONFIG, latency=0.6), slowest=lambda: 0.6)
    assert not told.in_time() and told.ahead() == pytest.approx(1.26)
    _, tr, t_told = _loop(start, goal, refiner=told)
    assert (told.taken, told.late) == (1, 0)
    assert t_told <= t_fast + 0.011
    assert max(abs(p.y) for p in tr.true_pose) < 0.01
    untold = PlanRefiner(InlineSolver(CONFIG, latency=0.6))
    _, _, t_untold = _loop(start, goal, refiner=untold)
    assert untold.late == 1 and t_untold > t_told * 1.02, (t_untold, t_told)


def test_the_plan_made_is_kept_while_the_robot_follows_it_even_with_slow_hops():
    """15 ms on every hop (odom, the plan, the executed commands): replanning from scratch
    every frame let the late turn of 3 m / 170 deg slip and overshot 8.5 cm (2.42 s); the
    kept plan arrives as planned and stops at the goal."""
    start, goal = Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(170.0))
    agent, tr, t = _loop(start, goal, hop=0.015)
    first = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=LIMITS, kinematics=KIN)
    # the first odom frame arrives at d_s + hop; the plan takes effect d_a later
    t_plan = ROBOT['sensing_delay'] + 0.015 + AGENT['actuation_delay'] + first.duration
    assert t <= t_plan + 0.015
    assert min(p.x for p in tr.true_pose) > -0.005
    assert agent.replans <= 3 + int((4.0 - t) / 0.04) + 1   # driving: a few; then at rest


def test_from_rest_a_slow_first_plan_starts_when_it_can_be_on_the_bus():
    """Planning that takes 30 ms (the node's clock says so after it): the plan starts
    30 ms + PLAN_SEND after the cycle, resting until then, instead of losing its first
    30 ms to HWcomm's clock."""
    agent = agent_cycle(strategy='time_optimal', plan_output='plan', plan_frame='world')
    now = [0.0]
    agent.clock = lambda: now[0] + 0.03
    agent.on_pose(Pose2D(1.0, 0.0, 0.0), 0.0)
    from cambada_motion.core.predictor import ExecutedCommand
    agent.on_executed(ExecutedCommand(0.0, 0.0, 0.0, 0.0))
    agent.set_goal(Pose2D(0.0, 0.0, 0.0))
    now[0] = 0.01
    out = agent.step(0.01, 0.04)
    t_target = 0.01 + agent.actuation_delay
    start = t_target + 0.03 + agent.PLAN_SEND
    assert out.plan.t0 == pytest.approx(t_target)
    assert out.plan.sample(start - 1e-4) == pytest.approx((0.0, 0.0, 0.0))
    assert abs(out.plan.sample(start + 0.01)[0]) > 0.0


def test_hwcomm_runs_no_extra_cycle_for_the_plan_in_effect_sent_again():
    """The agent sends the plan it keeps on every frame (from the frame's t on): HWcomm
    sees it is the same plan (its next samples agree) and keeps its cycle's rhythm; a
    changed plan (or the first) gets its cycle at once, as a fresh cmd_vel."""
    hw = hwcomm_cycle(limiter_frame='world')
    plan = plan_motion(Pose2D(1.0, 0.0, 0.0), (0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 1.0),
                       t0=0.05, limits=LIMITS, kinematics=KIN)
    assert hw.set_plan(plan, 0.0) is None and hw.plan_changed
    assert hw.set_plan(plan.since(0.1), 0.06) is None and not hw.plan_changed
    other = plan_motion(Pose2D(1.0, 0.0, 0.0), (0.0, 0.0, 0.0), Pose2D(0.0, 0.5, 0.0),
                        t0=0.05, limits=LIMITS, kinematics=KIN)
    assert hw.set_plan(other.since(0.1), 0.06) is None and hw.plan_changed


class _Noisy:
    """The agent core fed poses with the timing runs' camera noise (seeded)."""

    def __init__(self, core, seed: int, xy: float = 0.002, yaw: float = 0.003):
        import random
        self.core, self.rng, self.xy, self.yaw = core, random.Random(seed), xy, yaw

    def __getattr__(self, name):
        return getattr(self.core, name)

    def on_pose(self, pose, t, *std):
        g = self.rng.gauss
        return self.core.on_pose(Pose2D(pose.x + g(0.0, self.xy), pose.y + g(0.0, self.xy),
                                        pose.theta + g(0.0, self.yaw)), t, *std)


def test_with_camera_noise_the_end_of_the_plan_is_driven_not_replanned():
    """2 mm / 0.003 rad of odometry noise, 3 m / 170 deg: in its last tenths of a second,
    too short for the optimiser, a plan a few mm off is finished and what is left is
    corrected from rest (0.4 cm overshoot with this seed); replanned there from the noisy
    poses, the robot overshot by 1.9 cm."""
    start, goal = Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(170.0))
    core = agent_cycle(strategy='time_optimal', plan_output='plan', plan_frame='world')
    core.refiner = PlanRefiner(InlineSolver(CONFIG, latency=0.05))
    agent = _Noisy(core, seed=470)
    tr = simulate(agent, hwcomm_cycle(limiter_frame='world'), plant(start),
                  agent_period=AGENT['control_period'], camera_period=1.0 / ROBOT['camera_rate'],
                  sensing_delay=ROBOT['sensing_delay'], duration=4.0, goal=goal, hop=0.0005,
                  hwcomm_offset=0.005, agent_trigger='odom', hwcomm_on_cmd=True)
    assert min(p.x for p in tr.true_pose) > -0.01
    end = tr.true_pose[-1]
    assert math.hypot(end.x, end.y) < 0.02
    assert abs(wrap_angle(end.theta - goal.theta)) < math.radians(2.0)


def test_a_correction_keeps_to_the_side_of_the_line_it_is_on():
    """The line from (4, 0) to the origin (along -x; left of it is -y). A state 1 cm to
    its right (y = +1 cm) moving away at 0.2 m/s across it: it stops 0.2^2 / 4 = 1 cm
    further out, so the band is from -3 mm (the line's own tolerance on the other side)
    to 1 + 1 + 0.2 = 2.2 cm on its side. Moving back toward the line at 0.2 m/s it stops
    0 cm off, so the band is [-3 mm, 1.2 cm]: it may not use the other side."""
    refiner = PlanRefiner(InlineSolver(CONFIG), line_tolerance=0.003)
    refiner.new_goal(Pose2D(4.0, 0.0, 0.0), Pose2D())
    line, away, _ = refiner._line_for((2.0, 0.01, 0.0, -2.0, 0.2, 0.0))
    assert line == (0.0, 0.0, -1.0, 0.0)
    # cross = (x - gx) uy - (y - gy) ux = y: positive to the right of the line
    assert away == pytest.approx((-0.003, 0.022))
    _, back, _ = refiner._line_for((2.0, 0.01, 0.0, -2.0, -0.2, 0.0))
    assert back == pytest.approx((-0.003, 0.012))


def test_a_plan_from_off_the_line_comes_back_to_it_by_its_weight_or_through_the_funnel():
    """3 m before the goal, 1.3 cm to the left of the line (the band from there: -1.5 to
    +0.3 cm), at 2.5 m/s with 33 deg of its 90 deg still to turn. The least time alone
    (line_weight 0) swings across the band and rides its far side (1.5 cm off, 0.4 s in
    and later); with the band closing in at 4 cm/s (plan_return_speed 0.04) the path is
    within the 3 mm of the line from 0.4 s on, in the same time (within 1 ms); with the
    default line_weight it is within 2.2 mm from 0.2 s on, 1.2 ms later."""
    start, goal = Pose2D(3.0, -0.013, 1.0), Pose2D(0.0, 0.0, math.pi / 2)
    guess = plan_motion(start, (-2.5, 0.0, 0.0), goal, t0=0.0, limits=CONFIG.limits,
                        kinematics=KIN, frame=CONFIG.frame, vias=(None,))
    job = Job(0.0, (3.0, -0.013, 1.0, -2.5, 0.0, 0.0), (0.0, 0.0, math.pi / 2),
              (0.0, 0.0, -1.0, 0.0), (-0.015, 0.003), guess)
    least_time = TrajectoryOptimizer(replace(CONFIG, line_weight=0.0))
    free = least_time.solve(job)
    back = least_time.solve(replace(job, funnel=(0.003, 0.04)))
    near = OPT.solve(job)
    late = [y for t, y in zip(free.times, free.y) if t >= 0.4]
    assert min(late) < -0.014
    assert all(abs(y) <= 0.0031 for t, y in zip(back.times, back.y) if t >= 0.4)
    assert back.duration == pytest.approx(free.duration, abs=0.001)
    assert all(abs(y) <= 0.0023 for t, y in zip(near.times, near.y) if t >= 0.2)
    assert 0.0 <= near.duration - free.duration < 0.002


def test_a_correction_may_pass_the_goal_only_as_far_as_it_must():
    """The line from (4, 0) to the origin (along -x). 5 cm before the goal at 0.6 m/s
    toward it, with plans at 3 m/s^2 (braking at STOP_SHARE 0.9 of it, 2.7 m/s^2): it
    stops 0.6^2 / 5.4 = 6.67 cm on, 1.67 cm past the goal, so the bound is 1.67 + 0.2 =
    1.87 cm. At 0.2 m/s it stops 0.74 cm on, before the goal: the bound is the
    tolerance, 3 mm. Without ``plan_accel``, BRAKE (2 m/s^2): 0.36 / 4 - 0.05 + 0.002.
    From 0.6 m before the goal (beyond OVERSHOOT_RANGE) there is none."""
    refiner = PlanRefiner(InlineSolver(CONFIG), plan_accel=3.0)
    refiner.new_goal(Pose2D(4.0, 0.0, 0.0), Pose2D())
    assert refiner._line_for((0.05, 0.0, 0.0, -0.6, 0.0, 0.0))[2] == pytest.approx(0.0187, abs=1e-4)
    assert refiner._line_for((0.05, 0.0, 0.0, -0.2, 0.0, 0.0))[2] == pytest.approx(0.003)
    plain = PlanRefiner(InlineSolver(CONFIG))
    plain.new_goal(Pose2D(4.0, 0.0, 0.0), Pose2D())
    assert plain._line_for((0.05, 0.0, 0.0, -0.6, 0.0, 0.0))[2] == pytest.approx(0.042)
    # beyond OVERSHOOT_RANGE (0.5 m) before the goal: no bound
    assert refiner._line_for((0.6, 0.0, 0.0, -0.6, 0.0, 0.0))[2] == math.inf


def test_a_plan_within_its_time_does_not_pass_the_goal_beyond_its_overshoot():
    """10 cm before the goal at 0.6 m/s toward it (it can stop in 6 cm), with 90 deg to
    turn: the turn sets the least time (0.793 s), and the translation has time to spare.
    Without a bound the optimum passes the goal by 14 mm and comes back (the same time);
    with ``overshoot`` 3 mm it stays before it, and takes no longer."""
    start, goal = Pose2D(0.1, 0.0, 0.0), Pose2D(0.0, 0.0, math.pi / 2)
    guess = plan_motion(start, (-0.6, 0.0, 0.0), goal, t0=0.0, limits=CONFIG.limits,
                        kinematics=KIN, frame=CONFIG.frame, vias=(None,))
    job = Job(0.0, (0.1, 0.0, 0.0, -0.6, 0.0, 0.0), (0.0, 0.0, math.pi / 2),
              (0.0, 0.0, -1.0, 0.0), 0.003, guess)
    free, bound = OPT.solve(job), OPT.solve(replace(job, overshoot=0.003))
    assert -min(free.x) > 0.01                     # it does pass the goal unbounded
    assert -min(bound.x) <= 0.003 + 1e-6
    assert bound.duration == pytest.approx(free.duration, abs=0.002)


def test_a_robot_knocked_off_the_optimum_turning_at_the_wheels_limit_goes_on_with_it_shifted(
        monkeypatch):
    """3 m sideways, the robot's true heading knocked by 0.04 rad 1 s in (a collision, or
    late cycles), while it turns at the wheels' limit: too far off to keep the plan, and
    too fast for the agent's own planner to start from. The plan goes on shifted by the
    knock, the optimiser replans from there, and the robot arrives within 1 % of the
    time without the knock, overshooting less than 5 mm. A plan of the agent's own from
    there starts slower (``within_wheels``): the robot arrives about 2 % later."""
    start, goal = Pose2D(3.0, 0.0, math.pi / 2), Pose2D(0.0, 0.0, math.pi / 2)
    _, _, t_plain = _loop(start, goal, refiner=PlanRefiner(InlineSolver(CONFIG, latency=0.05)))

    def knocked_run():
        agent = agent_cycle(strategy='time_optimal', plan_output='plan', plan_frame='world')
        agent.refiner = PlanRefiner(InlineSolver(CONFIG, latency=0.05))
        robot = plant(start)
        knocked = []

        def camera(t, pose):                # the knock moves the true pose, once
            if t >= 1.0 and not knocked:
                knocked.append(t)
                robot.pose = replace(robot.pose, theta=robot.pose.theta + 0.04)
                return robot.pose
            return pose
        tr = simulate(agent, hwcomm_cycle(limiter_frame='world'), robot,
                      agent_period=AGENT['control_period'],
                      camera_period=1.0 / ROBOT['camera_rate'],
                      sensing_delay=ROBOT['sensing_delay'], duration=4.0, goal=goal,
                      hop=0.0005, hwcomm_offset=0.005, agent_trigger='odom',
                      hwcomm_on_cmd=True, camera=camera)
        inside = [math.hypot(p.x - goal.x, p.y - goal.y) < 0.02
                  and abs(wrap_angle(p.theta - goal.theta)) < math.radians(2.0)
                  for p in tr.true_pose]
        assert knocked and inside[-1]
        t_arrive = tr.t[max(i for i, ok in enumerate(inside) if not ok) + 1]
        return t_arrive, -min(p.x for p in tr.true_pose)
    t_arrive, overshoot = knocked_run()
    assert t_arrive <= 1.01 * t_plain, (t_arrive, t_plain)
    assert overshoot < 0.005
    from cambada_motion.core.agent_cycle import AgentCycle
    monkeypatch.setattr(AgentCycle, '_shifted_plan', lambda self, *args: None)
    t_own, _ = knocked_run()
    assert t_own > 1.01 * t_plain, (t_own, t_plain)


def test_the_agents_planner_cannot_start_from_a_robot_turning_at_the_wheels_limit():
    """At 14 deg heading, 2.62 m/s with -1.82 rad/s (the optimum braking while it turns,
    4 m / 45 deg): within the wheels only with that rotation, so plan_motion would scale
    the start down; 1 m/s without rotation, or at rest, it starts as the robot moves."""
    controller = agent_cycle(strategy='time_optimal', plan_output='plan').controller
    pose = Pose2D(1.19, 0.0, math.radians(14.0))
    assert not controller.can_start(pose, (-2.62, 0.08, -1.82))
    assert controller.can_start(pose, (-1.0, 0.0, 0.0))
    assert controller.can_start(pose, (0.0, 0.0, 0.0))


def test_a_new_goal_while_moving_takes_over_from_the_plan_hwcomm_follows():
    """A new goal at 1.6 m/s: the new plan is the old one for PLAN_SWITCH after t_target,
    then its own. HWcomm samples a plan at the middle of its next hold, up to 15 ms after
    t_target; a new plan that began at t_target had those samples replaced by the old
    plan's, and accelerating at the limit from there the robot lagged it to the end (in
    the combined robustness condition it overshot 4 m / 45° by 2.4 cm)."""
    from cambada_motion.core.agent_cycle import AgentCycle
    from cambada_motion.core.predictor import ExecutedCommand
    d_a = AGENT['actuation_delay']
    core = agent_cycle(strategy='time_optimal', plan_output='plan', plan_frame='world')
    core.set_goal(Pose2D(3.0, 0.0, 0.0))
    core.on_pose(Pose2D(0.0, 0.0, 0.0), 0.0)
    old = core.step(0.0, 0.04).plan
    for k in range(60):                      # HWcomm follows it (heading 0: body = odom)
        s = old.sample(k * 0.01 + d_a + 0.005)
        core.on_executed(ExecutedCommand(k * 0.01, s[0], s[1], s[2]))
    x, y, th = old.state(0.5)[:3]
    core.on_pose(Pose2D(x, y, th), 0.5)
    core.set_goal(Pose2D(0.0, 2.0, 0.0))     # back and to the left: the plan turns at once
    now = 0.6
    new = core.step(now, 0.04).plan
    t = now + d_a
    assert math.hypot(*old.sample(t)[:2]) > 1.5
    for tt in np.arange(t, t + AgentCycle.PLAN_SWITCH, 0.001):
        assert new.sample(tt) == pytest.approx(old.sample(tt), abs=1e-6)
    later = t + AgentCycle.PLAN_SWITCH + 0.05
    assert math.hypot(new.sample(later)[0] - old.sample(later)[0],
                      new.sample(later)[1] - old.sample(later)[1]) > 0.05


def _straight(v: float, heading: float, t0: float = 0.0, n: int = 41, step: float = 0.02,
              start=(0.0, 0.0)) -> MotionPlan:
    """A plan at ``v`` m/s along +x, the robot's heading ``heading``, no rotation."""
    times = tuple(k * step for k in range(n))
    return MotionPlan(t0, times, (v,) * n, (0.0,) * n, (0.0,) * n, (heading,) * n,
                      tuple(start[0] + v * t for t in times), (start[1],) * n)


def test_a_plan_moved_as_the_robot_is_off_it_turns_about_that_point():
    """1 m/s along x from the origin, the robot 0.1 rad off in heading and (1, 2) mm off
    at x = 0.2 m: the plan turned by 0.1 about (0.2, 0) and shifted; its velocity turned
    with it (cos 0.1, sin 0.1) = (0.99500, 0.09983), the heading 0.1, w unchanged."""
    moved = _straight(1.0, 0.0).moved(0.001, 0.002, 0.1, about=(0.2, 0.0))
    assert moved.vx[5] == pytest.approx(0.995004) and moved.vy[5] == pytest.approx(0.0998334)
    assert moved.theta[5] == pytest.approx(0.1) and moved.w == (0.0,) * 41
    # the point at x = 0.2 (t = 0.2) stays where it is, shifted by (1, 2) mm
    assert (moved.x[10], moved.y[10]) == pytest.approx((0.201, 0.002))
    # x = 0.4 is 0.2 m on: (0.2 + 0.2 cos 0.1, 0.2 sin 0.1) + the shift
    assert (moved.x[20], moved.y[20]) == pytest.approx((0.200 + 0.199001 + 0.001,
                                                        0.0199667 + 0.002), abs=1e-6)


def test_heading_steps_are_where_the_heading_moves_beyond_its_rotation():
    """A plan turning at 1 rad/s whose heading steps by 0.01 rad between 0.1 and 0.12 s
    (a correction spliced in): the steps are 0 up to 0.1 s and 0.01 from 0.12 s on,
    wrapped across +-pi; HWcomm reads them between samples linearly."""
    times = tuple(k * 0.02 for k in range(11))
    theta = tuple(math.remainder(3.1 + t + (0.01 if t > 0.11 else 0.0), math.tau)
                  for t in times)
    plan = MotionPlan(0.0, times, (1.0,) * 11, (0.0,) * 11, (1.0,) * 11, theta)
    steps = plan.heading_steps()
    assert steps[:6] == pytest.approx((0.0,) * 6, abs=1e-12)
    assert steps[6:] == pytest.approx((0.01,) * 5, abs=1e-12)
    assert plan.interpolate(steps, 0.11) == pytest.approx(0.005)
    assert plan.interpolate(steps, -1.0) == 0.0 and plan.interpolate(steps, 9.0) == \
        pytest.approx(0.01)


def test_a_correction_with_the_robots_heading_takes_over_without_a_step_in_the_command():
    """1.5 m/s along x, the robot's heading 0 as the plan says until 0.2 s; from there
    a correction says the robot is 0.01 rad off (heading 0.01), its velocity turned with
    it (MotionPlan.moved). HWcomm must command on without a step: its base_link velocity
    stays (1.5, 0) through the splice, within one message and where a later message
    starts after it. Turned into base_link by the message's first heading alone, the
    command stepped by 1.5 * 0.01 = 0.015 m/s across where the splice came; braking at
    the limit, the direction-priority limiter takes such a step from the braking and the
    robot runs behind its plan to the end (1.5 m / 180 deg in the combined robustness
    condition: 6 ms behind, 1.9 cm overshoot)."""
    d_a = AGENT['actuation_delay']
    plan = _straight(1.5, 0.0)
    fixed = plan.spliced(plan.moved(0.0, 0.0, 0.01, about=(0.3, 0.0)).since(0.2))
    for later_message in (False, True):
        hw = hwcomm_cycle(limiter_frame='world')
        for k in range(100):                 # up to 1.5 m/s first
            now = -1.0 - d_a + 0.01 * k
            hw.set_command(1.5, 0.0, 0.0, now)
            hw.step(now)
        assert hw.set_plan(plan, -d_a) is None
        body = []
        for k in range(40):
            now = -d_a + 0.01 * k
            if k == 10:                      # a message in which the splice comes
                assert hw.set_plan(fixed.since(now + d_a), now) is None
            if later_message and k == 30:    # and one that starts after it
                assert hw.set_plan(fixed.since(now + d_a), now) is None
            body.append(hw.step(now).executed)
        for b in body:
            assert b[0] == pytest.approx(1.5, abs=1e-4) and b[1] == pytest.approx(0.0, abs=1e-6)


def test_a_correction_starts_from_the_velocity_the_robot_has():
    """The robot 0.02 rad off a plan at 1 m/s along x: the job the correction sends
    starts from the plan's velocity turned by 0.02 (the robot drives that), its heading
    0.02 on, its position the plan's turned about where the deviation was seen."""
    jobs = []

    def submit(job, now):
        jobs.append(job)
        return Pending(lambda now: True, lambda: None)
    refiner = PlanRefiner(submit, lead=0.2)
    plan = _straight(1.0, 0.0, n=101)
    refiner.new_goal(Pose2D(0.0, 0.0, 0.0), Pose2D(2.0, 0.0, 0.0))
    refiner.planned(plan, Pose2D(2.0, 0.0, 0.0), 0.0)
    assert refiner.refined(plan, 0.1, 0.1) is None      # that job's answer: none
    assert refiner.correct(plan, (0.0, 0.0, 0.02), 0.5, 0.5)
    x, y, th, vx, vy, w = jobs[-1].state
    assert jobs[-1].t0 == pytest.approx(0.7)
    assert (vx, vy, th) == pytest.approx((math.cos(0.02), math.sin(0.02), 0.02))
    assert (x, y) == pytest.approx((0.5 + 0.2 * math.cos(0.02), 0.2 * math.sin(0.02)))
