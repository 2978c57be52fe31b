"""Estimate the floor's traction from the agent's own odometry and executed commands
(numpy; no rclpy), as :mod:`.lag_estimation` estimates the motors' lag.

* **Model.** Wheels that ask the base for more acceleration over the floor than the floor
  transmits, A (m/s^2), slip: the base's velocity over the floor follows the velocity the
  wheels make at most at A, the rotation is the wheels' (fake_odometry's
  ``traction_limit``). :func:`slip_response` turns the executed body twists into the
  twists such a base makes, for a whole grid of A at once. Even below A a step of
  hwcomm's velocity staircase takes step / A to catch up: a lag of a few ms the model
  keeps too (:func:`slip_lag`, which the agent's predictor adds to its delay).
* **Prediction error.** As for the delay and the lag: every pose j predicted from the
  sensed pose i about ``horizon`` earlier and the modelled motion between them
  (:class:`.delay_estimation.Pairs`); J(A, d) the mean squared error, the delay d
  searched near the one in use.
* **Minimum.** J over the grid of A (0.1 m/s^2 apart) and of no slip at all, each at its
  best delay (2 ms apart); refined by a parabola. ``contrast``: how much lower J is at
  the estimate than without slip, against the residual. A window that never asked for
  more than A shows no slip and gives none (:mod:`.online_delay`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .delay_estimation import Pairs, command_trajectory

#: m/s^2: the tractions searched
STEP = 0.1


def slip_lag(hold: float, accel: float, traction: float) -> float:
    """s: how late a base on a floor of ``traction`` (m/s^2) makes the velocity of wheels
    that step it by ``accel`` * ``hold`` every ``hold`` s. Each step is made at ``traction``
    in accel * hold / traction, half of it late on average (the mean of
    :func:`slip_response` over a hold): hold / 2 * accel / traction; at most hold / 2,
    where the base no longer catches up."""
    if traction <= 0.0 or accel <= 0.0 or hold <= 0.0:
        return 0.0
    return 0.5 * hold * min(1.0, accel / traction)


def slip_response(t_cmd, twist: np.ndarray, traction) -> np.ndarray:
    """The body twists a base makes of the executed twists ``twist`` (K, 3), each held
    from its stamp to the next, on a floor that transmits at most ``traction`` (m/s^2; one
    value or an array of T, inf = no slip): its velocity over the floor moves toward the
    wheels' at most at that rate, starting on the wheels' (K, 3), or (T, K, 3)."""
    twist = np.asarray(twist, dtype=float)
    t_cmd = np.asarray(t_cmd, dtype=float)
    a = np.atleast_1d(np.asarray(traction, dtype=float))
    a = np.where(np.isinf(a), 1e9, a)          # no slip: any step the wheels make
    h = np.diff(t_cmd, append=t_cmd[-1])
    if len(h) > 1:
        h[-1] = h[-2]                 # the last hold as the one before (it ends the window)
    # the heading at the middle of each hold (the commands' own, from 0)
    th = np.concatenate([[0.0], np.cumsum(twist[:-1, 2] * h[:-1])]) + 0.5 * twist[:, 2] * h
    c, s = np.cos(th), np.sin(th)
    want = np.column_stack([c * twist[:, 0] - s * twist[:, 1],
                            s * twist[:, 0] + c * twist[:, 1]])          # (K, 2) world
    v = np.broadcast_to(want[0], (len(a), 2)).copy()
    out = np.empty((len(a), len(twist), 2))
    for k in range(len(twist)):       # the recursion, all tractions at once
        d = want[k] - v
        n = np.hypot(d[:, 0], d[:, 1])
        lim = a * h[k]
        slips = n > lim
        step = d * np.where(slips, lim / np.maximum(n, 1e-12), 1.0)[:, None]
        # the mean over the hold: halfway up a ramp over all of it, or (it catches up)
        # up a ramp over n / A of it and the wheels' own after that
        frac = np.where(slips, 0.5, 1.0 - 0.5 * n / np.maximum(lim, 1e-12))
        out[:, k] = v + step * frac[:, None]
        v = v + step
    made = np.empty((len(a),) + twist.shape)
    made[:, :, 0] = c * out[:, :, 0] + s * out[:, :, 1]                 # back to the body
    made[:, :, 1] = -s * out[:, :, 0] + c * out[:, :, 1]
    made[:, :, 2] = twist[:, 2]
    return made if np.ndim(traction) else made[0]


@dataclass(frozen=True)
class TractionEstimate:
    traction: float          # m/s^2; inf: the window fits best without slip
    delay_s: float           # the delay fitted with it, s
    residual: float          # RMS prediction error at them, m (heading weighted in)
    contrast: float          # RMS fall of the error from no slip to the estimate, m
    pairs: int
    edge: bool               # the minimum lies on the lowest traction searched


def _costs(t_cmd, twist, tractions, delays, pairs_of) -> np.ndarray:
    """J at every (traction, delay) of the grids: (len(tractions), len(delays))."""
    out = np.empty((len(tractions), len(delays)))
    for n, made in enumerate(slip_response(t_cmd, twist, tractions)):
        prob = pairs_of(command_trajectory(t_cmd, made[:, 0], made[:, 1], made[:, 2]))
        out[n] = prob.costs(delays)
    return out


def estimate_traction(t_cmd, vx, vy, w, t_pose, x, y, yaw, *, delay: float, a_max: float,
                      a_min: float = 1.0, span: float = 0.02, horizon: float = 0.4,
                      yaw_weight: float = 0.25) -> TractionEstimate:
    """The traction in [a_min, a_max) (or none below a_max: inf) and the delay (within
    ``span`` of ``delay``; with ``t_pose`` the receipt times: the whole delay) that
    together best map the executed commands onto the sensed poses. Raises ValueError with
    too little data."""
    t_cmd = np.asarray(t_cmd, dtype=float)
    order = np.argsort(t_cmd, kind='stable')
    t_cmd = t_cmd[order]
    twist = np.column_stack([np.asarray(v, dtype=float)[order] for v in (vx, vy, w)])
    d_min, d_max = max(0.0, delay - span), delay + span
    pairs = Pairs.build(command_trajectory(t_cmd, *twist.T), t_pose, x, y, yaw, d_min, d_max,
                        horizon, yaw_weight)
    grid = np.append(np.arange(a_min, a_max - 0.5 * STEP, STEP), math.inf)
    delays = np.arange(d_min, d_max + 1e-9, 0.002)
    cost = _costs(t_cmd, twist, grid, delays, pairs.with_trajectory)
    best = cost.min(axis=1)
    i = int(np.argmin(best))
    j = int(np.argmin(cost[i]))
    a_hat = float(grid[i])
    if 0 < i < len(grid) - 2:                # a parabola through the best three
        c0, c1, c2 = best[i - 1:i + 2]
        den = c0 - 2.0 * c1 + c2
        if den > 0:
            a_hat += 0.5 * (c0 - c2) / den * STEP
    residual = math.sqrt(max(float(best[i]), 0.0))
    contrast = math.sqrt(max(0.0, float(best[-1]) - float(best[i])))
    return TractionEstimate(a_hat, float(delays[j]), residual, contrast, pairs.n, i == 0)
