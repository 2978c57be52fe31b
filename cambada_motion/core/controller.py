"""The pose controller (paper §2): PID on the pose error, and the baseline strategy.

The goal is translated into an error relative to the (predicted) robot pose; PID
controllers turn the position error into a linear velocity and the heading error into
an angular velocity, which are then expressed in base_link for HWcomm.

Each PID has an output limit and anti-windup (the integral stops growing while the
output is saturated, and is bounded on its own). Two optional caps make the approach
fast without overshoot under an acceleration limit: a speed no larger than the
braking curve ``sqrt(2 * decel * distance)`` (and the same for the heading).

Strategies:

* ``pid`` — the paper's developed solution: translate and rotate at once, PID on the
  (predicted, or with the predictor off the sensed) pose. ``predictive``, its name until
  this release, still works with a deprecation warning.
* ``rotate_first`` — the paper's baseline: rotate on the spot until the heading error
  is below ``rotate_first_tolerance``, then move (holding the heading).
* ``time_optimal`` — beyond the paper: with ``plan_output = 'plan'`` (the default) a
  time-stamped plan at the limits themselves, with the direction-dependent wheel limit,
  kept while the robot follows it (refined by :mod:`cambada_motion.core.optimal_plan`)
  and evaluated by HWcomm at its own cycle (:mod:`cambada_motion.core.motion_plan`,
  :meth:`PoseController.plan`); with
  ``'cmd_vel'`` one velocity per cycle from a synchronised bang-bang plan that keeps
  margins for a late cycle (:mod:`cambada_motion.core.trajectory`), for base drivers that
  take only cmd_vel.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

from .geometry import Pose2D, rotate, wrap_angle
from .kinematics import OmniKinematics
from .motion_plan import MotionPlan, PlanLimits, fastest_speed, plan_motion, within_wheels
from .robot import DEFAULT_ROBOT as _R
from .trajectory import plan_step

STRATEGIES = ('pid', 'rotate_first', 'time_optimal')
#: What ``time_optimal`` sends: the whole plan (HWcomm samples it) or a velocity per cycle.
PLAN_OUTPUTS = ('plan', 'cmd_vel')
#: Old names, accepted for one release with a DeprecationWarning.
DEPRECATED_STRATEGIES = {'predictive': 'pid'}
#: time_optimal: a cruise heading within this (rad) is reached; replans then cruise at
#: the heading they start from until the turn to the goal's heading begins.
VIA_REACHED = 0.02
#: ... and the turn to the goal's heading has begun above this angular speed (rad/s).
VIA_TURNING = 0.05
#: The braking margins: slow down at this fraction of the acceleration limits.
DEFAULT_DECEL_FRACTION = 0.8


@dataclass
class PidGains:
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    integral_limit: float = 1.0   # |integral term| bound (output units)


class Pid:
    """A scalar PID with conditional-integration anti-windup."""

    def __init__(self, gains: PidGains):
        self.gains = gains
        self.integral = 0.0
        self._prev_error: float | None = None

    def reset(self) -> None:
        self.integral = 0.0
        self._prev_error = None

    def terms(self, error: float, dt: float) -> tuple[float, float]:
        """(P + D output, candidate integral) for this error; state is not changed."""
        g = self.gains
        d = 0.0 if self._prev_error is None or dt <= 0.0 else (error - self._prev_error) / dt
        lim = g.integral_limit
        integral = max(-lim, min(lim, self.integral + g.ki * error * dt))
        return g.kp * error + g.kd * d, integral

    def commit(self, error: float, integral: float, saturated: bool) -> None:
        """Keep the new integral unless the output saturated (anti-windup)."""
        if not saturated:
            self.integral = integral
        self._prev_error = error


@dataclass
class ControllerConfig:
    """The defaults are the agent's (the robot description's limits, the 0.8 margins)."""

    linear: PidGains
    angular: PidGains
    max_speed: float = _R.rim_speed                # m/s
    max_angular_speed: float = _R.max_angular_speed  # rad/s
    approach_decel: float = DEFAULT_DECEL_FRACTION * _R.max_linear_accel   # m/s^2; 0 = off
    approach_angular_decel: float = DEFAULT_DECEL_FRACTION * _R.max_angular_accel  # rad/s^2
    strategy: str = 'pid'
    rotate_first_tolerance: float = 0.035  # rad
    constant_angular_speed: float = 0.0   # rad/s; nonzero: rotate at it, heading not controlled
    # time_optimal: the plan's accelerations (hwcomm's limits to speed up, a margin below
    # them to slow down), and the wheels' rim speed C*r shared by |v| + R|w|
    plan_linear_accel: float = _R.max_linear_accel      # m/s^2, speeding up
    plan_linear_decel: float = DEFAULT_DECEL_FRACTION * _R.max_linear_accel   # slowing down
    plan_angular_accel: float = _R.max_angular_accel    # rad/s^2
    plan_angular_decel: float = DEFAULT_DECEL_FRACTION * _R.max_angular_accel
    plan_terminal_gain: float = 8.0     # 1/s: speed <= gain * distance at the end
    plan_lookahead: float = 2.0         # agent cycles: command the plan's velocity so far ahead
    rim_speed: float = _R.rim_speed     # m/s
    robot_radius: float = _R.robot_radius   # m
    # time_optimal with plan_output 'plan': the wheels themselves (geometry and C)
    plan_output: str = 'plan'
    plan_max_speed: float = 0.0         # m/s; 0 = the wheels' limit in each direction
    plan_frame: str = _R.limiter_frame  # the robot's limiter_frame (where a_max holds)
    wheel_angles: tuple[float, float, float] = _R.wheel_angles   # rad
    wheel_radius: float = _R.wheel_radius   # m
    max_wheel_speed: float = _R.max_wheel_speed  # rad/s: C, or less (RobotDescription.plan_wheel_speed)


def _turn_begins(plan: MotionPlan, toward: float) -> bool:
    """The plan speeds up a rotation toward ``toward`` (rad, its sign) within its first
    camera frame: a turn that begins now."""
    k = min(len(plan.w) - 1, 4)          # 40 ms at the planner's 10 ms grid
    s = math.copysign(1.0, wrap_angle(toward))
    return k > 0 and s * plan.w[k] > s * plan.w[0] + VIA_TURNING


def _braking_cap(error: float, decel: float) -> float:
    return math.inf if decel <= 0.0 else math.sqrt(2.0 * decel * abs(error))


class PoseController:
    """Goal pose + (predicted) pose -> body twist (vx, vy, w) in base_link."""

    def __init__(self, config: ControllerConfig):
        new = DEPRECATED_STRATEGIES.get(config.strategy)
        if new is not None:
            warnings.warn(f'strategy {config.strategy!r} is deprecated; use {new!r}',
                          DeprecationWarning, stacklevel=2)
            config = replace(config, strategy=new)
        if config.strategy not in STRATEGIES:
            raise ValueError(f'unknown strategy {config.strategy!r}; one of {STRATEGIES}')
        if config.plan_output not in PLAN_OUTPUTS:
            raise ValueError(f'unknown plan_output {config.plan_output!r}; one of {PLAN_OUTPUTS}')
        self.config = config
        kin = OmniKinematics(config.wheel_angles, config.robot_radius, config.wheel_radius)
        self._kinematics = kin
        self._plan_limits = PlanLimits(
            linear_accel=config.plan_linear_accel, angular_accel=config.plan_angular_accel,
            max_speed=min(fastest_speed(kin, config.max_wheel_speed),
                          config.plan_max_speed or math.inf),
            max_angular_speed=config.max_angular_speed,
            max_wheel_speed=config.max_wheel_speed)
        self._pid_x = Pid(config.linear)
        self._pid_y = Pid(config.linear)
        self._pid_w = Pid(config.angular)
        self.reset()

    def reset(self) -> None:
        for p in (self._pid_x, self._pid_y, self._pid_w):
            p.reset()
        # time_optimal: chosen again for the next goal
        self._fraction: float | None = None
        self._via = None           # None = not chosen; 'direct'; (heading, turn direction)

    @property
    def plan_limits(self) -> PlanLimits:
        """time_optimal's limits (the wheels' and hwcomm's)."""
        return self._plan_limits

    @property
    def plans(self) -> bool:
        """True when this controller's output is a :class:`MotionPlan` (:meth:`plan`)."""
        c = self.config
        return c.strategy == 'time_optimal' and c.plan_output == 'plan' \
            and not c.constant_angular_speed

    def can_start(self, pose: Pose2D, velocity: tuple[float, float, float]) -> bool:
        """Whether :meth:`plan` starts at ``velocity`` itself: not when it is beyond the
        wheels without the rotation that keeps it within them (a robot turning at the
        wheels' limit, as the optimum drives), which :func:`within_wheels` scales down."""
        return within_wheels(pose.theta, velocity, self._kinematics,
                             self._plan_limits.max_wheel_speed) == tuple(velocity)

    def plan(self, pose: Pose2D, goal: Pose2D, t0: float,
             velocity: tuple[float, float, float], refined: bool = False) -> MotionPlan:
        """``time_optimal``'s plan from ``pose`` (predicted for ``t0``, moving at
        ``velocity``: vx, vy over the floor in odom, w) to rest at ``goal``
        (:func:`plan_motion`). ``refined``: the optimiser will refine it
        (:mod:`cambada_motion.core.optimal_plan`), which finds its cruise headings
        itself, so the direct turn alone is planned (a third of the time)."""
        if refined and self._via is None:
            self._via = 'direct'
        # The first plan of a goal chooses among the accelerations and cruise headings;
        # the replans keep the choice (cheap, and no hesitation between two of them).
        vias, cruising = None, False
        if self._via == 'direct':
            vias = (None,)
        elif self._via is not None:
            left = wrap_angle(self._via[0] - pose.theta)
            cruising = abs(left) < VIA_REACHED or left * self._via[1] < 0.0
            # reached (or passed): cruise here and turn to the goal's heading as late as
            # the wheels allow, as planned (until that turn begins: below)
            vias = (pose.theta,) if cruising else (self._via[0],)
        plan = plan_motion(pose, velocity, goal, t0=t0, limits=self._plan_limits,
                           kinematics=self._kinematics, frame=self.config.plan_frame,
                           accel_fractions=None if self._fraction is None else
                           (self._fraction,), vias=vias)
        self._fraction = plan.accel_fraction   # kept while the goal is the same
        if cruising and _turn_begins(plan, goal.theta - pose.theta):
            # the late turn begins: go on with it from here (planned "as late as
            # possible" again on the next frame, it would stop and wait anew)
            self._via = 'direct'
        if self._via is None:
            self._via = 'direct' if plan.via is None else (
                plan.via, math.copysign(1.0, wrap_angle(plan.via - pose.theta)))
        return plan

    def compute(self, pose: Pose2D, goal: Pose2D, dt: float,
                velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
                ) -> tuple[float, float, float]:
        """The body twist for ``pose`` (predicted); ``velocity`` is the body twist in
        effect there (the newest executed command), used by ``time_optimal``."""
        cfg = self.config
        ex, ey = goal.x - pose.x, goal.y - pose.y
        eth = wrap_angle(goal.theta - pose.theta)
        if cfg.strategy == 'time_optimal' and not cfg.constant_angular_speed:
            return self._time_optimal(pose, ex, ey, eth, dt, velocity)

        if cfg.constant_angular_speed:   # the paper's Fig. 9 experiment
            w = cfg.constant_angular_speed
            eth = 0.0
        else:
            w = self._angular(eth, dt)
        # Linear: a PID per world axis, limited as a vector so the direction is kept.
        if cfg.strategy == 'rotate_first' and abs(eth) > cfg.rotate_first_tolerance:
            self._pid_x.reset()
            self._pid_y.reset()
            return 0.0, 0.0, w
        x_pd, x_int = self._pid_x.terms(ex, dt)
        y_pd, y_int = self._pid_y.terms(ey, dt)
        vx_w, vy_w = x_pd + x_int, y_pd + y_int
        speed = math.hypot(vx_w, vy_w)
        cap = min(cfg.max_speed, _braking_cap(math.hypot(ex, ey), cfg.approach_decel))
        saturated = speed > cap
        if saturated:
            vx_w, vy_w = vx_w * cap / speed, vy_w * cap / speed
        self._pid_x.commit(ex, x_int, saturated)
        self._pid_y.commit(ey, y_int, saturated)
        vx, vy = rotate(vx_w, vy_w, -pose.theta)
        return vx, vy, w

    def _time_optimal(self, pose: Pose2D, ex: float, ey: float, eth: float, dt: float,
                      velocity: tuple[float, float, float]) -> tuple[float, float, float]:
        cfg = self.config
        d = math.hypot(ex, ey)
        vwx, vwy = rotate(velocity[0], velocity[1], pose.theta)     # world frame
        if d > 1e-9:
            ux, uy = ex / d, ey / d
        else:
            ux, uy = 1.0, 0.0
        v_par = vwx * ux + vwy * uy
        px, py = vwx - v_par * ux, vwy - v_par * uy                  # across the line
        plan = plan_step(d, v_par, eth, velocity[2], dt=dt, a=cfg.plan_linear_accel,
                         alpha=cfg.plan_angular_accel, v_max=cfg.max_speed,
                         w_max=cfg.max_angular_speed, rim_speed=cfg.rim_speed,
                         robot_radius=cfg.robot_radius, kp_linear=cfg.linear.kp,
                         kp_angular=cfg.angular.kp, decel=cfg.plan_linear_decel,
                         angular_decel=cfg.plan_angular_decel,
                         terminal_gain=cfg.plan_terminal_gain,
                         lookahead=cfg.plan_lookahead)
        p = math.hypot(px, py)
        keep = max(0.0, 1.0 - cfg.plan_linear_decel * dt / p) if p > 1e-9 else 0.0
        vx_w = plan.v_along * ux + keep * px
        vy_w = plan.v_along * uy + keep * py
        vx, vy = rotate(vx_w, vy_w, -pose.theta)
        return vx, vy, plan.w

    def _angular(self, eth: float, dt: float) -> float:
        """Heading PID, then the output limit and the braking curve."""
        cfg = self.config
        w_pd, w_int = self._pid_w.terms(eth, dt)
        w_raw = w_pd + w_int
        w_cap = min(cfg.max_angular_speed, _braking_cap(eth, cfg.approach_angular_decel))
        w = max(-w_cap, min(w_cap, w_raw))
        self._pid_w.commit(eth, w_int, saturated=abs(w_raw) > w_cap)
        return w
