"""Estimate the sensor-to-actuator delay from a recording (numpy; no rclpy).

The paper (§4) could only bound its robot's delay to [0.160, 0.200) s from 25 fps
captures and chose 0.165 s by hand. Here the delay is the shift that makes the executed
commands explain the sensed motion best:

* **Model.** A command executed at ``t_c`` moves the robot over [t_c + d_a, t_next + d_a)
  (d_a the actuation delay) and a pose moved by it is seen d_s later (sensing delay). A
  pose available at time ``t`` (the recorder's receive time) is therefore the command
  trajectory at ``t - d`` with ``d = d_a + d_s``, the delay the predictor has to cover.
  With the odom header stamps (the capture time) instead, the same fit gives d_a alone.
* **Dead reckoning of the commands.** The executed body twists, each held until the next
  one, are integrated exactly as constant-twist arcs into a pose trajectory C(t)
  (:func:`command_trajectory`); it can be evaluated at any time, so the candidate delay is
  continuous, not a whole number of camera frames.
* **Prediction error.** For every pair of poses (i, j) about ``horizon`` apart, the pose
  j is predicted from the sensed pose i and the commands' motion between ``t_i - d`` and
  ``t_j - d``: ``p_j' = p_i ∘ C(t_i - d)^-1 ∘ C(t_j - d)`` — the predictor of §3 run over
  a recording. The cost J(d) is the mean squared error of position plus heading (the
  heading weighted by ``yaw_weight`` metres per radian). Relative motion over a short
  horizon keeps wheel slip and odometry drift from accumulating.
* **Minimum.** J is evaluated on a 1 ms grid over [d_min, d_max], then refined by golden
  section to 1 µs around the best grid point.
* **Uncertainty.** A moving-block bootstrap over the pairs (blocks of ``block`` seconds,
  so correlated neighbouring pairs are resampled together) re-minimises the cost on a
  0.1 ms grid around the estimate; the 2.5 and 97.5 percentiles are the 95 % interval.
  Where one stretch of the recording holds all the excitation (a single acceleration)
  every resample that holds it gives the same minimum, and the interval is too narrow;
  the standard error from the pairs' own errors (``std_error_s``, a sandwich of their
  scores) does not shrink so.
* **Quality.** Warnings when the robot barely moved, the pairs are few, the minimum lies
  on the edge of the search range, the interval is wide, or the cost hardly depends on
  the delay (a robot standing still, or moving at constant velocity, tells nothing).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .geometry import wrap_angle

GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class DelayEstimate:
    delay_s: float             # the estimate
    ci_low_s: float            # 95 % bootstrap interval
    ci_high_s: float
    residual: float            # RMS prediction error at the estimate, m (heading weighted in)
    residual_xy_m: float       # RMS position part
    residual_yaw_rad: float    # RMS heading part
    pairs: int                 # pose pairs used
    moving_fraction: float     # share of the pairs during which the commands moved
    sensitivity: float         # RMS change of the prediction per second of delay, m/s
    candidates: np.ndarray = field(repr=False)  # the grid of delays, s
    cost: np.ndarray = field(repr=False)        # J at each, m^2
    warnings: tuple[str, ...] = ()
    #: the estimate's standard error from the pairs' own errors, s (a sandwich:
    #: sqrt(sum (g_k . r_k)^2) / sum |g_k|^2, g_k the change of pair k's prediction per
    #: second of delay, r_k its error); unlike the bootstrap's interval it does not shrink
    #: where one stretch of the window holds all the excitation
    std_error_s: float = math.nan

    @property
    def ok(self) -> bool:
        return not self.warnings

    def as_dict(self) -> dict:
        return {'delay_s': self.delay_s, 'ci_low_s': self.ci_low_s, 'ci_high_s': self.ci_high_s,
                'residual': self.residual, 'residual_xy_m': self.residual_xy_m,
                'residual_yaw_rad': self.residual_yaw_rad, 'pairs': self.pairs,
                'moving_fraction': self.moving_fraction, 'sensitivity': self.sensitivity,
                'warnings': list(self.warnings), 'ok': self.ok}


def excitation(t, ramp: float = 0.5):
    """A motion that excites the delay: body velocities (vx, vy, w) in m/s and rad/s at
    times ``t`` (s), sums of sines at unrelated frequencies (0.35–0.9 Hz), ramped in over
    ``ramp`` seconds. Peak accelerations stay under 3 m/s^2 and 4 rad/s^2, so the
    limiters downstream pass it nearly unchanged, and the mean motion is zero, so the robot
    stays near its start. Like TIGERs' identification runs, but translating and turning at
    once."""
    t = np.asarray(t, dtype=float)
    env = np.clip(t / ramp, 0.0, 1.0) if ramp > 0 else 1.0
    vx = 0.6 * np.sin(2 * np.pi * 0.45 * t) + 0.25 * np.sin(2 * np.pi * 0.9 * t)
    vy = 0.5 * np.sin(2 * np.pi * 0.6 * t + 1.0)
    w = 1.5 * np.sin(2 * np.pi * 0.35 * t + 0.5)
    return env * vx, env * vy, env * w


def _sinc(a: np.ndarray) -> np.ndarray:
    """sin(a)/a, continuous at 0."""
    return np.sinc(a / np.pi)


def arc(vx, vy, w, dt):
    """Displacement (dx, dy) in the start frame and the turn after holding the body twist
    (vx, vy, w) for ``dt``: the chord ``dt sinc(a) R(a) (vx, vy)`` with a = w dt / 2, as
    :func:`cambada_motion.core.geometry.integrate_twist`, vectorised."""
    a = 0.5 * w * dt
    k = dt * _sinc(a)
    c, s = np.cos(a), np.sin(a)
    return k * (c * vx - s * vy), k * (s * vx + c * vy), w * dt


@dataclass(frozen=True)
class CommandTrajectory:
    """The pose reached by dead reckoning of the commands alone, from (0, 0, 0) at t[0]."""

    t: np.ndarray      # command stamps, ascending
    twist: np.ndarray  # (K, 3): vx, vy, w in effect from t[k]
    pose: np.ndarray   # (K, 3): x, y, unwrapped heading at t[k]

    def at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y, heading at times ``q``; before the first command the robot stands."""
        q = np.asarray(q, dtype=float)
        k = np.clip(np.searchsorted(self.t, q, side='right') - 1, 0, len(self.t) - 1)
        tau = np.maximum(q - self.t[k], 0.0)
        vx, vy, w = self.twist[k, 0], self.twist[k, 1], self.twist[k, 2]
        dx, dy, dth = arc(vx, vy, w, tau)
        x0, y0, th0 = self.pose[k, 0], self.pose[k, 1], self.pose[k, 2]
        c, s = np.cos(th0), np.sin(th0)
        return x0 + c * dx - s * dy, y0 + s * dx + c * dy, th0 + dth


