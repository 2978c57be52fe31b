"""Time-optimal (bang-bang) motion to a goal pose, replanned every agent cycle.

Beyond the paper: TIGERs Mannheim plan time-optimal bang-bang trajectories instead of
PID. Here, each cycle, from the *predicted* pose and the executed velocity:

1. **One axis** (:func:`profile`): the fastest motion from position 0 at velocity ``v0``
   to rest at ``s`` under |v| <= V — accelerate at A, cruise at V if reached, brake at D
   (a margin below A: the prediction's residual error must not become an overshoot); a
   start that moves away or too fast to stop first brakes. Exact phases,
   so its duration and its velocity at any instant are closed-form.
2. **Translation** runs along the straight line to the goal (velocity across the line,
   from a moving start, is braked away at the same time), **rotation** on the heading.
3. **The wheels couple them**: a wheel turns at (-sin(phi) vx + cos(phi) vy + R w)/r, so
   |v| + R|w| <= C r keeps every wheel below saturation C. The rim speed C r is split
   between translation and rotation so that the slower of the two finishes earliest
   (:func:`split_limits`, a bisection).
4. **Synchronised**: the faster axis gets a lower speed limit so both finish together
   (:func:`stretch`, a bisection on V), which keeps the rotation slow while the robot
   is fast — the direction-priority limiter and saturation downstream then rarely act.
5. **The command** is the plan's velocity ``lookahead`` agent cycles after the instant
   it takes effect: hwcomm's limiter ramps to it at its own limit. With a lookahead of 2
   the robot brakes a little early, and a held command (a late agent cycle: hwcomm keeps
   the last one) is one the plan would reach later anyway, not a cruise past the goal. In
   the last centimetres a proportional cap finishes (``terminal_gain``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

Phase = tuple[float, float]     # (duration s, acceleration)


def profile(s: float, v0: float, v_max: float, a_max: float,
            d_max: float | None = None) -> list[Phase]:
    """Phases of the time-optimal motion from (0, v0) to rest at s: speeding up at
    ``a_max``, slowing down at ``d_max`` (default ``a_max``)."""
    d_max = a_max if d_max is None else d_max
    if a_max <= 0.0 or v_max <= 0.0 or d_max <= 0.0:
        raise ValueError('v_max, a_max and d_max must be positive')
    if s < 0.0:                               # mirror: always plan toward +s
        return [(d, -a) for d, a in profile(-s, -v0, v_max, a_max, d_max)]
    phases: list[Phase] = []
    if v0 < 0.0:                              # moving away: stop first
        phases.append((-v0 / d_max, d_max))
        s += v0 * v0 / (2.0 * d_max)
        v0 = 0.0
    elif v0 * v0 / (2.0 * d_max) > s:         # too fast to stop in time: stop, come back
        phases.append((v0 / d_max, -d_max))
        back = v0 * v0 / (2.0 * d_max) - s
        return phases + profile(-back, 0.0, v_max, a_max, d_max)
    if v0 > v_max:                            # above the limit: slow down to it
        phases.append(((v0 - v_max) / d_max, -d_max))
        s -= (v0 * v0 - v_max * v_max) / (2.0 * d_max)
        v0 = v_max
    # accelerate to vp, brake to 0: (vp^2 - v0^2)/(2a) + vp^2/(2d) = s
    vp2 = (s + v0 * v0 / (2.0 * a_max)) / (1.0 / (2.0 * a_max) + 1.0 / (2.0 * d_max))
    if vp2 <= v_max * v_max:
        vp = math.sqrt(max(vp2, v0 * v0))
        phases += [((vp - v0) / a_max, a_max), (vp / d_max, -d_max)]
    else:
        cruise = s - (v_max * v_max - v0 * v0) / (2.0 * a_max) - v_max * v_max / (2.0 * d_max)
        phases += [((v_max - v0) / a_max, a_max), (max(0.0, cruise) / v_max, 0.0),
                   (v_max / d_max, -d_max)]
    return [(d, a) for d, a in phases if d > 0.0]


def duration(phases: list[Phase]) -> float:
    return sum(d for d, _ in phases)


def velocity_at(phases: list[Phase], v0: float, t: float) -> float:
    """The profile's velocity t seconds after its start (0 after its end)."""
    v = v0
    for d, a in phases:
        if t <= d:
            return v + a * t
        v += a * d
        t -= d
    return 0.0


def time_to(s: float, v0: float, v_max: float, a_max: float,
            d_max: float | None = None) -> float:
    return duration(profile(s, v0, v_max, a_max, d_max))


