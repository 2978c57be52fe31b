"""The time-optimal plan by direct optimal control, refined while the robot drives.

Beyond the paper. :func:`~cambada_motion.core.motion_plan.plan_motion` builds its plan
from a translation profile and a rotation inside the wheel bounds; it cannot translate
faster than C r / cos 30 deg, and it cannot exploit that a base that rotates while it
translates reaches more than that in some directions (the wheel bounds of a rotating
base are no longer symmetric). The true optimum does both: on 3 m sideways it swings the
heading through more than 50 deg faster than C r / cos 30 deg (test_optimal_plan.py).
This module computes that plan with
CasADi and IPOPT, the method of :mod:`cambada_motion.analysis.optimum`, but to *rest at
the goal* (a plan a robot can drive), held within ``line_tolerance`` of the straight line:

* :class:`TrajectoryOptimizer` — the nonlinear program, built once (the start state, the
  goal and the line are its inputs): N intervals of length T/N with piecewise-constant
  accelerations (positions quadratic, velocities linear: exact for the limiter), every
  wheel ``|w_i| <= margin * C`` with the real wheel geometry at every node, the
  acceleration disc of HWcomm's limiter frame (:func:`accel_disc`: ``world`` over the
  floor; ``body`` of the base_link velocity, at both ends of each interval),
  ``|w| <= max_angular_speed``, ``|alpha| <= max_angular_accel``, and no node past the
  goal along the line by more than the job's ``overshoot``; minimise T plus
  ``line_weight`` times the mean of the nodes' squared distances from the line. A guess
  (the heuristic plan) selects the local optimum; the result is sampled at 10 ms as a
  :class:`MotionPlan`.
* :class:`PlanRefiner` — when to ask for it and what to do with the answer. A solve takes
  10-200 ms, longer than a camera frame, so it runs elsewhere (the agent: a worker
  process; the virtual-time loop: :class:`InlineSolver`): the robot starts on the
  heuristic plan at once, the optimiser plans from that plan's state ``lead`` seconds
  ahead, and its plan is spliced in there if it comes back in time. Nothing waits for it.

CasADi is imported only when a solver is built, so the rest of the package runs without it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

from .geometry import Pose2D, wrap_angle
from .kinematics import OmniKinematics
from .plan import MotionPlan, PlanLimits

#: The plans' sample spacing (s), as :func:`plan_motion`'s grid.
STEP = 0.01
#: The agent's plan_optimizer: refine with IPOPT, or not.
OPTIMIZERS = ('ipopt', 'off')


@dataclass(frozen=True)
class OptimizerConfig:
    """Everything the program depends on (hashable: the worker keeps one per config)."""

    limits: PlanLimits
    wheel_angles: tuple[float, float, float]
    robot_radius: float
    wheel_radius: float
    intervals: int = 40           # N
    #: the share of C and of a_max the plan may use at its nodes: between nodes the
    #: heading moves on and a wheel may exceed the node values a little
    wheel_margin: float = 0.99
    accel_margin: float = 1.0
    line_tolerance: float = 0.005  # m, from the straight line of the goal
    max_iterations: int = 300
    frame: str = 'world'          # the robot's limiter_frame: where the disc a_max holds
    #: s/m^2: the objective is T + line_weight * mean(d_k^2), d_k node k's distance from
    #: the line. Where a turn sets T the path has room in the band, and min T alone leaves
    #: it anywhere there; this picks the path nearest the line: at 1000, 5 m / 90 deg from
    #: rest in a 5 mm band is 1.5 ms slower and within 1.9 mm of the line, against 5.8 mm
    #: (test_optimal_plan.py). 0: T alone, as the bounds of analysis/optimum.py
    line_weight: float = 1000.0

    def kinematics(self) -> OmniKinematics:
        return OmniKinematics(self.wheel_angles, self.robot_radius, self.wheel_radius)


@dataclass(frozen=True)
class Job:
    """One solve: from ``state`` (x, y, theta, vx, vy, w; odom, vx vy over the floor) at
    wheel time ``t0`` to rest at ``goal`` (theta unwrapped as the plan should turn),
    within the tolerance of the line through ``line`` (x, y, ux, uy); ``guess``: the plan
    (t0 = 0) the solve starts from."""

    t0: float
    state: tuple[float, ...]
    goal: tuple[float, float, float]
    line: tuple[float, float, float, float]
    line_tolerance: float | tuple[float, float]   # m off it, or (least, most): the band
    guess: MotionPlan
    tag: int = 0                  # which plan it refines (the caller's bookkeeping)
    #: m: the most the path may pass the line's point (the goal, as PlanRefiner gives
    #: it) along (ux, uy): the end is at rest on the goal, but the least time to it may
    #: pass the goal and come back
    overshoot: float = math.inf
    #: (tolerance m, speed m/s): a band wider than +-tolerance closes in to it at this
    #: speed over the guess's time, so that a plan from off the line comes back to it
    #: instead of riding the band's far side; None: the band holds as it is
    funnel: tuple[float, float] | None = None


def interval_end(x, u, h):
    """The state (x, y, theta, vx, vy, w) after ``h`` s of the constant acceleration
    ``u`` (ax, ay, alpha) from ``x``: exact for the double integrator (CasADi symbols; the
    analysis's optimum uses it too)."""
    import casadi as ca
    return ca.vertcat(x[0] + h * x[3] + 0.5 * h * h * u[0],
                      x[1] + h * x[4] + 0.5 * h * h * u[1],
                      x[2] + h * x[5] + 0.5 * h * h * u[2],
                      x[3] + h * u[0], x[4] + h * u[1], x[5] + h * u[2])


def accel_disc(x, u, frame: str) -> tuple:
    """The squared acceleration the limiter of ``frame`` bounds by a_max², in state ``x``
    under ``u``: ``world`` |a|², ``body`` |a - w x v|² (the change of the base_link
    velocity; w x v = (-w vy, w vx))."""
    if frame == 'world':
        return (u[0] ** 2 + u[1] ** 2,)
    if frame == 'body':
        return ((u[0] + x[5] * x[4]) ** 2 + (u[1] - x[5] * x[3]) ** 2,)
    raise ValueError("frame must be 'world' or 'body'")


class TrajectoryOptimizer:
    """The program of the module doc, built on first use (CasADi's symbolic graph and the
    IPOPT instance, about 60 ms at N = 40)."""

    def __init__(self, config: OptimizerConfig):
        self.config = config
        self._solver = None

    def _build(self) -> None:
        import casadi as ca
        import numpy as np

        cfg, n = self.config, self.config.intervals
        lim = cfg.limits
        kin = cfg.kinematics()
        T = ca.SX.sym('T')
        X = ca.SX.sym('X', 6, n + 1)          # x, y, theta, vx, vy, w (odom)
        U = ca.SX.sym('U', 3, n)              # ax, ay, alpha
        P = ca.SX.sym('P', 4)                 # the line: a point and its direction
        h = T / n
        g, lo, hi = [], [], []
        a2 = (cfg.accel_margin * lim.linear_accel) ** 2
        c = cfg.wheel_margin * lim.max_wheel_speed
        for k in range(n):
            xk, uk = X[:, k], U[:, k]
            g.append(X[:, k + 1] - interval_end(xk, uk, h))
            lo += [0.0] * 6
            hi += [0.0] * 6
            for a in accel_disc(xk, uk, cfg.frame) + (
                    accel_disc(X[:, k + 1], uk, cfg.frame) if cfg.frame == 'body' else ()):
                g.append(a)
                lo.append(-math.inf)
                hi.append(a2)
        line_rows, along_rows = [], []
        off_line = 0                            # sum of the nodes' squared distances
        for k in range(1, n + 1):     # node 0 is the given start (it may be at C itself)
            xk = X[:, k]
            cs, sn = ca.cos(xk[2]), ca.sin(xk[2])
            bx, by = cs * xk[3] + sn * xk[4], -sn * xk[3] + cs * xk[4]
            for wheel in kin.inverse(bx, by, xk[5]):     # the nodes' kinematics, symbolic
                g.append(wheel)
                lo.append(-c)
                hi.append(c)
            line_rows.append(len(lo))
            g.append((xk[0] - P[0]) * P[3] - (xk[1] - P[1]) * P[2])
            off_line = off_line + g[-1] ** 2
            lo.append(0.0)
            hi.append(0.0)
            along_rows.append(len(lo))          # past the line's point, along it
            g.append((xk[0] - P[0]) * P[2] + (xk[1] - P[1]) * P[3])
            lo.append(-math.inf)
            hi.append(math.inf)
        f = T + cfg.line_weight * off_line / n   # least time, then nearest the line
        nlp = {'x': ca.vertcat(T, ca.vec(X), ca.vec(U)), 'p': P, 'f': f, 'g': ca.vertcat(*g)}
        opts = {'print_time': False,
                'ipopt': {'print_level': 0, 'sb': 'yes', 'max_iter': cfg.max_iterations,
                          'tol': 1e-6, 'acceptable_tol': 1e-4}}
        self._solver = ca.nlpsol('plan', 'ipopt', nlp, opts)
        self._lbg, self._ubg = np.array(lo), np.array(hi)
        self._line_rows, self._along_rows = np.array(line_rows), np.array(along_rows)

    def solve(self, job: Job, step: float = STEP) -> MotionPlan | None:
        """The plan of ``job`` (t0 = job.t0) sampled every ``step``, or None when IPOPT
        finds none."""
        import numpy as np

        if self._solver is None:
            self._build()
        cfg, n = self.config, self.config.intervals
        lim = cfg.limits
        nz = 1 + 6 * (n + 1) + 3 * n
        lbx, ubx = np.full(nz, -np.inf), np.full(nz, np.inf)
        lbx[0] = 1e-3

        def xi(k, j):
            return 1 + 6 * k + j
        s = np.asarray(job.state, dtype=float)
        for j in range(6):
            lbx[xi(0, j)] = ubx[xi(0, j)] = s[j]
        for j, v in enumerate((job.goal[0], job.goal[1], job.goal[2], 0.0, 0.0, 0.0)):
            lbx[xi(n, j)] = ubx[xi(n, j)] = v
        w_rows = [xi(k, 5) for k in range(1, n)]
        lbx[w_rows], ubx[w_rows] = -lim.max_angular_speed, lim.max_angular_speed
        u0 = 1 + 6 * (n + 1)
        a_rows = [u0 + 3 * k + 2 for k in range(n)]
        lbx[a_rows], ubx[a_rows] = -lim.angular_accel, lim.angular_accel
        lbg, ubg = self._lbg.copy(), self._ubg.copy()
        band = job.line_tolerance
        lo, hi = (-band, band) if isinstance(band, (int, float)) else band
        if job.funnel is not None:
            # node k at about k T / n of the guess's T: the band's sides beyond the
            # tolerance close in at the funnel's speed
            tol, speed = job.funnel
            t_k = np.arange(1, n + 1) * (max(job.guess.duration, 0.05) / n)
            lo = np.minimum(min(lo, -tol) + speed * t_k, -tol)
            hi = np.maximum(max(hi, tol) - speed * t_k, tol)
        lbg[self._line_rows], ubg[self._line_rows] = lo, hi
        ubg[self._along_rows] = job.overshoot
        res = self._solver(x0=_guess_vector(job.guess, n), lbx=lbx, ubx=ubx, lbg=lbg,
                           ubg=ubg, p=list(job.line))
        if not self._solver.stats()['success']:
            return None
        z = np.array(res['x']).ravel()
        if not np.all(np.isfinite(z)):
            return None
        T = float(z[0])
        X = z[1:u0].reshape(n + 1, 6).T
        U = z[u0:].reshape(n, 3).T
        return _sampled(job.t0, T, X, U, step)


def _guess_vector(plan: MotionPlan, n: int):
    """The program's variables from a plan (resampled on N intervals)."""
    import numpy as np
    T = max(plan.duration, 0.05)
    ts = np.linspace(0.0, T, n + 1)
    pt = np.asarray(plan.times)
    X = np.vstack([np.interp(ts, pt, np.asarray(c)) for c in
                   (plan.x, plan.y, plan.theta, plan.vx, plan.vy, plan.w)])
    U = np.diff(X[3:6], axis=1) / (T / n)
    return np.concatenate([[T], X.T.ravel(), U.T.ravel()])


def _sampled(t0: float, T: float, X, U, step: float = STEP) -> MotionPlan:
    """The solution at every ``step`` and at its end: velocities linear, positions
    quadratic within each interval (exact)."""
    import numpy as np
    n = U.shape[1]
    h = T / n
    tau = np.append(np.arange(0.0, T - 1e-9, step), T)
    k = np.minimum((tau / h).astype(int), n - 1)
    d = tau - k * h
    cols = []
    for j in range(3):                                   # x, y, theta
        cols.append(X[j, k] + X[3 + j, k] * d + 0.5 * U[j, k] * d * d)
    for j in range(3):                                   # vx, vy, w
        cols.append(X[3 + j, k] + U[j, k] * d)
    x, y, th, vx, vy, w = (tuple(float(v) for v in c) for c in cols)
    return MotionPlan(t0, tuple(float(v) for v in tau), vx, vy, w, th, x, y)


#: m/s^2: the braking by which PlanRefiner bounds where a state can stop across the line
#: (below a_max and the tractions a floor is learned at; along it: its ``brake``)
BRAKE = 2.0


#: the share of the plans' acceleration limit by which PlanRefiner takes a state to stop
#: along the goal's line: a little below it, so that the bound leaves a solve room beside
#: a turn or a correction across
STOP_SHARE = 0.9


#: m: a job from further before the goal than this has no overshoot bound: there it never
#: binds, but its rows move the solver to another path of the same time (noise-free
#: 4 m / 45°: 0.5 -> 0.7 cm off the line)
OVERSHOOT_RANGE = 0.5


#: m: the margin PlanRefiner leaves beyond where a state is, or stops, across and along
#: the goal's line (a solve starting on its bound is not at once infeasible)
BOUND_MARGIN = 0.002


def _stops_at(p: float, v: float, brake: float = BRAKE) -> float:
    """m: where a coordinate at ``p`` moving at ``v`` stops, braking at ``brake``."""
    return p + v * abs(v) / (2.0 * brake)


_OPTIMIZERS: dict = {}


def _optimizer(config: OptimizerConfig) -> TrajectoryOptimizer:
    """The optimizer of ``config``, made once per process."""
    opt = _OPTIMIZERS.get(config)
    if opt is None:
        opt = _OPTIMIZERS[config] = TrajectoryOptimizer(config)
    return opt


def solve_job(config: OptimizerConfig, job: Job) -> MotionPlan | None:
    """``job`` with the optimizer of ``config``, built once per process (the agent's
    worker calls this)."""
    return _optimizer(config).solve(job)


#: The move the optimiser's warm-up solves (m, rad): long and turning, as the moves whose
#: solves take longest (its time: `benchmark --stages`).
WARM_UP_MOVE = (5.0, math.pi / 2.0)


def warm_up(config: OptimizerConfig, lead: float = 0.25) -> float:
    """Builds the optimizer of ``config`` and solves WARM_UP_MOVE twice, from rest and
    from its plan's state ``lead`` into the move (as a goal's first job), so the first
    goal does not pay for either; returns the longer solve's wall time (s): what an
    answer may take."""
    import time
    from .motion_plan import plan_motion
    kin = config.kinematics()
    dist, turn = WARM_UP_MOVE
    start, goal = Pose2D(dist, 0.0, 0.0), Pose2D(0.0, 0.0, turn)
    plan = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=config.limits,
                       kinematics=kin, frame=config.frame, vias=(None,))
    opt = _optimizer(config)
    if opt._solver is None:
        opt._build()                   # the build is not part of an answer's time
    line, goal_state = (0.0, 0.0, -1.0, 0.0), (0.0, 0.0, plan.theta[-1])
    jobs = (Job(0.0, (dist, 0.0, 0.0, 0.0, 0.0, 0.0), goal_state, line,
                config.line_tolerance, plan),
            Job(lead, tuple(plan.state(lead)), goal_state, line, config.line_tolerance,
                replace(plan.since(lead), t0=0.0)))
    took = 0.0
    for job in jobs:
        began = time.perf_counter()
        solve_job(config, job)
        took = max(took, time.perf_counter() - began)
    return took


