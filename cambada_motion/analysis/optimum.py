"""The true time optimum of a move, by direct optimal control (CasADi + IPOPT).

The minimum time from rest at ``start`` until the robot is within the goal tolerance (and
can stop there), under the constraints the nodes and the simulated robot enforce:

* every wheel ``|w_i| <= C`` with the real wheel geometry (the kinematics of
  :mod:`cambada_motion.core.kinematics`), so the base is faster in the directions in which
  one wheel is idle (C·r / cos 30° = 2.54 m/s with the config's wheels) than in the others;
* the acceleration limiter's disc ``|a| <= a_max``: over the floor for the ``world``
  frame, of the base_link velocity (``|a - ω × v| <= a_max``) for ``body``;
* ``|ω| <= max_angular_speed`` and ``|α| <= max_angular_accel``;
* the actuation delay d_a: nothing moves before it (the sensing delay does not hold the
  first motion back: a robot at rest is where its last frame says);
* arrival within the tolerance (2 cm, 2°) at a speed from which it can stop inside it
  (``v² / 2 a_max <= 2 tol``, and the same for the rotation).

The motion is discretised into ``n`` intervals of equal length T/n with piecewise-constant
accelerations (exact for the double integrator: positions are quadratic, velocities
linear within an interval); the wheel and limit constraints hold at every node. The time
is minimised by IPOPT from a straight-line bang-bang guess. ``line_tolerance`` also keeps
the path within that distance of the straight start-goal line (``line_optimum_s``).

Validated in ``test/unit/test_optimum.py`` against the closed-form bang-bang times (pure
rotation; pure translation along a direction in which one wheel is idle).

**The discrete cycle.** HWcomm changes the velocity in steps of at most a_max·dt at the
start of each cycle, not continuously; such a staircase covers a distance up to one cycle
sooner than the continuous profile through its mid-steps (which needs one more dt). So the
figure a run is compared to, :func:`move_optimum`, is d_a + the continuous optimum − one
HWcomm cycle: a lower bound for the discrete robot too.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass

from ..core.optimal_plan import interval_end
from ..core.robot import RobotDescription
from .metrics import bang_bang_time

TOL_XY = 0.02                 # m, as the metrics' arrival
TOL_YAW = math.radians(2.0)   # rad


@dataclass(frozen=True)
class Optimum:
    time_s: float             # d_a + the motion's time: what a run's time to goal compares to
    motion_s: float           # the motion alone
    t: tuple                  # s, from the goal (d_a included), the profile at the nodes
    x: tuple
    y: tuple
    theta: tuple
    speed: tuple              # m/s, |v|
    omega: tuple              # rad/s


def minimum_time(start, goal, robot: RobotDescription, frame: str = 'world',
                 line_tolerance: float | None = None, tol_xy: float = TOL_XY,
                 tol_yaw: float = TOL_YAW, n: int = 80) -> Optimum:
    """The time optimum from rest at ``start`` (x, y, yaw) to ``goal`` (see the module)."""
    import casadi as ca
    import numpy as np

    if frame not in ('world', 'body'):
        raise ValueError("frame must be 'world' or 'body'")
    kin = robot.kinematics()
    x0, y0, th0 = (float(v) for v in start)
    gx, gy, gth = (float(v) for v in goal)
    dth = math.atan2(math.sin(gth - th0), math.cos(gth - th0))
    gth = th0 + dth                              # the short way round
    a_max, al_max = robot.max_linear_accel, robot.max_angular_accel
    w_max, c = robot.max_angular_speed, robot.max_wheel_speed
    d = math.hypot(gx - x0, gy - y0)

    opti = ca.Opti()
    T = opti.variable()
    X = opti.variable(6, n + 1)                  # x, y, theta, vx, vy, w (world frame)
    U = opti.variable(3, n)                      # ax, ay, alpha
    h = T / n
    for k in range(n):
        xk, uk = X[:, k], U[:, k]
        opti.subject_to(X[:, k + 1] == interval_end(xk, uk, h))
        if frame == 'world':
            opti.subject_to(uk[0] ** 2 + uk[1] ** 2 <= a_max ** 2)
        else:   # the change of the base_link velocity: a - w x v
            bx, by = uk[0] + xk[5] * xk[4], uk[1] - xk[5] * xk[3]
            opti.subject_to(bx ** 2 + by ** 2 <= a_max ** 2)
        opti.subject_to(opti.bounded(-al_max, uk[2], al_max))
    for k in range(n + 1):
        xk = X[:, k]
        c_, s_ = ca.cos(xk[2]), ca.sin(xk[2])
        vbx, vby = c_ * xk[3] + s_ * xk[4], -s_ * xk[3] + c_ * xk[4]
        for wheel in kin.inverse(vbx, vby, xk[5]):    # the nodes' kinematics, symbolic
            opti.subject_to(opti.bounded(-c, wheel, c))
        opti.subject_to(opti.bounded(-w_max, xk[5], w_max))
        if line_tolerance is not None and d > 1e-9:
            cross = ((xk[0] - x0) * (gy - y0) - (xk[1] - y0) * (gx - x0)) / d
            opti.subject_to(opti.bounded(-line_tolerance, cross, line_tolerance))
    opti.subject_to(X[:, 0] == ca.DM([x0, y0, th0, 0.0, 0.0, 0.0]))
    end = X[:, n]
    opti.subject_to((end[0] - gx) ** 2 + (end[1] - gy) ** 2 <= tol_xy ** 2)
    opti.subject_to((end[3] ** 2 + end[4] ** 2) / (2.0 * a_max) <= 2.0 * tol_xy)
    opti.subject_to(opti.bounded(-tol_yaw, end[2] - gth, tol_yaw))
    opti.subject_to(end[5] ** 2 / (2.0 * al_max) <= 2.0 * tol_yaw)
    opti.subject_to(T >= 1e-3)
    opti.minimize(T)

    # initial guess: straight line, bang-bang in distance and in heading, at the slow speed
    v_guess = robot.rim_speed
    t_guess = max(bang_bang_time(d, v_guess, a_max), bang_bang_time(dth, w_max, al_max), 0.05)
    s = np.linspace(0.0, 1.0, n + 1)
    prog = 3 * s ** 2 - 2 * s ** 3                 # smooth 0 -> 1
    dprog = (6 * s - 6 * s ** 2) / t_guess
    opti.set_initial(T, t_guess)
    opti.set_initial(X[0, :], x0 + (gx - x0) * prog)
    opti.set_initial(X[1, :], y0 + (gy - y0) * prog)
    opti.set_initial(X[2, :], th0 + dth * prog)
    opti.set_initial(X[3, :], (gx - x0) * dprog)
    opti.set_initial(X[4, :], (gy - y0) * dprog)
    opti.set_initial(X[5, :], dth * dprog)
    opti.set_initial(U, 0.0)
    opti.solver('ipopt', {'print_time': False}, {'print_level': 0, 'max_iter': 3000,
                                                 'tol': 1e-8, 'sb': 'yes'})
    sol = opti.solve()
    motion = float(sol.value(T))
    xs = np.array(sol.value(X))
    ts = robot.actuation_delay + np.linspace(0.0, motion, n + 1)
    return Optimum(robot.actuation_delay + motion, motion, tuple(ts.tolist()),
                   tuple(xs[0].tolist()), tuple(xs[1].tolist()), tuple(xs[2].tolist()),
                   tuple(np.hypot(xs[3], xs[4]).tolist()), tuple(xs[5].tolist()))


def _cache_dir() -> str:
    return os.environ.get('CAMBADA_MOTION_CACHE',
                          os.path.join(os.path.expanduser('~'), '.cache', 'cambada_motion'))


def cached_minimum_time(start, goal, robot: RobotDescription, frame: str = 'world',
                        line_tolerance: float | None = None, n: int = 80,
                        tol_yaw: float = TOL_YAW) -> Optimum:
    """:func:`minimum_time`, solved once per move, robot, frame and line tolerance: the
    solve is kept as JSON in ``$CAMBADA_MOTION_CACHE`` (default ~/.cache/cambada_motion)."""
    key = json.dumps({'start': [round(float(v), 6) for v in start],
                      'goal': [round(float(v), 6) for v in goal], 'robot': asdict(robot),
                      'frame': frame, 'line': line_tolerance, 'n': n, 'yaw': tol_yaw, 'v': 1},
                     sort_keys=True)
    path = os.path.join(_cache_dir(), 'optimum-' + hashlib.sha256(key.encode()).hexdigest()[:20]
                        + '.json')
    try:
        with open(path) as f:
            return Optimum(**{k: (tuple(v) if isinstance(v, list) else v)
                              for k, v in json.load(f).items()})
    except (OSError, ValueError, TypeError):
        pass
    opt = minimum_time(start, goal, robot, frame, line_tolerance, tol_yaw=tol_yaw, n=n)
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, 'w') as f:
            json.dump(asdict(opt), f)
    except OSError:
        pass
    return opt


def rest_arrival(start, goal, robot: RobotDescription, line_tolerance: float = 0.02,
                 n: int = 80, frame: str = 'world') -> float | None:
    """What a robot that *stops on the goal* can do at best: d_a + the time at which the
    least-time motion from rest to rest exactly at ``goal`` (within ``line_tolerance`` of
    the straight line, the acceleration disc of ``frame``; the agent's optimiser,
    :class:`~cambada_motion.core.optimal_plan.TrajectoryOptimizer`, with N = ``n`` and no
    wheel margin) is within the tolerance (2 cm, 2 deg) for good. ``optimum_s`` lets the
    robot arrive still moving, as fast as it could stop inside the tolerance (it would stop
    up to 2 cm and 2 deg past the goal); a robot that ends on the goal cannot use that, and
    on a move its rotation limits (1.5 m / 180 deg) that alone costs about 0.08 s.
    A local optimum of IPOPT from plan_motion's plan; None if it finds none."""
    import numpy as np

    from ..core.geometry import Pose2D, wrap_angle
    from ..core.motion_plan import PlanLimits, fastest_speed, plan_motion
    from ..core.optimal_plan import Job, OptimizerConfig, TrajectoryOptimizer
    kin = robot.kinematics()
    c = robot.max_wheel_speed
    limits = PlanLimits(robot.max_linear_accel, robot.max_angular_accel,
                        fastest_speed(kin, c), robot.max_angular_speed, c)
    s, g = Pose2D(*(float(v) for v in start)), Pose2D(*(float(v) for v in goal))
    guess = plan_motion(s, (0.0, 0.0, 0.0), g, t0=0.0, limits=limits, kinematics=kin,
                        frame=frame)
    d = math.hypot(g.x - s.x, g.y - s.y)
    line = (g.x, g.y, (g.x - s.x) / d, (g.y - s.y) / d) if d > 1e-9 else (g.x, g.y, 1.0, 0.0)
    gth = guess.theta[-1] + wrap_angle(g.theta - guess.theta[-1])
    opt = TrajectoryOptimizer(OptimizerConfig(limits, tuple(robot.wheel_angles),
                                              robot.robot_radius, robot.wheel_radius,
                                              intervals=n, wheel_margin=1.0,
                                              max_iterations=3000, frame=frame,
                                              line_weight=0.0))   # T alone: a bound
    plan = opt.solve(Job(0.0, (s.x, s.y, s.theta, 0.0, 0.0, 0.0), (g.x, g.y, gth), line,
                         line_tolerance, guess), step=0.001)
    if plan is None:
        return None
    x, y, th = (np.asarray(v) for v in (plan.x, plan.y, plan.theta))
    ok = (np.hypot(x - g.x, y - g.y) < TOL_XY) & \
        (np.abs(np.angle(np.exp(1j * (th - g.theta)))) < TOL_YAW)
    bad = np.flatnonzero(~ok)
    k = bad[-1] + 1 if len(bad) else 0
    return robot.actuation_delay + float(plan.times[min(k, len(plan.times) - 1)])


