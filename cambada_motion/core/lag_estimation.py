"""Estimate the motors' first-order lag from the agent's own odometry and executed commands
(numpy; no rclpy), as :mod:`.delay_estimation` estimates the delay.

* **Model.** Wheels that follow their setpoints through a first-order lag of tau turn the
  executed body twists r (piecewise constant, each held until the next stamp) into
  ``lag_tau(r)``: over a hold of length h from the value y the mean is
  ``u + (y - u) tau / h (1 - exp(-h / tau))`` and the end ``u + (y - u) exp(-h / tau)``
  (exact). hwcomm leads the setpoints by the lag it knows, ``led``
  (:mod:`.hwcomm_cycle`, step 6): the wheels then make
  ``(1 + led s) / (1 + tau s) r = (led / tau) r + (1 - led / tau) lag_tau(r)``, which is r
  itself when ``led`` is the true lag.
* **Prediction error.** As for the delay: every pose j predicted from the sensed pose i
  about ``horizon`` earlier and the modelled motion between them
  (:class:`.delay_estimation.Pairs`). The cost J(tau, d) is the mean squared error.
* **Minimum.** J over a grid of (tau, delay) pairs, coarse then fine, refined in tau by
  a parabola: a delay and a lag both slow the motion, only the lag also smooths its
  corners, which is what tells them apart.
* **Excitation.** The lag shows only where the commands change: ``contrast`` is how much
  J rises 20 ms of lag away from the minimum (the delay fitted again there), against the
  residual; a window with too little is not used (:mod:`.online_delay`).
* **At a known delay.** Under camera noise J hardly changes along a ridge on which more
  lag and less delay cancel: the joint minimum wanders along it by tens of ms of each.
  Given a delay (the robot description's), the lag is the minimum of J at that delay
  (:attr:`LagEstimate.at_delay`), and ``cost`` says how much worse that delay fits than
  the joint minimum.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .delay_estimation import Pairs, command_trajectory

#: s, the lags searched: none to a quarter of a second
TAUS = np.arange(0.0, 0.2401, 0.02)


def lag_response(t_cmd, twist: np.ndarray, tau, led=0.0) -> np.ndarray:
    """The mean twist over each hold [t_k, t_k+1) that wheels lagging ``tau`` behind make
    of the executed twists ``twist`` (K, 3) when hwcomm leads them by ``led`` (s; one
    value, or one per command: the lead in effect when it was executed): (K, 3), or
    (T, K, 3) for an array of T lags."""
    twist = np.asarray(twist, dtype=float)
    led = np.broadcast_to(np.asarray(led, dtype=float), (len(twist),))
    taus = np.atleast_1d(np.asarray(tau, dtype=float))
    taus = np.where((taus <= 0.0) & (led.max(initial=0.0) <= 0.0), 0.0,
                    np.maximum(taus, 1e-3))
    lagging = taus > 0.0                       # a lead without lag: its limit, nearly
    safe = np.where(lagging, taus, 1.0)[:, None]
    h = np.diff(np.asarray(t_cmd, dtype=float), append=t_cmd[-1])[None, :]   # (1, K)
    decay = np.where(lagging[:, None], np.exp(-h / safe), 0.0)                # (T, K)
    mean_part = np.where(lagging[:, None] & (h > 0),
                         safe / np.maximum(h, 1e-12) * (1.0 - decay), 0.0)
    out = np.empty((len(taus),) + twist.shape)
    y = np.zeros((len(taus), 3))
    for k in range(len(twist)):             # the recursion, all lags at once
        u = twist[k]
        out[:, k] = u + (y - u) * mean_part[:, k, None]
        y = u + (y - u) * decay[:, k, None]
    ratio = np.where(lagging[:, None], led[None, :] / safe, 0.0)[:, :, None]
    made = ratio * twist[None] + (1.0 - ratio) * out
    return made if np.ndim(tau) else made[0]


@dataclass(frozen=True)
class LagEstimate:
    tau_s: float             # the estimate, s
    delay_s: float           # the delay fitted with it, s
    residual: float          # RMS prediction error at them, m (heading weighted in)
    contrast: float          # RMS rise of the error 20 ms of lag away, m
    pairs: int
    edge: bool               # the minimum lies on the largest lag searched
    at_delay: 'LagEstimate | None' = None   # the lag at the delay given (``delay``)
    #: RMS rise of the error from the joint minimum to the minimum at the delay given, m
    cost: float = math.nan


def _costs(t_cmd, twist, led, taus, delays, pairs_of) -> np.ndarray:
    """J at every (lag, delay) of the grids: (len(taus), len(delays))."""
    out = np.empty((len(taus), len(delays)))
    for n, made in enumerate(lag_response(t_cmd, twist, taus, led)):
        prob = pairs_of(command_trajectory(t_cmd, made[:, 0], made[:, 1], made[:, 2]))
        out[n] = prob.costs(delays)
    return out


def estimate_lag(t_cmd, vx, vy, w, t_pose, x, y, yaw, *, d_min: float, d_max: float,
                 led=0.0, tau_max: float = float(TAUS[-1]), horizon: float = 0.4,
                 yaw_weight: float = 0.25, delay: float | None = None) -> LagEstimate:
    """The lag and the delay (in [d_min, d_max], s; with ``t_pose`` the receipt times: the
    whole delay) that together best map the executed commands onto the sensed poses,
    hwcomm leading them by ``led`` (one value or one per command). A delay and a lag both
    slow the motion down; only the lag also smooths its corners, which tells them apart.
    Coarse grids (20 ms of lag, 5 ms of delay), then fine ones (2 ms, 1 ms) around the
    best, then a parabola in the lag. With ``delay`` (in [d_min, d_max]) also the lag at
    that delay, on the same pose pairs (``at_delay``, ``cost``). Raises ValueError with
    too little data."""
    t_cmd = np.asarray(t_cmd, dtype=float)
    order = np.argsort(t_cmd, kind='stable')
    t_cmd = t_cmd[order]
    led = np.broadcast_to(np.asarray(led, dtype=float), t_cmd.shape)[order]
    twist = np.column_stack([np.asarray(v, dtype=float)[order] for v in (vx, vy, w)])
    pairs = Pairs.build(command_trajectory(t_cmd, *twist.T), t_pose, x, y, yaw, d_min, d_max,
                        horizon, yaw_weight)
    joint = _fit(t_cmd, twist, led, tau_max, d_min, d_max, pairs)
    if delay is None or not d_min <= delay <= d_max:
        return joint
    at = _fit(t_cmd, twist, led, tau_max, delay, delay, pairs)
    return replace(joint, at_delay=at,
                   cost=math.sqrt(max(0.0, at.residual ** 2 - joint.residual ** 2)))


def _fit(t_cmd, twist, led, tau_max: float, d_min: float, d_max: float,
         pairs: Pairs) -> LagEstimate:
    """The grid search of :func:`estimate_lag` over the delays [d_min, d_max] (one delay
    where they are equal)."""
    taus = np.arange(0.0, tau_max + 1e-9, 0.02)
    delays = np.arange(d_min, d_max + 1e-9, 0.005)
    cost = _costs(t_cmd, twist, led, taus, delays, pairs.with_trajectory)
    i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
    taus = np.arange(max(0.0, taus[i] - 0.02), min(tau_max, taus[i] + 0.02) + 1e-9, 0.002)
    delays = np.arange(max(d_min, delays[j] - 0.01), min(d_max, delays[j] + 0.01) + 1e-9,
                       0.001)
    cost = _costs(t_cmd, twist, led, taus, delays, pairs.with_trajectory)
    i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
    best = cost[:, j]
    tau_hat = float(taus[i])
    if 0 < i < len(taus) - 1:                # a parabola through the best three
        c0, c1, c2 = best[i - 1:i + 2]
        den = c0 - 2.0 * c1 + c2
        if den > 0:
            tau_hat += 0.5 * (c0 - c2) / den * float(taus[1] - taus[0])
    residual = math.sqrt(max(float(best[i]), 0.0))
    # the error 20 ms of lag away, the delay fitted again: how well the lag is told apart
    away = [t for t in (tau_hat - 0.02, tau_hat + 0.02) if 0.0 <= t <= tau_max]
    wide = np.arange(max(d_min, delays[j] - 0.03), min(d_max, delays[j] + 0.03) + 1e-9, 0.001)
    rise = _costs(t_cmd, twist, led, np.array(away), wide, pairs.with_trajectory).min(axis=1) \
        if away else np.array([best[i]])
    contrast = math.sqrt(max(0.0, float(rise.min()) - float(best[i])))
    return LagEstimate(tau_hat, float(delays[j]), residual, contrast, pairs.n,
                       tau_hat >= tau_max - 1e-3)