#: s from a request to the optimiser's answer in simulated time (the virtual-time loop, a
#: lockstep agent): about a solve's wall time here.
SIMULATED_SOLVE_TIME = 0.05


class InlineSolver:
    """Solves at once and hands the answer out ``latency`` seconds later (virtual time):
    the worker process, for the virtual-time loop and the tests."""

    def __init__(self, config: OptimizerConfig, latency: float = SIMULATED_SOLVE_TIME):
        self.config, self.latency = config, latency

    def __call__(self, job: Job, now: float) -> 'Pending':
        plan = solve_job(self.config, job)
        return Pending(lambda t: t >= now + self.latency, lambda: plan, lambda: self.latency)


@dataclass
class Pending:
    """A solve under way: ``ready(now)``, then ``result()`` (a MotionPlan or None) and
    ``took()``, s from the request to the answer (not to the cycle that finds it)."""

    ready: Callable[[float], bool]
    result: Callable[[], MotionPlan | None]
    took: Callable[[], float] = lambda: 0.0


class PlanRefiner:
    """When to ask the optimiser and how its plan takes over (see the module doc).

    ``submit(job, now) -> Pending`` runs a solve elsewhere, one at a time. A job is sent
    for each new plan the agent makes (:meth:`planned`), from that plan's state ``lead``
    ahead; for a kept plan the robot has drifted off (:meth:`correct`), from its state
    ``lead`` ahead shifted by the drift; and once more, ``2 lead`` ahead, for an answer
    that came too late. None is sent for a plan that ends within ``min_duration`` after
    the job's start. At each cycle, :meth:`refined` takes a finished answer if its start
    is still ahead (``MIN_AHEAD``) and the plan is still the one it refines, and returns
    that plan spliced with it."""

    #: s: an answer must start at least this long after the cycle's t (the message's hop
    #: to HWcomm and HWcomm's next cycle come first)
    MIN_AHEAD = 0.02
    #: m/s: a plan from off the line (the band as far off as the robot is) comes back to
    #: within ``line_tolerance`` of it at this speed across (Job.funnel; the agent's
    #: ``plan_return_speed``); 0, the default: the band holds as it is. A plan that may
    #: use the whole band can ride its far side, but on a slippery floor with a lag the
    #: funnel at 4 cm/s costs the optimum time (docs/robustness.md)
    RETURN_SPEED = 0.0
    #: s after a taken answer starts until the deviation is judged against it (the
    #: executed commands the deviation is judged on lag by a hop and a cycle)
    SETTLE = 0.05
    #: How many times the longest answer yet a job starts ahead where that is more than
    #: ``lead`` (a busy machine's solve times vary by about as much)
    AHEAD_MARGIN = 2.0

    def __init__(self, submit: Callable[[Job, float], Pending], lead: float = 0.25,
                 line_tolerance: float = 0.003, min_duration: float = 0.3,
                 max_failures: int = 3, slowest: Callable[[], float] = lambda: 0.0,
                 cycle: float = 0.04, overshoot_tolerance: float = 0.003,
                 plan_accel: float | None = None, return_speed: float = RETURN_SPEED):
        self.submit, self.lead = submit, lead
        self.return_speed = return_speed    # m/s (0: the band holds as it is)
        #: s between the agent's cycles: an answer is found up to one cycle after it came
        self.cycle = cycle
        #: s: the longest an answer has taken, at least ``slowest()`` (the warm-up's
        #: solve; 0 where answers come at a fixed simulated time)
        self._slowest = slowest
        self.answer_time = 0.0
        self.last_answer_time = 0.0   # s, the latest answer's (diagnostics)
        self._goal: Pose2D | None = None
        self._settles = -math.inf     # a correction taken is in effect from then
        self.line_tolerance, self.min_duration = line_tolerance, min_duration
        self.overshoot_tolerance = overshoot_tolerance   # m past the goal along its line
        #: m/s^2 by which a state is taken to stop along the line: STOP_SHARE of the
        #: plans' acceleration limit (``plan_accel``), else BRAKE
        self.brake = BRAKE if plan_accel is None else STOP_SHARE * plan_accel
        self.max_failures = max_failures
        self._pending: tuple[Pending, Job] | None = None
        self._tag = 0
        self._line: tuple[float, float, float, float] | None = None
        self._failures = 0
        # counts, for diagnostics
        self.taken = self.late = self.failed = self.sent = 0

    def warm_up_time(self) -> float:
        """s: the warm-up's solve (0 where answers come at a fixed simulated time)."""
        return self._slowest()

    def in_time(self) -> bool:
        """Whether answers come in time to be taken (MIN_AHEAD before ``lead``). If not
        (a slow or busy computer, a long move), the agent's own plans must stand alone:
        they search the cruise headings too, as without the optimiser."""
        return self._needed(1.0) <= self.lead

    def ahead(self) -> float:
        """s from a job's request to its start: ``lead``, or AHEAD_MARGIN times the
        longest answer yet where answers take longer (so that they come in time)."""
        return max(self.lead, self._needed(self.AHEAD_MARGIN))

    def _needed(self, margin: float) -> float:
        """s a job must start ahead of its request for an answer ``margin`` times the
        longest yet: its answer, the cycle that finds it, and MIN_AHEAD."""
        return margin * max(self.answer_time, self._slowest()) + self.cycle + self.MIN_AHEAD

    def new_goal(self, start: Pose2D, goal: Pose2D) -> None:
        """A new goal from ``start``: its straight line, and no answer of the old goal."""
        ex, ey = goal.x - start.x, goal.y - start.y
        d = math.hypot(ex, ey)
        self._line = (goal.x, goal.y, ex / d, ey / d) if d > 1e-6 else None
        self._pending, self._failures = None, 0
        self._tag += 1

    def reset(self) -> None:
        self._pending, self._line, self._goal = None, None, None
        self._tag += 1

    def planned(self, plan: MotionPlan, goal: Pose2D, now: float) -> None:
        """The agent made a new plan (heuristic, from t = plan.t0): refine it."""
        self._tag += 1
        self._goal = goal
        self._pending = None
        self._submit(plan, plan.t0 + self.ahead(), now)

    def correct(self, plan: MotionPlan, deviation: tuple[float, float, float], t: float,
                now: float) -> bool:
        """The robot is ``deviation`` (dx, dy, dtheta) off ``plan`` at ``t``: ask for the
        plan from its state at t + lead shifted by it. True if a correction is under way
        (one at a time), False if none can be (give up the plan)."""
        if self._pending is not None or t < self._settles:
            return True       # under way, or taken and not yet in effect (the plan
            #                   before its start is the old one: still off by as much)
        here = plan.state(t)
        if here is None:
            return False
        # the robot's state: the plan moved as the robot is off it (its velocity turned
        # with its heading: MotionPlan.moved), so the answer starts from the velocity
        # the robot has and HWcomm's command goes on without a step where it takes over
        return self._submit(plan.moved(*deviation, about=here[:2]), t + self.ahead(), now)

    def _submit(self, plan: MotionPlan, t_s: float, now: float) -> bool:
        """A job for ``plan`` from its state at ``t_s`` (rounded to its grid); False if
        none is sent."""
        if self._failures >= self.max_failures or self._goal is None:
            return False
        t_s = plan.t0 + round((t_s - plan.t0) / STEP) * STEP
        if plan.end - t_s < self.min_duration:
            return False
        if plan.state(t_s) is None:
            return False
        guess = replace(plan.since(t_s), t0=0.0)
        s = guess.state(0.0)
        goal = self._goal
        # the goal's heading, unwrapped as the plan turns to it
        gth = plan.theta[-1] + wrap_angle(goal.theta - plan.theta[-1])
        line, tol, past = self._line_for(s)
        job = Job(t_s, s, (goal.x, goal.y, gth), line, tol, guess, self._tag, past,
                  (self.line_tolerance, self.return_speed) if self.return_speed > 0.0 else None)
        self._pending = (self.submit(job, now), job)
        self.sent += 1
        return True

    def _line_for(self, s) -> tuple[tuple[float, float, float, float], tuple[float, float],
                                    float]:
        """The goal's line, the band off it (least, most; m, right of the line positive)
        and how far past the goal along it (m) the state ``s`` can keep: within
        ``line_tolerance`` across and ``overshoot_tolerance`` along, and as far as ``s``
        is, or stops braking at BRAKE across and ``brake`` along, with BOUND_MARGIN. A
        plan off the line may use that side of it, not the other. Along, only within
        OVERSHOOT_RANGE of the goal (else inf)."""
        if self._line is None:
            return (s[0], s[1], 1.0, 0.0), (-1e3, 1e3), math.inf
        gx, gy, ux, uy = self._line
        cross = (s[0] - gx) * uy - (s[1] - gy) * ux
        stop = _stops_at(cross, s[3] * uy - s[4] * ux)
        along = (s[0] - gx) * ux + (s[1] - gy) * uy       # past the goal: > 0
        tol = self.line_tolerance
        m = BOUND_MARGIN
        past = math.inf if along < -OVERSHOOT_RANGE else max(
            self.overshoot_tolerance, along + m,
            _stops_at(along, s[3] * ux + s[4] * uy, self.brake) + m)
        return self._line, (min(-tol, cross - m, stop - m), max(tol, cross + m, stop + m)), past

    def refined(self, plan: MotionPlan, t: float, now: float) -> MotionPlan | None:
        """The plan to follow from ``t`` on: ``plan`` spliced with a finished answer (the
        new plan to keep), or None if there is none (yet)."""
        if self._pending is None:
            return None
        pending, job = self._pending
        if not pending.ready(now):
            return None
        self._pending = None
        self.last_answer_time = pending.took()
        self.answer_time = max(self.answer_time, self.last_answer_time)
        result = pending.result()
        if job.tag != self._tag:
            return None
        if result is None:
            self.failed += 1
            self._failures += 1
            return None
        if job.t0 - t < self.MIN_AHEAD:
            self.late += 1        # once more, further ahead (the plan is still kept)
            self._submit(plan, t + max(2.0 * self.lead, self.ahead()), now)
            return None
        self.taken += 1
        self._settles = job.t0 + self.SETTLE
        return plan.spliced(result)