def cached_rest_arrival(start, goal, robot: RobotDescription,
                        line_tolerance: float = 0.02, frame: str = 'world') -> float | None:
    """:func:`rest_arrival`, solved once per move, robot and frame (as
    :func:`cached_minimum_time`)."""
    key = {'start': [round(float(v), 6) for v in start],
           'goal': [round(float(v), 6) for v in goal], 'robot': asdict(robot),
           'line': line_tolerance, 'kind': 'rest', 'v': 1}
    if frame != 'world':
        key['frame'] = frame
    key = json.dumps(key, sort_keys=True)
    path = os.path.join(_cache_dir(), 'rest-' + hashlib.sha256(key.encode()).hexdigest()[:20]
                        + '.json')
    try:
        with open(path) as f:
            return json.load(f)['time_s']
    except (OSError, ValueError, TypeError, KeyError):
        pass
    t = rest_arrival(start, goal, robot, line_tolerance, frame=frame)
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, 'w') as f:
            json.dump({'time_s': t}, f)
    except OSError:
        pass
    return t


def move_optimum(start, goal, robot: RobotDescription, frame: str, cycle_period: float,
                 line_tolerance: float = 0.02, check_yaw: bool = True) -> dict:
    """``optimum_s`` (free path) and ``line_optimum_s`` (within ``line_tolerance`` of the
    straight line) of a move: d_a + the continuous optimum − one HWcomm cycle (see the
    module doc), cached. ``check_yaw`` False: any final heading (Fig. 9).
    With the heading checked also ``rest_optimum_s``: the same for a robot that stops on
    the goal (:func:`rest_arrival`, in ``frame``), the floor of such a strategy."""
    yaw = TOL_YAW if check_yaw else math.pi
    free = cached_minimum_time(start, goal, robot, frame, tol_yaw=yaw)
    line = cached_minimum_time(start, goal, robot, frame, line_tolerance, tol_yaw=yaw)
    out = {'optimum_s': free.time_s - cycle_period,
           'line_optimum_s': max(line.time_s, free.time_s) - cycle_period}
    if check_yaw:
        rest = cached_rest_arrival(start, goal, robot, line_tolerance, frame)
        if rest is not None:
            out['rest_optimum_s'] = rest - cycle_period
    return out
