"""The time-optimal planner: from the predicted pose and velocity to rest at the goal.

Beyond the paper. The agent sends the whole **plan** (the velocity over the floor and the
heading as functions of time) and HWcomm evaluates it at its own cycle
(:meth:`MotionPlan.sample`, :mod:`cambada_motion.core.plan`): a late agent cycle changes
nothing, because the plan already says when to brake. The agent checks on every camera
frame that the robot follows the plan (the closed loop) and plans anew when it does not
(:mod:`cambada_motion.core.agent_cycle`); an optimiser refines each new plan while the
robot drives it (:mod:`cambada_motion.core.optimal_plan`).

**The plan** (:class:`MotionPlan`): samples at instants after ``t0``, the instant (wheel
time: setpoints on the bus at t move the wheels from t + d_a) its first sample is in
effect; velocities in odom (m/s, rad/s), heading in odom. Between samples the velocity is
linear (the acceleration is piecewise constant, as the limiter's), and after the last
sample the plan commands rest.

**The planner** (:func:`plan_motion`): from the predicted pose and velocity to rest at the
goal, in the least time the constraints allow, at the limits themselves (no margins):

1. *Translation* along the straight line to the goal: the 1-D bang-bang profile
   (:func:`cambada_motion.core.trajectory.profile`) at a_max, speed-capped at V; a
   velocity across the line (a moving start) is braked and the robot brought back onto
   the line meanwhile, the two sharing the disc |a| <= a_max (the least share across
   that ends with the profile), so the limiter takes none of the line's braking.
2. *The wheels*: with the heading theta(t) the body velocity is known, so each wheel's
   translational part A_i(t) is, and |A_i + B_i w| <= C bounds the angular velocity at
   every instant to [w_lo(t), w_hi(t)] (:func:`rotation_bounds`) — the direction-dependent
   wheel limit: in a direction where one wheel is idle the base translates at up to
   C r / cos 30 deg and rotates with what the other two wheels have left.
3. *Rotation*: the fastest profile from the present angular velocity to rest after the
   heading error, inside those bounds and |alpha| <= max_angular_accel: the bound made
   reachable backwards and forwards at alpha (running minima), then braking at alpha to
   land exactly (a bisection on the end time). So the robot turns fast where translation
   is slow (the start and the end) and slowly while it cruises.
4. *V*: the largest cap with which the rotation still finishes no later than the
   translation (a bisection: the rotation's time rises with V, the translation's falls),
   and at which translation alone is feasible in every body direction it passes through.
   The heading profile used in 2 is the previous pass's (two passes).

Arrays are numpy over the plan's grid (a few hundred samples): one plan costs about a
millisecond (``benchmark``'s core stages).
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import Pose2D, wrap_angle
from .kinematics import OmniKinematics
from .plan import MotionPlan, PlanLimits
from .trajectory import profile


def _profile_velocity(phases, v0: float, tau: np.ndarray) -> np.ndarray:
    """The 1-D profile's velocity at the instants ``tau`` (0 after its end)."""
    v = np.zeros_like(tau)
    start, v_start = 0.0, v0
    for d, a in phases:
        sel = (tau >= start) & (tau <= start + d)
        v[sel] = v_start + a * (tau[sel] - start)
        start += d
        v_start += a * d
    return v