def command_trajectory(t_cmd, vx, vy, w) -> CommandTrajectory:
    """Integrates the executed body twists, each held until the next stamp."""
    t = np.asarray(t_cmd, dtype=float)
    tw = np.column_stack([np.asarray(v, dtype=float) for v in (vx, vy, w)])
    order = np.argsort(t, kind='stable')
    t, tw = t[order], tw[order]
    dt = np.diff(t)
    dx, dy, dth = arc(tw[:-1, 0], tw[:-1, 1], tw[:-1, 2], dt)
    th = np.concatenate([[0.0], np.cumsum(dth)])
    c, s = np.cos(th[:-1]), np.sin(th[:-1])
    x = np.concatenate([[0.0], np.cumsum(c * dx - s * dy)])
    y = np.concatenate([[0.0], np.cumsum(s * dx + c * dy)])
    return CommandTrajectory(t, tw, np.column_stack([x, y, th]))


@dataclass
class _Problem:
    traj: CommandTrajectory
    ti: np.ndarray
    tj: np.ndarray
    pi: np.ndarray    # (N, 3) sensed pose i
    pj: np.ndarray    # (N, 3) sensed pose j
    yaw_weight: float

    def predict(self, d: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose j predicted from pose i and the commands' motion at delay d."""
        xa, ya, tha = self.traj.at(self.ti - d)
        xb, yb, thb = self.traj.at(self.tj - d)
        c, s = np.cos(tha), np.sin(tha)
        ddx, ddy = xb - xa, yb - ya
        lx, ly = c * ddx + s * ddy, -s * ddx + c * ddy      # motion in the frame at i
        th_i = self.pi[:, 2]
        ci, si = np.cos(th_i), np.sin(th_i)
        return (self.pi[:, 0] + ci * lx - si * ly, self.pi[:, 1] + si * lx + ci * ly,
                th_i + (thb - tha))

    def errors(self, d: float) -> tuple[np.ndarray, np.ndarray]:
        """Squared position error and squared heading error of every pair at delay d."""
        px, py, pth = self.predict(d)
        e_xy = (px - self.pj[:, 0]) ** 2 + (py - self.pj[:, 1]) ** 2
        return e_xy, wrap_angle(pth - self.pj[:, 2]) ** 2

    def pair_cost(self, d: float) -> np.ndarray:
        e_xy, e_yaw = self.errors(d)
        return e_xy + self.yaw_weight ** 2 * e_yaw

    def cost(self, d: float) -> float:
        return float(np.mean(self.pair_cost(d)))

    def costs(self, delays) -> np.ndarray:
        """J at each of ``delays`` at once: the pairs' errors as one (D, N) array."""
        d = np.asarray(delays, dtype=float)[:, None]
        return self.pair_cost(d).mean(axis=1)


@dataclass
class Pairs:
    """The pose pairs of a fit: pose i and the pose about ``horizon`` later, both within
    the commands' span shifted by every candidate delay in [d_min, d_max]."""

    t_pose: np.ndarray   # all poses' times, ascending
    i: np.ndarray        # indices of the first poses of the pairs
    ti: np.ndarray
    tj: np.ndarray
    pi: np.ndarray
    pj: np.ndarray
    yaw_weight: float

    @property
    def n(self) -> int:
        return len(self.i)

    @classmethod
    def build(cls, traj: CommandTrajectory, t_pose, x, y, yaw, d_min: float, d_max: float,
              horizon: float, yaw_weight: float) -> 'Pairs':
        t_pose = np.asarray(t_pose, dtype=float)
        order = np.argsort(t_pose, kind='stable')
        t_pose = t_pose[order]
        pose = np.column_stack([np.asarray(v, dtype=float) for v in (x, y, yaw)])[order]
        j = np.searchsorted(t_pose, t_pose + horizon - 1e-9)
        i = np.arange(len(t_pose))
        keep = (j < len(t_pose)) & (t_pose - d_max >= traj.t[0]) \
            & (t_pose[np.minimum(j, len(t_pose) - 1)] - d_min <= traj.t[-1])
        i, j = i[keep], j[keep]
        if len(i) < 3:
            raise ValueError('the poses and the commands do not overlap for long enough')
        return cls(t_pose, i, t_pose[i], t_pose[j], pose[i], pose[j], yaw_weight)

    def with_trajectory(self, traj: CommandTrajectory) -> '_Problem':
        return _Problem(traj, self.ti, self.tj, self.pi, self.pj, self.yaw_weight)


def _golden(f, lo: float, hi: float, tol: float) -> float:
    """The minimum of a unimodal f on [lo, hi] by golden-section search."""
    a, b = lo, hi
    c, d = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
    fc, fd = f(c), f(d)
    while b - a > tol:
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - GOLDEN * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + GOLDEN * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def _parabolic_argmin(grid: np.ndarray, cost: np.ndarray) -> float:
    """The grid's minimum refined by the parabola through it and its neighbours."""
    k = int(np.argmin(cost))
    if k == 0 or k == len(grid) - 1:
        return float(grid[k])
    y0, y1, y2 = cost[k - 1], cost[k], cost[k + 1]
    den = y0 - 2.0 * y1 + y2
    step = grid[1] - grid[0]
    off = 0.5 * (y0 - y2) / den if den > 0 else 0.0
    return float(grid[k] + np.clip(off, -1.0, 1.0) * step)


def _check(name: str, *arrays) -> None:
    for a in arrays:
        if not np.all(np.isfinite(a)):
            raise ValueError(f'{name} hold non-finite values')


def estimate_delay(t_cmd, vx, vy, w, t_pose, x, y, yaw, *, d_min: float = 0.0,
                   d_max: float = 0.5, horizon: float = 0.4, yaw_weight: float = 0.25,
                   bootstrap: int = 200, block: float = 1.0, seed: int = 0,
                   moving_speed: float = 0.05, fine_span: float = 0.03,
                   fine_step: float = 1e-4) -> DelayEstimate:
    """The delay that best maps the executed commands onto the sensed poses.

    ``t_cmd, vx, vy, w``: executed body twists (m/s, rad/s) and the times they were
    applied (s). ``t_pose, x, y, yaw``: sensed poses (m, rad) and the times they were
    available (or captured: then the result is the actuation part alone). ``horizon``:
    seconds between the poses of a pair; ``yaw_weight``: metres per radian of heading error.
    ``fine_span``, ``fine_step``: the bootstrap's grid around the estimate (+-span, s), which
    bounds the interval it can report.
    """
    t_cmd, vx, vy, w = (np.asarray(a, dtype=float) for a in (t_cmd, vx, vy, w))
    t_pose, x, y, yaw = (np.asarray(a, dtype=float) for a in (t_pose, x, y, yaw))
    _check('the commands', t_cmd, vx, vy, w)
    _check('the poses', t_pose, x, y, yaw)
    if not (len(t_cmd) == len(vx) == len(vy) == len(w)) or not (
            len(t_pose) == len(x) == len(y) == len(yaw)):
        raise ValueError('each series needs one value per stamp')
    if len(t_cmd) < 2 or len(t_pose) < 3:
        raise ValueError(f'too little data: {len(t_cmd)} commands, {len(t_pose)} poses')
    if not 0.0 <= d_min < d_max or horizon <= 0.0 or yaw_weight < 0.0:
        raise ValueError('need 0 <= d_min < d_max, horizon > 0 and yaw_weight >= 0')
    traj = command_trajectory(t_cmd, vx, vy, w)
    pairs = Pairs.build(traj, t_pose, x, y, yaw, d_min, d_max, horizon, yaw_weight)
    prob, i, t_pose = pairs.with_trajectory(traj), pairs.i, pairs.t_pose

    grid = np.arange(d_min, d_max + 0.5e-3, 1e-3)
    cost = np.array([prob.cost(d) for d in grid])
    k = int(np.argmin(cost))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    d_hat = _golden(prob.cost, lo, hi, 1e-6)
    if prob.cost(d_hat) > cost[k]:
        d_hat = float(grid[k])

    # Bootstrap on a fine grid around the estimate; moving blocks of pairs.
    fine = np.arange(max(d_min, d_hat - fine_span), min(d_max, d_hat + fine_span)
                     + 0.5 * fine_step, fine_step)
    pc = np.stack([prob.pair_cost(d) for d in fine])         # (F, N)
    n = len(i)
    dt_pose = float(np.median(np.diff(t_pose)))
    b = int(np.clip(round(block / max(dt_pose, 1e-6)), 1, n))
    rng = np.random.default_rng(seed)
    starts_max = n - b + 1
    draws = []
    for _ in range(int(bootstrap)):
        starts = rng.integers(0, starts_max, size=int(np.ceil(n / b)))
        idx = (starts[:, None] + np.arange(b)[None, :]).ravel()[:n]
        weights = np.bincount(idx, minlength=n)
        draws.append(_parabolic_argmin(fine, pc @ weights))
    if cost.max() - cost.min() <= 1e-9 * max(cost.min(), 1e-12):
        ci_low, ci_high = d_min, d_max      # the cost does not depend on the delay at all
    elif draws:
        ci_low, ci_high = (float(v) for v in np.percentile(draws, [2.5, 97.5]))
    else:
        ci_low = ci_high = d_hat

    e_xy, e_yaw = prob.errors(d_hat)
    res_xy, res_yaw = float(np.sqrt(e_xy.mean())), float(np.sqrt(e_yaw.mean()))
    residual = math.hypot(res_xy, yaw_weight * res_yaw)     # = sqrt(J(d_hat))
    # How far the predictions move per second of delay: the excitation.
    h = 2e-3
    xa, ya, tha = prob.predict(d_hat - h)
    xb, yb, thb = prob.predict(d_hat + h)
    sensitivity = float(np.sqrt(np.mean(((xb - xa) ** 2 + (yb - ya) ** 2))) / (2 * h))
    std_error = _std_error(prob, d_hat, ((xb - xa) / (2 * h), (yb - ya) / (2 * h),
                                         (thb - tha) / (2 * h)))
    speed_i = _speed_between(traj, prob.ti - d_hat, prob.tj - d_hat, yaw_weight)
    moving = float(np.mean(speed_i > moving_speed))

    warnings = []
    if n < 25:
        warnings.append(f'only {n} pose pairs: record a longer stretch of motion')
    if moving < 0.3:
        warnings.append(f'the commands moved the robot in only {moving:.0%} of the pairs: '
                        'a robot standing still tells nothing about its delay')
    if d_hat - d_min < 2e-3 or d_max - d_hat < 2e-3:
        warnings.append(f'the estimate lies on the edge of the search range '
                        f'[{d_min:.3f}, {d_max:.3f}] s: widen it')
    if ci_high - ci_low > 0.02:
        warnings.append(f'the 95 % interval is {1e3 * (ci_high - ci_low):.0f} ms wide: the '
                        'motion does not excite the delay enough (accelerate and turn more)')
    contrast = float(np.sqrt(max(0.0, prob.cost(min(d_max, d_hat + 0.02)) - residual ** 2)))
    if contrast < 0.5 * residual:
        warnings.append('the prediction error hardly changes with the delay: the motion '
                        'does not excite it (constant velocity or standing still)')
    return DelayEstimate(float(d_hat), ci_low, ci_high, residual, res_xy, res_yaw, n, moving,
                         sensitivity, grid, cost, tuple(warnings), std_error)


def _std_error(prob: '_Problem', d_hat: float, grad) -> float:
    """The standard error of ``d_hat``, s: each pair's error ``r`` and the change ``g`` of
    its prediction per second of delay (x, y and the weighted heading) give
    d_hat - d = -sum g.r / sum |g|^2, so var = sum (g.r)^2 / (sum |g|^2)^2."""
    px, py, pth = prob.predict(d_hat)
    w2 = prob.yaw_weight ** 2
    gx, gy, gth = grad
    score = gx * (px - prob.pj[:, 0]) + gy * (py - prob.pj[:, 1]) \
        + w2 * gth * wrap_angle(pth - prob.pj[:, 2])
    info = float(np.sum(gx * gx + gy * gy + w2 * gth * gth))
    if not info > 0.0:
        return math.inf
    return float(np.sqrt(np.sum(score * score))) / info


def _speed_between(traj: CommandTrajectory, ta: np.ndarray, tb: np.ndarray,
                   yaw_weight: float) -> np.ndarray:
    """Mean commanded speed over [ta, tb] (the heading weighted in), m/s."""
    xa, ya, tha = traj.at(ta)
    xb, yb, thb = traj.at(tb)
    dist = np.hypot(xb - xa, yb - ya) + yaw_weight * np.abs(thb - tha)
    return dist / np.maximum(tb - ta, 1e-9)