def stretch(s: float, v0: float, v_max: float, a_max: float, t_target: float,
            iterations: int = 40, d_max: float | None = None) -> float:
    """The speed limit (<= v_max) with which the motion takes ``t_target`` (or as long
    as it can): a bisection, the duration falling as the limit rises."""
    if time_to(s, v0, v_max, a_max, d_max) >= t_target or abs(s) < 1e-9:
        return v_max
    lo, hi = 1e-4, v_max
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if time_to(s, v0, mid, a_max, d_max) > t_target:
            lo = mid
        else:
            hi = mid
    return hi


def split_limits(d: float, v0: float, a: float, dth: float, w0: float, alpha: float,
                 v_max: float, w_max: float, rim_speed: float, robot_radius: float,
                 iterations: int = 30, decel: float | None = None,
                 angular_decel: float | None = None) -> tuple[float, float]:
    """(translation, rotation) speed limits with |v| + R|w| <= rim_speed that make the
    slower of the two motions as short as possible."""
    def limits(k: float) -> tuple[float, float]:
        return (min(v_max, k * rim_speed),
                min(w_max, (1.0 - k) * rim_speed / robot_radius))

    lo, hi = 0.02, 0.98
    for _ in range(iterations):        # T_trans falls with k, T_rot rises: find equality
        mid = 0.5 * (lo + hi)
        vt, wr = limits(mid)
        if time_to(d, v0, vt, a, decel) > time_to(dth, w0, wr, alpha, angular_decel):
            lo = mid
        else:
            hi = mid
    return limits(hi)


@dataclass(frozen=True)
class Plan:
    v_along: float         # commanded speed along the goal direction, m/s
    w: float               # commanded angular velocity, rad/s
    t_trans: float         # remaining time of the translation, s
    t_rot: float           # remaining time of the rotation, s
    v_limit: float         # the synchronised limits used
    w_limit: float


def plan_step(d: float, v_par: float, dth: float, w0: float, *, dt: float, a: float,
              alpha: float, v_max: float, w_max: float, rim_speed: float,
              robot_radius: float, kp_linear: float, kp_angular: float,
              decel: float | None = None, angular_decel: float | None = None,
              terminal_gain: float = 0.0, lookahead: float = 1.0) -> Plan:
    """One cycle's command: ``d`` m to the goal along its direction, ``v_par`` m/s the
    velocity along it; ``dth`` rad of heading error, ``w0`` rad/s the angular velocity.
    ``a``/``alpha`` speed up, ``decel``/``angular_decel`` (default: the same) slow down."""
    vt, wr = split_limits(d, v_par, a, dth, w0, alpha, v_max, w_max, rim_speed, robot_radius,
                          decel=decel, angular_decel=angular_decel)
    t_t = time_to(d, v_par, vt, a, decel)
    t_r = time_to(dth, w0, wr, alpha, angular_decel)
    t = max(t_t, t_r)                   # synchronise: the faster axis takes as long
    vt = stretch(d, v_par, vt, a, t, d_max=decel)
    wr = stretch(dth, w0, wr, alpha, t, d_max=angular_decel)
    ahead = lookahead * dt
    v_cmd = velocity_at(profile(d, v_par, vt, a, decel), v_par, ahead)
    w_cmd = velocity_at(profile(dth, w0, wr, alpha, angular_decel), w0, ahead)
    # The last millimetres: a plan that (nearly) ends within the lookahead commands
    # (nearly) nothing, so a proportional term finishes: never below kp * distance.
    if t_t <= 2.0 * ahead:
        v_cmd = max(v_cmd, min(kp_linear * d, d / dt))
    if t_r <= 2.0 * ahead:
        w_fin = min(kp_angular * abs(dth), abs(dth) / dt)
        w_cmd = math.copysign(max(abs(w_cmd), w_fin), dth) if w_cmd * dth >= 0.0 else w_cmd
    # The last centimetres: no faster than terminal_gain * distance. Riding the braking
    # curve to the very end turns any lag (a late cycle, jitter) into an overshoot; this
    # exponential tail (time constant 1/terminal_gain) costs a few hundredths of a second.
    if terminal_gain > 0.0:
        if v_cmd > 0.0:
            v_cmd = min(v_cmd, terminal_gain * d)
        if w_cmd * dth > 0.0:
            w_cmd = math.copysign(min(abs(w_cmd), terminal_gain * abs(dth)), w_cmd)
    return Plan(v_cmd, w_cmd, t_t, t_r, vt, wr)