def rotation_bounds(kin: OmniKinematics, theta: np.ndarray, vxw: np.ndarray,
                    vyw: np.ndarray, max_wheel_speed: float,
                    max_angular_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """[w_lo, w_hi] at each instant: the angular velocities with which every wheel stays
    within C while the base moves at (vxw, vyw) over the floor with heading theta. Where
    w_lo > w_hi the translation alone saturates a wheel."""
    c, s = np.cos(theta), np.sin(theta)
    bx, by = c * vxw + s * vyw, -s * vxw + c * vyw
    lo = np.full_like(theta, -max_angular_speed)
    hi = np.full_like(theta, max_angular_speed)
    for row in kin._m:             # wheel i = row . (vx, vy, w)
        a = row[0] * bx + row[1] * by
        b = row[2]
        if abs(b) < 1e-12:
            continue
        w1, w2 = (-max_wheel_speed - a) / b, (max_wheel_speed - a) / b
        lo = np.maximum(lo, np.minimum(w1, w2))
        hi = np.minimum(hi, np.maximum(w1, w2))
    return lo, hi


def rotation_profile(angle: float, w0: float, cap: np.ndarray, alpha: float,
                     step: float) -> tuple[np.ndarray, float]:
    """The fastest rotation through ``angle`` >= 0 rad from angular velocity ``w0`` to
    rest, with 0 <= w(t) <= cap(t) on the grid k*step and |dw/dt| <= alpha. Returns (w at
    each grid instant, the end time); end time inf when the grid is too short.

    The bound is made reachable backwards (it may not fall faster than alpha lets w fall)
    and forwards from w0 (running minima); the rotation follows it and then brakes at
    alpha from the first instant j at which braking would cover the rest of the angle:
    S_j + w_j^2 / (2 alpha) >= angle, S_j the angle turned before j.

    A robot turning away (w0 < 0) first brakes that rotation at alpha, and the profile
    from rest then turns the angle it has added too: w stays continuous, so the angular
    limiter behind the plan is never left behind it."""
    if w0 < 0.0:
        k = min(int(math.ceil(-w0 / (alpha * step) - 1e-9)), len(cap) - 1)
        ramp = np.minimum(w0 + alpha * np.arange(k) * step, 0.0)    # braking, then 0 at k
        away = float(np.sum(np.append(ramp, 0.0)[1:] + ramp) * 0.5) * step   # <= 0
        rest, end = rotation_profile(angle - away, 0.0, cap[k:], alpha, step)
        return np.concatenate((ramp, rest)), k * step + end
    tau = np.arange(len(cap)) * step
    cap = np.maximum(cap, 0.0)
    back = np.minimum.accumulate((cap + alpha * tau)[::-1])[::-1] - alpha * tau
    fwd = np.minimum.accumulate(back - alpha * tau) + alpha * tau
    fwd = np.maximum(np.minimum(fwd, max(w0, 0.0) + alpha * tau), 0.0)
    if angle <= 0.0:
        brake = max(w0, 0.0) / alpha
        return np.maximum(max(w0, 0.0) - alpha * tau, 0.0), brake
    turned = np.concatenate(([0.0], np.cumsum(fwd[:-1]) * step))     # S_j
    reach = turned + fwd * fwd / (2.0 * alpha)
    j = int(np.searchsorted(np.maximum.accumulate(reach), angle))
    if j >= len(cap):
        return fwd, math.inf
    w_b = math.sqrt(max(2.0 * alpha * (angle - turned[j]), 0.0))
    w = fwd.copy()
    w[j:] = np.maximum(w_b - alpha * (tau[j:] - tau[j]), 0.0)
    w = np.minimum(w, fwd)
    got = float(np.sum((w[1:] + w[:-1]) * 0.5) * step)
    if got > 0.0:
        w = w * (angle / got)      # land exactly (the discretisation's last sliver)
    return w, float(tau[j] + w_b / alpha)


#: s the rotation may end after the translation (a replan then does not slow down for a
#: rotation that fits to within a cycle or two).
ROTATION_SLACK = 0.03
#: The translation's share of a_max tried with the body-frame limiter (see plan_motion).
BODY_ACCEL_FRACTIONS = (1.0, 0.85, 0.7)
#: The most of a_max (as sin of the acceleration's angle to the line) that braking a
#: velocity across the line takes from the profile along it.
CROSS_SHARE_MAX = 0.6
#: m: how far braking a velocity across the line may take the robot off it (within
#: CROSS_SHARE_MAX)
CROSS_EXCURSION = 0.008


def cross_return_time(p0: float, a_cross: float) -> float:
    """s to brake a velocity p0 across the line at a_cross and come back onto the line.

    Braking takes p0 / a_cross and leaves the robot p0^2 / 2 a_cross off the line; from
    rest, back over that distance (accelerate half way, brake half way) takes
    sqrt(2) p0 / a_cross: (1 + sqrt 2) p0 / a_cross in all.
    """
    return (1.0 + math.sqrt(2.0)) * p0 / a_cross


#: The share of C a start velocity beyond the wheels is scaled into (see within_wheels).
START_WITHIN = 0.999


def within_wheels(theta: float, velocity: tuple[float, float, float],
                  kinematics: OmniKinematics, max_wheel_speed: float
                  ) -> tuple[float, float, float]:
    """``velocity`` (vx, vy in odom, w) at heading ``theta``, scaled so that no wheel is
    above START_WITHIN of C, with its rotation and, the translation alone, without it (a
    plan may stop the rotation at once). A robot cruising at the wheels' limit moves at C
    or a hair above it (HWcomm's saturation scaling, float sums); planned from there,
    every speed cap would start beyond the wheels and the plan take its slowest."""
    vx, vy, w = velocity
    c, s = math.cos(theta), math.sin(theta)
    limit = START_WITHIN * max_wheel_speed

    def scale(w_: float) -> float:
        top = max(abs(v) for v in kinematics.inverse(c * vx + s * vy, -s * vx + c * vy, w_))
        return min(1.0, limit / max(top, 1e-12))
    k = scale(w)
    vx, vy, w = vx * k, vy * k, w * k
    k_t = scale(0.0)
    return (vx * k_t, vy * k_t, w) if k * k_t < 1.0 else velocity


def plan_motion(pose: Pose2D, velocity: tuple[float, float, float], goal: Pose2D, *,
                t0: float, limits: PlanLimits, kinematics: OmniKinematics,
                frame: str = 'world', accel_fractions: tuple[float, ...] | None = None,
                vias: tuple | None = None, tolerance_xy: float = 0.02,
                tolerance_yaw: float = 0.035, step: float = 0.01, passes: int = 2,
                iterations: int = 10) -> MotionPlan:
    """The plan from ``pose`` moving at ``velocity`` (vx, vy in odom, w) at ``t0`` to rest
    at ``goal`` (see the module doc).

    ``frame``: where HWcomm's limiter holds a_max. ``'world'``: over the floor. ``'body'``
    (the paper's): on the base_link velocity, whose change also holds the turn of the
    velocity, w x v; so a rotation at speed v leaves sqrt(a_max^2 - a^2) / v for w. Then
    the translation speeds up and slows down at a fraction of a_max, the fastest of
    ``accel_fractions`` (default :data:`BODY_ACCEL_FRACTIONS`; the plan says which).

    ``vias``: cruise headings to try besides the direct turn (None = :func:`via_headings`;
    None in the tuple = the direct turn); the plan that is within the goal's tolerance
    (``tolerance_xy``, ``tolerance_yaw``, as the agent's) soonest wins and says which."""
    if frame not in ('world', 'body'):
        raise ValueError(f"frame must be 'world' or 'body', not {frame!r}")
    if accel_fractions is None:
        accel_fractions = BODY_ACCEL_FRACTIONS if frame == 'body' else (1.0,)
    if vias is None:
        vias = (None,) + via_headings(pose, goal, kinematics)
    velocity = within_wheels(pose.theta, velocity, kinematics, limits.max_wheel_speed)
    plans = []
    for k in accel_fractions:
        for via in vias:
            p = _plan_motion(pose, velocity, goal, t0, limits, kinematics, frame, k, step,
                             passes, iterations, via)
            if via is None or p.via is not None:      # a cruise heading that worked
                plans.append(p)
        if not plans:
            plans.append(_plan_motion(pose, velocity, goal, t0, limits, kinematics, frame,
                                      k, step, passes, iterations, None))
    return min(plans, key=lambda p: arrival(p, goal, tolerance_xy, tolerance_yaw))


def arrival(plan: MotionPlan, goal: Pose2D, tolerance_xy: float, tolerance_yaw: float) -> float:
    """When the plan is within the goal's tolerance for good (s after t0)."""
    x, y, th = (np.asarray(v) for v in (plan.x, plan.y, plan.theta))
    if len(x) == 0:
        return plan.duration
    e = np.abs(np.angle(np.exp(1j * (th - goal.theta))))
    ok = (np.hypot(x - goal.x, y - goal.y) < tolerance_xy) & (e < tolerance_yaw)
    bad = np.flatnonzero(~ok)
    k = bad[-1] + 1 if len(bad) else 0
    return plan.times[k] if k < len(plan.times) else math.inf


#: A cruise heading is tried only for moves at least this long (m), and only with at
#: most this detour (rad) beyond the turn itself.
VIA_MIN_DISTANCE = 0.5
VIA_MAX_DETOUR = math.pi / 3
#: At most this many cruise headings are tried (the least turning first).
VIA_CANDIDATES = 2


def via_headings(pose: Pose2D, goal: Pose2D, kinematics: OmniKinematics) -> tuple:
    """Cruise headings worth trying: those at which the straight line to the goal is a
    direction where one wheel is idle (the base's fastest, C r / cos 30 deg), reachable
    with little detour. The plan then turns to it while it speeds up, cruises at it and
    turns to the goal's heading while it slows down."""
    ex, ey = goal.x - pose.x, goal.y - pose.y
    if math.hypot(ex, ey) < VIA_MIN_DISTANCE:
        return ()
    travel = math.atan2(ey, ex)
    dth = wrap_angle(goal.theta - pose.theta)
    out = []
    for row in kinematics._m:       # wheel i idle: -sin(phi) vx + cos(phi) vy = 0
        idle = math.atan2(-row[0], row[1])
        for psi in (idle, idle + math.pi):
            a1 = wrap_angle(travel - psi - pose.theta)       # to the cruise heading
            a2 = dth - a1                                     # then to the goal's
            total = abs(a1) + abs(a2)
            if abs(a1) > 1e-3 and total <= abs(dth) + VIA_MAX_DETOUR + 1e-9:
                out.append((total, wrap_angle(pose.theta + a1)))
    return tuple(h for _, h in sorted(out)[:VIA_CANDIDATES])


def _plan_motion(pose, velocity, goal, t0, limits, kinematics, frame, fraction, step,
                 passes, iterations, via=None) -> MotionPlan:
    a_max, alpha = limits.linear_accel, limits.angular_accel
    ex, ey = goal.x - pose.x, goal.y - pose.y
    d = math.hypot(ex, ey)
    ux, uy = (ex / d, ey / d) if d > 1e-9 else (1.0, 0.0)
    v_par = velocity[0] * ux + velocity[1] * uy
    px, py = velocity[0] - v_par * ux, velocity[1] - v_par * uy
    p0 = math.hypot(px, py)
    a_all = fraction * a_max

    def trans_time(v_cap: float, a: float) -> float:
        return sum(t for t, _ in profile(d, v_par, v_cap, a)) if d > 1e-9 else \
            abs(v_par) / a

    # One disc |a| <= a_all for both directions: across the line the velocity p0 is braked
    # and the robot brought back onto the line at a_cross = share a_all
    # (cross_return_time); along it the profile has a = sqrt(1 - share^2) a_all. The
    # share: the least with which the way back ends with the profile (three fixed-point
    # steps) and the robot leaves the line by at most CROSS_EXCURSION (p0^2 / 2 a_cross);
    # at most CROSS_SHARE_MAX.
    share, cross_time = 0.0, 0.0
    if p0 > 1e-9:
        near = p0 * p0 / (2.0 * a_all * CROSS_EXCURSION)
        for _ in range(3):
            t_line = trans_time(limits.max_speed, math.sqrt(1.0 - share * share) * a_all)
            share = min(max(cross_return_time(p0, a_all) / max(t_line, 1e-6), near),
                        CROSS_SHARE_MAX)
        cross_time = cross_return_time(p0, share * a_all)
    a = math.sqrt(1.0 - share * share) * a_all
    dth = wrap_angle(goal.theta - pose.theta)
    sign = 1.0 if dth > 0.0 or (dth == 0.0 and velocity[2] >= 0.0) else -1.0
    angle, w0 = abs(dth), sign * velocity[2]

    # A grid long enough for the rotation alone, or for the translation slowed to let
    # the rotation finish with it: up to twice the longer of the two on their own.
    rot_alone = angle / max(limits.max_angular_speed, 1e-6) \
        + 2.0 * limits.max_angular_speed / alpha
    t_fast = trans_time(limits.max_speed, a)
    horizon = 2.0 * max(t_fast, rot_alone, cross_time) + 0.1
    v_min = limits.max_speed
    while v_min > 0.02 * limits.max_speed and trans_time(0.5 * v_min, a) < horizon - 0.1:
        v_min *= 0.5
    n = int(math.ceil(horizon / step)) + 2
    tau = np.arange(n) * step
    # the velocity across the line, as a multiple of (px, py): braked, then back onto it
    perp = _profile_velocity(profile(0.0, p0, limits.max_speed, share * a_all), p0, tau) \
        / p0 if p0 > 1e-9 else np.zeros(n)

    def translation(v_cap: float):
        if d > 1e-9:
            v = _profile_velocity(profile(d, v_par, v_cap, a), v_par, tau)
        else:
            v = np.where(tau <= abs(v_par) / a, v_par - math.copysign(a, v_par) * tau, 0.0)
        return v * ux + perp * px, v * uy + perp * py

    def heading_of(w: np.ndarray) -> np.ndarray:
        return pose.theta + sign * np.concatenate(([0.0], np.cumsum((w[1:] + w[:-1])
                                                                     * 0.5 * step)))

    def body_cap(vxw: np.ndarray, vyw: np.ndarray) -> np.ndarray | None:
        """With the body-frame limiter, |w| <= sqrt(a_max^2 - a^2) / |v|: what the turn
        of the velocity may take of a_max; None with the world-frame limiter."""
        if frame != 'body':
            return None
        acc = np.hypot(np.gradient(vxw, step), np.gradient(vyw, step))
        return np.sqrt(np.maximum(a_max * a_max - acc * acc, 0.0)) \
            / np.maximum(np.hypot(vxw, vyw), 1e-3)

    def evaluate(v_cap: float, theta: np.ndarray, rounds: int = 4):
        """(vxw, vyw, w, rotation end) with cap v_cap, or None when the wheels cannot
        make it. The wheel bounds depend on the heading, which depends on the rotation:
        starting from ``theta``, each round bounds the rotation by the tightest bound met
        so far along every heading tried (the bounds only shrink, so it settles), until
        the rotation keeps the wheels within C along its own heading."""
        vxw, vyw = translation(v_cap)
        body = body_cap(vxw, vyw)
        cap, w, t_rot = None, None, math.inf      # the rotation of the previous round
        for _ in range(rounds):
            lo, hi = rotation_bounds(kinematics, theta, vxw, vyw, limits.max_wheel_speed,
                                     limits.max_angular_speed)
            if body is not None:
                lo, hi = np.maximum(lo, -body), np.minimum(hi, body)
            c = hi if sign > 0 else -lo
            if np.any(lo > hi + 1e-9) or np.any(c < -1e-9):
                return None           # translation alone saturates a wheel somewhere
            if w is not None and np.all(sign * w >= lo - 1e-6) and np.all(sign * w <= hi + 1e-6):
                return vxw, vyw, w, t_rot      # within the bounds of its own heading
            cap = c if cap is None else np.minimum(cap, c)
            w, t_rot = rotation_profile(angle, w0, cap, alpha, step)
            theta = heading_of(w)
        lo, hi = rotation_bounds(kinematics, theta, vxw, vyw, limits.max_wheel_speed * 1.001,
                                 limits.max_angular_speed * 1.001)
        if body is not None:
            lo, hi = np.maximum(lo, -body * 1.001), np.minimum(hi, body * 1.001)
        if np.all(sign * w >= lo) and np.all(sign * w <= hi):
            return vxw, vyw, w, t_rot
        return None

    a_first = wrap_angle(via - pose.theta) if via is not None else 0.0
    a_then = dth - a_first

    def evaluate_via(v_cap: float, theta: np.ndarray, rounds: int = 4):
        """As ``evaluate``, turning by ``a_first`` as early as the wheels allow (to the
        cruise heading ``via``), then by ``a_then`` as late as they allow (ending with the
        translation)."""
        vxw, vyw = translation(v_cap)
        t_end = trans_time(v_cap, a)
        k_end = min(n - 1, int(math.ceil(t_end / step)))
        body = body_cap(vxw, vyw)
        lo_all, hi_all = None, None
        ws, t_first, t_then = None, 0.0, 0.0       # the turns of the previous round
        for k in range(rounds + 1):
            lo, hi = rotation_bounds(kinematics, theta, vxw, vyw, limits.max_wheel_speed,
                                     limits.max_angular_speed)
            if body is not None:
                lo, hi = np.maximum(lo, -body), np.minimum(hi, body)
            if np.any(lo > hi + 1e-9):
                return None
            if ws is not None and np.all(ws >= lo - 1e-6) and np.all(ws <= hi + 1e-6):
                return vxw, vyw, sign * ws, t_first + t_then
            if k == rounds:
                return None
            lo_all = lo if lo_all is None else np.maximum(lo_all, lo)
            hi_all = hi if hi_all is None else np.minimum(hi_all, hi)
            s1, s2 = math.copysign(1.0, a_first), math.copysign(1.0, a_then)
            w1, t_first = rotation_profile(abs(a_first), s1 * velocity[2],
                                           hi_all if s1 > 0 else -lo_all, alpha, step)
            cap2 = (hi_all if s2 > 0 else -lo_all)[:k_end + 1][::-1]
            w2r, t_then = rotation_profile(abs(a_then), 0.0, cap2, alpha, step)
            if not (math.isfinite(t_first) and math.isfinite(t_then)) or \
                    t_first + t_then > t_end + step:
                return None           # the turns do not fit in the translation
            w2 = np.zeros(n)
            w2[:k_end + 1] = w2r[::-1]
            ws = s1 * w1 + s2 * w2
            theta = pose.theta + np.concatenate(([0.0], np.cumsum((ws[1:] + ws[:-1])
                                                                  * 0.5 * step)))
        return None

    ev = evaluate_via if via is not None else evaluate

    # First guess of the heading: the rotation that any heading would allow (every
    # wheel's translational part at its largest, |v|), i.e. fast at the ends, slow while
    # cruising — close to the final one, so the rounds of ``evaluate`` are few.
    vxw, vyw = translation(limits.max_speed)
    b = max(abs(row[2]) for row in kinematics._m)
    worst = np.hypot(vxw, vyw) / kinematics.wheel_radius
    cap0 = np.minimum(limits.max_angular_speed, (limits.max_wheel_speed - worst) / b)
    theta = heading_of(rotation_profile(angle, w0, cap0, alpha, step)[0])
    if via is not None:             # at the cruise heading but for a fifth at each end
        ramp = np.clip(tau / (0.2 * max(t_fast, step)), 0.0, 1.0)
        back = np.clip((tau - 0.8 * t_fast) / (0.2 * max(t_fast, step)), 0.0, 1.0)
        theta = pose.theta + a_first * ramp + a_then * back
    best = None
    lo_v, hi_v = v_min, limits.max_speed
    for k in range(passes):
        res = ev(hi_v, theta)
        if res is not None and res[3] <= trans_time(hi_v, a) + ROTATION_SLACK:
            best = (hi_v, res)
        else:
            found = None
            for _ in range(iterations if k == 0 else max(4, iterations // 2)):
                mid = 0.5 * (lo_v + hi_v)
                res = ev(mid, theta)
                if res is not None and res[3] <= trans_time(mid, a) + ROTATION_SLACK:
                    lo_v, found = mid, (mid, res)
                else:
                    hi_v = mid
            if found is None:         # the rotation dominates: the slowest translation
                res = ev(lo_v, theta)
                found = (lo_v, res) if res is not None else None
            best = found or best
        if best is None:              # nothing feasible (a start beyond the wheels)
            break
        theta = heading_of(best[1][2])
        # the next pass searches near this cap, along this heading
        lo_v, hi_v = max(v_min, 0.85 * best[0]), min(limits.max_speed, 1.15 * best[0])
        if best[0] >= limits.max_speed:
            break
    if best is None:
        vxw, vyw = translation(v_min)
        w = np.zeros(n)
        theta = np.full(n, pose.theta)
        end = max(trans_time(v_min, a), cross_time)
    else:
        v_cap, (vxw, vyw, w, t_rot) = best
        end = max(trans_time(v_cap, a), t_rot if math.isfinite(t_rot) else 0.0, cross_time)
    m = min(n, int(math.ceil(end / step)) + 2)
    w = sign * w[:m]
    th = theta[:m]
    x = pose.x + np.concatenate(([0.0], np.cumsum((vxw[1:m] + vxw[:m - 1]) * 0.5 * step)))
    y = pose.y + np.concatenate(([0.0], np.cumsum((vyw[1:m] + vyw[:m - 1]) * 0.5 * step)))
    return MotionPlan(t0, tuple(tau[:m].tolist()), tuple(vxw[:m].tolist()),
                      tuple(vyw[:m].tolist()), tuple(w.tolist()), tuple(th.tolist()),
                      tuple(x.tolist()), tuple(y.tolist()), fraction,
                      via if best is not None else None)


def fastest_speed(kinematics: OmniKinematics, max_wheel_speed: float) -> float:
    """The fastest translation in any body direction (m/s): C r / cos 30 deg for three
    wheels 120 deg apart — the cap the planner may use; the wheel bounds do the rest."""
    best = 0.0
    for k in range(360):
        a = math.radians(k)
        s = max(abs(v) for v in kinematics.inverse(math.cos(a), math.sin(a), 0.0))
        best = max(best, max_wheel_speed / s)
    return best
