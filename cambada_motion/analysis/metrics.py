"""Run metrics: time to goal, distance from the straight line, overshoot, final error,
predictor error. Plain numpy on arrays. What a run's time is compared to, the true time
optimum of its move, is :mod:`cambada_motion.analysis.optimum`'s.

The rest-to-rest bang-bang time of a move of length d under a speed limit v and an
acceleration limit a (bang-bang, or bang-coast-bang once v is reached), the closed form
the optimum is checked against:

    T(d; v, a) = 2 sqrt(d / a)          if d <= v^2 / a
               = d / v + v / a          otherwise
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.geometry import wrap_angle
from .bagio import RunData

TOL_XY = 0.02
TOL_YAW = math.radians(2.0)


@dataclass(frozen=True)
class Limits:
    v_max: float       # m/s
    a_max: float       # m/s^2
    w_max: float       # rad/s
    alpha_max: float   # rad/s^2
    delay: float       # s
    wheel_speed_limit: float = math.inf   # rad/s, saturation value C of the setpoints


def wrap(a):
    """:func:`~cambada_motion.core.geometry.wrap_angle` of an array-like."""
    return wrap_angle(np.asarray(a))


def bang_bang_time(d: float, v_max: float, a_max: float) -> float:
    d = abs(d)
    if d == 0.0:
        return 0.0
    if d <= v_max * v_max / a_max:
        return 2.0 * math.sqrt(d / a_max)
    return d / v_max + v_max / a_max


def line_deviation(x, y, start: tuple, goal: tuple) -> np.ndarray:
    """Distance of each (x, y) from the straight line through start and goal."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    n = math.hypot(dx, dy)
    if n < 1e-12:
        return np.hypot(x - goal[0], y - goal[1])
    return np.abs((x - start[0]) * dy - (y - start[1]) * dx) / n


def overshoot(x, y, start: tuple, goal: tuple) -> float:
    """How far the robot went past the goal along the start->goal direction (m, >= 0)."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    n = math.hypot(dx, dy)
    if n < 1e-12 or len(x) == 0:
        return 0.0
    past = ((np.asarray(x) - goal[0]) * dx + (np.asarray(y) - goal[1]) * dy) / n
    return float(max(0.0, past.max()))


def in_tolerance(x, y, yaw, goal: tuple, check_yaw: bool = True) -> np.ndarray:
    ok = np.hypot(np.asarray(x) - goal[0], np.asarray(y) - goal[1]) < TOL_XY
    if check_yaw:
        ok &= np.abs(wrap(np.asarray(yaw) - goal[2])) < TOL_YAW
    return ok


def time_to_goal(t, x, y, yaw, goal: tuple, t0: float, check_yaw: bool = True) -> float | None:
    """From t0 to the first sample after which every sample is within tolerance.

    None if the last sample is outside (never arrived, or left again)."""
    ok = in_tolerance(x, y, yaw, goal, check_yaw)
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    i = bad[-1] + 1 if len(bad) else 0
    return float(t[i] - t0)


def prediction_errors(pred_t, pred_x, pred_y, truth_t, truth_x, truth_y) -> np.ndarray:
    """|predicted - true| at each prediction's stamp (the time the command took effect)."""
    pred_t = np.asarray(pred_t)
    inside = (pred_t >= truth_t[0]) & (pred_t <= truth_t[-1])
    tx = np.interp(pred_t[inside], truth_t, truth_x)
    ty = np.interp(pred_t[inside], truth_t, truth_y)
    return np.hypot(np.asarray(pred_x)[inside] - tx, np.asarray(pred_y)[inside] - ty)


def run_metrics(run: RunData, lim: Limits, check_yaw: bool = True, optimum=None) -> dict:
    """The metrics of the last goal of a run (see the module doc). ``optimum``: a function
    (start, goal) -> {'optimum_s': ..., 'line_optimum_s': ...} whose figures are added."""
    if not run.goals:
        raise ValueError('no goal_pose in the bag')
    t0, gx, gy, gyaw = run.goals[-1]
    goal = (gx, gy, gyaw)
    tr = run.truth
    if len(tr) == 0:
        raise ValueError('no ground_truth or odom in the bag')
    sel = tr.t >= t0
    t, x, y, yaw = tr.t[sel], tr['x'][sel], tr['y'][sel], tr['yaw'][sel]
    i0 = max(0, int(np.searchsorted(tr.t, t0)) - 1)
    start = (float(tr['x'][i0]), float(tr['y'][i0]), float(tr['yaw'][i0]))
    ttg = time_to_goal(t, x, y, yaw, goal, t0, check_yaw)
    window = t <= (t0 + ttg if ttg is not None else t[-1])
    dev = line_deviation(x[window], y[window], start, goal)
    pr = run.predicted
    psel = (pr.t >= t0 + 0.2) & (pr.t <= (t0 + ttg if ttg is not None else t[-1]))
    perr = prediction_errors(pr.t[psel], pr['x'][psel], pr['y'][psel], tr.t, tr['x'], tr['y']) \
        if psel.any() else np.zeros(0)
    sp = run.setpoints
    ssel = (sp.t >= t0) & (sp.t <= (t0 + ttg if ttg is not None else t[-1]))
    peak = np.max(np.abs(np.vstack([sp['w0'][ssel], sp['w1'][ssel], sp['w2'][ssel]])), axis=0) \
        if ssel.any() else np.zeros(0)
    return {
        'time_to_goal_s': ttg,
        'max_line_deviation_m': float(dev.max()) if len(dev) else 0.0,
        'rms_line_deviation_m': float(np.sqrt(np.mean(dev ** 2))) if len(dev) else 0.0,
        'overshoot_m': overshoot(x, y, start, goal),
        'final_error_m': float(math.hypot(x[-1] - gx, y[-1] - gy)),
        'final_error_rad': float(abs(wrap(yaw[-1] - gyaw))),
        'prediction_error_m': float(perr.mean()) if len(perr) else None,
        'prediction_error_max_m': float(perr.max()) if len(perr) else None,
        # share of the move's cycles with a wheel at the saturation value C
        'saturated_fraction': float(np.mean(peak >= lim.wheel_speed_limit * (1 - 1e-6)))
        if len(peak) else 0.0,
        'start': start,
        'goal': goal,
        **(optimum(start, goal) if optimum is not None else {}),
    }
