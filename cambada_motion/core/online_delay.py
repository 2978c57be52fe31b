"""The delay measured while driving: :mod:`.delay_estimation` run over a sliding window of
the agent's own odometry and executed commands (numpy; no rclpy).

- **Data.** Each odom message as the agent received it (receipt time, header stamp, pose)
  and each executed command (bus stamp, body twist), the last ``window`` seconds.
- **Estimate.** :func:`estimate_window` (run in a worker process, never in the control
  cycle) fits the *whole* sensor-to-actuator delay D = d_a + d_s against the receipt
  times, exactly as ``estimate_delay`` does on a bag; its 95 % bootstrap interval gives the
  half-width. The sensing part as the stamps tell it, the median of receipt - stamp, comes
  with it. Once an estimate exists the search narrows to +-50 ms around it, and widens
  again when the minimum lands on that edge; the bootstrap's grid is +-20 ms at 0.5 ms
  (the offline default: +-30 ms at 0.1 ms). Both cut the cost several-fold.
- **Excitation.** A window counts only if the robot moved in at least ``min_moving`` of
  the pose pairs, the prediction error depends on the delay (accelerations and turns;
  constant velocity or standing still does not excite it) and the interval is at most
  ``max_ci`` wide. Otherwise the state is ``no_excitation`` and the estimate is frozen:
  standing still or cruising never drifts it.
- **State.** ``converging`` while the interval is wider than ``lock_ci`` or the last
  estimates disagree by more than that; ``locked`` when two in a row agree within it.
- **Adaptation** (:meth:`OnlineDelayEstimator.step_applied`): the delay the predictor uses
  moves toward the delay it needs (below) by at most ``adapt_rate`` seconds per second,
  only from excited windows, and stays within the parameter's range, so one bad window
  cannot throw the predictor off. The declared delay (the robot description's) is held
  until a window's estimate differs from it by more than ``adapt_significance`` of that
  window's standard error (:func:`.delay_estimation.estimate_delay`'s ``std_error_s``,
  from the pairs' own errors); from then on every window's estimate is followed. Under
  camera noise the first windows of a move err by several ms, which the bootstrap's
  interval does not show (one stretch of the window holds all its excitation), and a
  delay in use moved by them during the move moves the prediction by v times as much.
- **The motors' lag** (:mod:`.lag_estimation`), from the same window: the lag and the
  delay fitted together (hwcomm leading each command by the lag it was given), then the
  delay's interval from the commands as the lagging wheels make them. A window counts for
  the lag if it is at least ``LAG_MIN``, the error rises by at least ``lag_contrast`` of
  the residual 20 ms of lag away (``lag_update_contrast`` once a lag is known), and the
  delay fitted with it is the delay in use or the declared one (the robot description's)
  within ``lag_delay_agreement`` (wheel slip fits a lag too, but with a delay well short
  of the real one; an unknown lag moves the delay in use by about itself, away from the
  lag's own fit, so the declared delay is the one it still agrees with). Under camera
  noise that joint fit wanders along the ridge on which more lag and less delay cancel,
  so the declared delay decides where it explains the window: if the lag fitted at the
  declared delay leaves an error at most ``lag_delay_cost`` of the residual above the
  joint minimum's, that lag is the window's (the same ``LAG_MIN`` and contrast, at that
  delay), and where it shows none, the window shows none. Once the floor's slip is known,
  a window that shows no lag at the declared delay shows none however well the joint fit
  does: the floor makes the commands a few ms late and the traction known is a little
  off, and the joint fit trades delay for that lateness along the same ridge (15.8 ms of
  lag beside 150.7 ms, the two summing to the declared delay, better than it by 0.27 of
  the residual). Where it does show a lag there, the joint fit decides as without slip
  (a delay longer than declared needs a lag at the declared one, and is learned as
  delay). A window that shows slip while none is known gives no lag (the slip fits
  one). The estimate is
  the median of the last ``LAG_WINDOWS`` windows that showed the lag; a window that does
  not show it is fitted beside that estimate. The lag in use
  (:meth:`OnlineDelayEstimator.step_lag`, which the agent gives hwcomm) moves toward the
  estimate by at most ``lag_rate`` seconds per second.
- **The delay the predictor needs** (:meth:`OnlineDelayEstimator.target`): the estimate,
  and, where it was fitted beside a lag, the part of that lag hwcomm does not lead (the
  predictor takes the executed commands as made at once). A step of the lag in use moves
  the delay in use by as much the other way at once, as far as it had taken that lag in:
  hwcomm leading more makes the robot answer that much sooner.
- **The floor's traction** (:mod:`.traction_estimation`), from the same window and the
  commands as the lag makes them; once known, the lag and the delay are fitted on the
  motion the floor makes of the commands (slip is no lag). A window counts for it if slip
  fits better than none by at least ``traction_contrast`` of the residual, its delay is
  the delay in use within ``lag_delay_agreement`` (``traction_delay_agreement`` while no
  lag is known: an unknown lag moves the delay fitted beside the slip, and the slip hides
  the lag from its own fit; and where, without slip, the window's error hardly changes
  with the delay: a lag in use a little off then moves the slip's delay too, and the
  window would otherwise never count) and it lies below ``SLIP_BELOW`` of the
  limit in use (slip shows only above it). The traction in use
  (:meth:`OnlineDelayEstimator.step_traction`, the acceleration the agent gives hwcomm's
  limiter and its own plans) moves toward a share of the estimate
  (:meth:`OnlineDelayEstimator.traction_share`: ``traction_margin``, less
  ``traction_noise_margin`` per m of camera noise, at most ``traction_lag_margin`` while
  a learned lag is led), never above the robot's a_max, by at most ``traction_rate``
  per second. A limit at or below the floor's traction makes no slip, so
  no later window raises it again. Below the traction the base still makes each step of
  hwcomm's velocity staircase a little late (:func:`.traction_estimation.slip_lag`, a few
  ms at the limit in use): :meth:`OnlineDelayEstimator.slip_lag`, by which the agent's
  predictor has the base's translation follow the wheels (the delay estimate is fitted
  without it, on the motion the floor makes).
"""
from __future__ import annotations

import collections
import itertools
import math
from dataclasses import dataclass

import numpy as np

from .delay_estimation import estimate_delay
from .lag_estimation import estimate_lag, lag_response
from .traction_estimation import estimate_traction, slip_lag, slip_response

MODES = ('off', 'monitor', 'adapt')
#: Slip shows only above the acceleration limit in use: a traction estimate not below
#: this share of it is the catch-up of hwcomm's velocity staircase (or a lag), not slip
SLIP_BELOW = 0.97
STATES = ('no_excitation', 'converging', 'locked')
#: the newest commands whose spacing gives hwcomm's cycle (the hold of each step)
SLIP_HOLDS = 50
#: the lag estimate is the median of the last this many windows that showed it: under
#: camera noise one window's fit swings by several ms, and each swing of the lag in use
#: moves hwcomm's lead and the delay in use
LAG_WINDOWS = 5
#: s: a fitted lag below this is no lag shown (camera noise fits a few ms where there is
#: none, a slippery floor a little more: the slip of hwcomm's velocity steps, which the
#: predictor's slip lag holds; the delay takes in a lag this small as well)
LAG_MIN = 0.015


@dataclass(frozen=True)
class OnlineDelayConfig:
    window: float = 10.0        # s of data per estimate
    d_min: float = 0.02         # s, the search range of the whole delay
    d_max: float = 0.5
    narrow: float = 0.05        # s: the search around an existing estimate
    lock_ci: float = 0.003      # s: interval half-width (and agreement) that locks
    max_ci: float = 0.015       # s: a window with a wider half-width is not used
    min_moving: float = 0.4     # share of the pose pairs in which the robot moved
    adapt_rate: float = 0.005   # s of change of the delay in use per second, at most
    #: the declared delay is held until a window's estimate differs from it by more than
    #: this many of its standard errors: under camera noise the first windows of a move
    #: err by more than their standard error says, and a delay in use moved by that error
    #: during a move moves the prediction, and the plan made from it, by v times as much
    #: (docs/robustness.md)
    adapt_significance: float = 4.0
    bootstrap: int = 100
    horizon: float = 0.4        # s between the poses of a pair
    fine_span: float = 0.02     # s: the bootstrap's grid, +-, around the estimate (> max_ci)
    fine_step: float = 5e-4     # s (its minimum is refined by a parabola)
    #: commands varying less than this over the window (each of vx, vy in m/s, w in rad/s)
    #: cannot excite the delay: the window is judged without running the estimate
    min_variation: float = 0.05
    lag: bool = True            # estimate the motors' lag too
    lag_contrast: float = 0.05  # share of the residual the error must rise 20 ms away
    #: ... once a lag is known: hwcomm leading it, a window tells the lag apart less well,
    #: and the weak ones fit it short
    lag_update_contrast: float = 0.1
    lag_rate: float = 0.02      # s of change of the lag in use per second, at most
    #: s: the delay fitted with the lag must be the delay in use or the declared one within
    #: this: slip fits a "lag" too, with a delay 30-90 ms short of the real one, and
    #: leading it slips more
    lag_delay_agreement: float = 0.015
    #: share of the residual by which the lag fitted at the declared delay may fit worse
    #: than the joint minimum and still give the window's lag
    lag_delay_cost: float = 0.2
    traction: bool = True       # estimate the floor's traction too
    traction_contrast: float = 1.0   # slip must fit better than none by this share of the residual
    #: s: while no lag is known, the delay fitted with the slip must be the delay in use
    #: within this (once one is, within ``lag_delay_agreement``): an unknown lag beside
    #: the slip moves the fitted delay by about itself, and slip hides the lag's fit
    traction_delay_agreement: float = 0.04
    #: the share of the estimate put in use by a robot that knows its motion well (no
    #: camera noise, no lag learned) ...
    traction_margin: float = 0.97
    #: ... less this share per m of the camera's noise (std, x and y): corrections of
    #: noisy poses at the floor's limit overshoot (docs/robustness.md, "Slip")
    traction_noise_margin: float = 5.0
    #: ... and at most this share while hwcomm leads a learned lag: its error (a few ms)
    #: makes the led wheels ask the floor for more than the limit
    traction_lag_margin: float = 0.92
    traction_rate: float = 1.0       # m/s^2 of change of the traction in use per second, at most


@dataclass(frozen=True)
class WindowResult:
    """One window's estimate, as the worker returns it."""

    delay_s: float              # the whole delay (receipt-time fit), s; nan if none
    ci_half_s: float            # half-width of the 95 % interval, s
    sensing_s: float            # median receipt - stamp over the window, s
    excited: bool
    reason: str                 # why not excited ('' if it is)
    pairs: int
    edge: bool = False          # the minimum lay on the edge of the search range
    lag_s: float = math.nan     # the motors' lag, s; nan if the window did not show it
    traction: float = math.nan  # the floor's traction, m/s^2; nan if the window showed no slip
    #: the lag the delay was fitted beside (the window's own, else the one known), s;
    #: nan: none, the delay then takes in whatever lag hwcomm did not lead
    model_lag_s: float = math.nan
    std_error_s: float = math.nan   # the delay's standard error (estimate_delay's), s


def quick_verdict(snap: dict) -> WindowResult | None:
    """A window whose commands barely vary (at rest, cruising at constant velocity) is
    not excited, whatever the fit would say: judged here in microseconds, so the worker
    only runs on windows that can tell something. None = run the estimate."""
    cfg: OnlineDelayConfig = snap['config']
    spread = max(float(np.ptp(snap[k])) for k in ('vx', 'vy', 'w'))
    if spread >= cfg.min_variation:
        return None
    still = max(float(np.max(np.abs(snap[k]))) for k in ('vx', 'vy', 'w')) < cfg.min_variation
    return WindowResult(math.nan, math.nan, math.nan, False,
                        'the robot stood still' if still else
                        'constant velocity: no accelerations or turns in the window', 0)


def _shows_lag(e, contrast: float) -> bool:
    """Whether a lag fit (:class:`.lag_estimation.LagEstimate`) shows a lag: at least
    LAG_MIN, off the edge, and the error rising by ``contrast`` of the residual 20 ms away."""
    return not e.edge and e.tau_s >= LAG_MIN and e.contrast >= contrast * e.residual


def _lagged(snap: dict, raw: np.ndarray, lag: float):
    """(the lag modelled, the commands ``raw`` as wheels lagging it make them): the
    window's lag, else the one known, else none (the commands as they are)."""
    model = lag if math.isfinite(lag) else snap.get('lag')
    return model, raw if model is None else \
        lag_response(snap['t_cmd'], raw, model, snap['led'])


def _window_traction(snap: dict, made: np.ndarray, lag: float, loose: bool = False) -> float:
    """The floor's traction the window shows, fitted on the commands as the motors make
    them (``made``); nan where it shows no slip (see the module's description).
    ``loose``: its delay need agree with the one in use only within
    ``traction_delay_agreement``, even beside a lag (a window the motion without slip
    does not explain)."""
    cfg = snap['config']
    agreement = cfg.traction_delay_agreement if loose or snap.get('lag') is None and \
        math.isnan(lag) else cfg.lag_delay_agreement
    try:
        te = estimate_traction(snap['t_cmd'], made[:, 0], made[:, 1], made[:, 2],
                               snap['t_recv'], snap['x'], snap['y'], snap['yaw'],
                               delay=snap['delay'], a_max=snap['a_max'], horizon=cfg.horizon)
    except ValueError:
        return math.nan
    if math.isfinite(te.traction) and not te.edge \
            and te.contrast >= cfg.traction_contrast * te.residual \
            and abs(te.delay_s - snap['delay']) <= agreement \
            and te.traction < SLIP_BELOW * snap['limit']:
        return te.traction
    return math.nan


def estimate_window(snap: dict) -> WindowResult:
    """The estimate of one snapshot (:meth:`OnlineDelayEstimator.snapshot`). Plain data in
    and out, so it runs in a worker process."""
    cfg: OnlineDelayConfig = snap['config']
    sensing = float(np.median(snap['t_recv'] - snap['t_stamp'])) if len(snap['t_recv']) else \
        math.nan
    vx, vy, w = snap['vx'], snap['vy'], snap['w']
    known = snap.get('traction')           # the floor's traction as last estimated
    raw = np.column_stack([vx, vy, w])
    lag = math.nan
    if cfg.lag:
        lx, ly, lw = vx, vy, w
        if known is not None:              # slip is no lag: the lag fitted on the motion
            made = slip_response(snap['t_cmd'], raw, known)
            lx, ly, lw = made[:, 0], made[:, 1], made[:, 2]   # the floor makes of them
        try:
            le = estimate_lag(snap['t_cmd'], lx, ly, lw, snap['t_recv'], snap['x'], snap['y'],
                              snap['yaw'], d_min=snap['d_min'], d_max=snap['d_max'],
                              led=snap['led'], horizon=cfg.horizon, delay=snap['declared'])
        except ValueError:
            le = None
        contrast = cfg.lag_contrast if snap.get('lag') is None else cfg.lag_update_contrast
        at = None if le is None else le.at_delay
        at_lag = at is not None and _shows_lag(at, contrast)
        explains = at is not None and le.cost <= cfg.lag_delay_cost * le.residual
        if explains or at is not None and known is not None and not at_lag:
            # the declared delay explains the window, or on a known floor shows no lag
            # there: the lag fitted at it is the window's, shown or not
            lag = at.tau_s if at_lag else math.nan
        elif le is not None and _shows_lag(le, contrast) \
                and min(abs(le.delay_s - snap['delay']), abs(le.delay_s - snap['declared'])) \
                <= cfg.lag_delay_agreement:
            lag = le.tau_s
    model, made = _lagged(snap, raw, lag) if cfg.lag else (None, raw)
    traction = math.nan
    if cfg.traction and snap.get('a_max'):
        traction = _window_traction(snap, made, lag)
        if known is None and math.isfinite(traction) and math.isfinite(lag):
            lag = math.nan                 # slip nobody knew of fits a lag too
            model, made = _lagged(snap, raw, lag)
            traction = _window_traction(snap, made, lag)
        slip = traction if math.isfinite(traction) else known
        if slip is not None:               # the delay fitted on what the floor makes
            made = slip_response(snap['t_cmd'], made, slip)
    try:
        est = _fit_delay(snap, made)
        if cfg.traction and snap.get('a_max') and known is None and math.isnan(traction) \
                and (snap.get('lag') is not None or math.isfinite(lag)) and _flat(est):
            # Slip nobody knows of, beside a lag in use that is a little off, leaves the
            # delay flat (the error is the slip's) and the slip's own delay outside the
            # tight agreement: with the slip the window may explain itself
            traction = _window_traction(snap, made, lag, loose=True)
            if math.isfinite(traction):
                made = slip_response(snap['t_cmd'], made, traction)
                est = _fit_delay(snap, made)
    except ValueError as exc:
        return WindowResult(math.nan, math.nan, sensing, False, str(exc), 0)
    half = 0.5 * (est.ci_high_s - est.ci_low_s)
    edge = any('edge of the search range' in w for w in est.warnings)
    reason = ''
    if est.moving_fraction < cfg.min_moving:
        reason = f'the robot moved in only {est.moving_fraction:.0%} of the window'
    elif _flat(est):
        reason = 'no accelerations or turns in the window (constant velocity or at rest)'
    elif edge:
        reason = 'the minimum lies on the edge of the search range'
    elif half > cfg.max_ci:
        reason = f'interval +-{1e3 * half:.1f} ms wider than +-{1e3 * cfg.max_ci:.0f} ms'
    return WindowResult(est.delay_s, half, sensing, not reason, reason, est.pairs, edge, lag,
                        traction, math.nan if model is None else model, est.std_error_s)


def _fit_delay(snap: dict, made: np.ndarray):
    """The delay fitted on the window's commands as the base makes them (``made``)."""
    cfg = snap['config']
    return estimate_delay(snap['t_cmd'], made[:, 0], made[:, 1], made[:, 2], snap['t_recv'],
                          snap['x'], snap['y'], snap['yaw'], d_min=snap['d_min'],
                          d_max=snap['d_max'], horizon=cfg.horizon, bootstrap=cfg.bootstrap,
                          fine_span=cfg.fine_span, fine_step=cfg.fine_step)


def _flat(est) -> bool:
    """The fit's error hardly changes with the delay (:func:`.delay_estimation.estimate_delay`)."""
    return any('hardly changes with the delay' in w for w in est.warnings)


class OnlineDelayEstimator:
    """The window, the state and the delay in use (see the module's description)."""

    def __init__(self, config: OnlineDelayConfig, initial_delay: float,
                 initial_lag: float = 0.0, a_max: float | None = None):
        self.config = config
        self._poses: collections.deque = collections.deque()    # (t_recv, t_stamp, x, y, yaw)
        self._cmds: collections.deque = collections.deque()     # (stamp, vx, vy, w, led)
        self.estimate: float | None = None
        self.model_lag = math.nan   # the lag the estimate was fitted beside (nan: none)
        self.ci_half: float | None = None
        self.sensing: float | None = None
        self.state = 'no_excitation'
        self.reason = 'no window estimated yet'
        self.applied = initial_delay
        self.declared = initial_delay       # the robot description's
        self.lag: float | None = None       # the motors' lag, as estimated (LAG_WINDOWS)
        self.lag_applied = initial_lag      # ... and in use (hwcomm leads by it)
        self.a_max = a_max                  # the robot's (None: traction not estimated)
        self.traction: float | None = None  # the floor's, as last estimated
        self.traction_applied = a_max       # ... and the acceleration limit in use
        self.windows = 0            # windows estimated
        self.used = 0               # of them, excited ones
        self._recent: collections.deque = collections.deque(maxlen=2)
        self._lags: collections.deque = collections.deque(maxlen=LAG_WINDOWS)
        self._widen = True
        #: the declared delay is held until a window's estimate lies more than
        #: ``adapt_significance`` of its standard errors from it; then the estimate is
        self.held = True

    # --- data -----------------------------------------------------------------------------
    def add_pose(self, t_recv: float, t_stamp: float, x: float, y: float, yaw: float) -> None:
        self._poses.append((t_recv, t_stamp, x, y, yaw))
        self._trim(self._poses, t_recv)

    def add_command(self, stamp: float, vx: float, vy: float, w: float,
                    led: float | None = None) -> None:
        """An executed command; ``led``: the lag hwcomm led it by (default: the lag in
        use)."""
        self._cmds.append((stamp, vx, vy, w, self.lag_applied if led is None else led))
        self._trim(self._cmds, stamp)

    def _trim(self, q: collections.deque, newest: float) -> None:
        while q and q[0][0] < newest - self.config.window - 1.0:
            q.popleft()

    def clear_commands(self) -> None:
        """HWcomm restarted: the commands before the gap say nothing about the ones after."""
        self._cmds.clear()

    def snapshot(self) -> dict | None:
        """The window as plain arrays for :func:`estimate_window`; None with too little."""
        if len(self._poses) < 20 or len(self._cmds) < 20:
            return None
        t_end = self._poses[-1][0]
        poses = np.array([p for p in self._poses if p[0] >= t_end - self.config.window])
        cmds = np.array([c for c in self._cmds if c[0] >= t_end - self.config.window - 1.0])
        if len(poses) < 20 or len(cmds) < 20:    # the commands end before the poses' window
            return None
        cfg = self.config
        lo, hi = cfg.d_min, cfg.d_max
        if self.estimate is not None and not self._widen:
            lo, hi = max(lo, self.estimate - cfg.narrow), min(hi, self.estimate + cfg.narrow)
        return {'config': cfg, 'd_min': lo, 'd_max': hi, 'delay': self.applied,
                'declared': self.declared,
                'led': cmds[:, 4], 'a_max': self.a_max, 'traction': self.traction,
                'lag': self.lag,
                'limit': self.traction_applied,
                't_recv': poses[:, 0], 't_stamp': poses[:, 1], 'x': poses[:, 2],
                'y': poses[:, 3], 'yaw': poses[:, 4], 't_cmd': cmds[:, 0], 'vx': cmds[:, 1],
                'vy': cmds[:, 2], 'w': cmds[:, 3]}

    # --- the result -----------------------------------------------------------------------
    def update(self, r: WindowResult) -> None:
        """Takes one window's result: frozen unless it was excited."""
        self.windows += 1
        self._widen = r.edge or self.estimate is None and not r.excited
        if not r.excited:
            self.state, self.reason = 'no_excitation', r.reason
            return
        self.used += 1
        self.reason = ''
        if math.isfinite(r.lag_s):
            self._lags.append(r.lag_s)
            self.lag = float(np.median(self._lags))
        if math.isfinite(r.traction):
            self.traction = r.traction
        self.estimate, self.ci_half, self.sensing = r.delay_s, r.ci_half_s, r.sensing_s
        self.model_lag = r.model_lag_s
        se = r.std_error_s if math.isfinite(r.std_error_s) else 0.0
        if abs(r.delay_s - self.declared) > self.config.adapt_significance * se:
            self.held = False
        self._recent.append(r.delay_s)
        agree = len(self._recent) == 2 and \
            abs(self._recent[0] - self._recent[1]) <= self.config.lock_ci
        self.state = 'locked' if agree and r.ci_half_s <= self.config.lock_ci else 'converging'

    def step_lag(self, dt: float, lo: float, hi: float) -> float:
        """The lag in use after ``dt`` more seconds: toward the estimate at most
        ``lag_rate`` s per s, within [lo, hi]; unchanged without an estimate. The delay in
        use moves by as much the other way, but not past :meth:`target`."""
        before = self.lag_applied
        if self.lag is not None and self.state != 'no_excitation':
            step = self.config.lag_rate * max(0.0, dt)
            self.lag_applied += max(-step, min(step, self.lag - self.lag_applied))
        self.lag_applied = max(lo, min(hi, self.lag_applied))
        # led that much more, the robot answers that much sooner: the delay in use follows,
        # as far as it had taken the lag in (never past the delay now needed)
        delta, need, a = self.lag_applied - before, self.target(), self.applied
        if delta and need is not None:
            self.applied = max(min(a, need), a - delta) if delta > 0 else \
                min(max(a, need), a - delta)
        return self.lag_applied

    def target(self) -> float | None:
        """The delay the predictor needs (None without an estimate): the estimate, and, where
        it was fitted beside a lag, the part of that lag hwcomm does not lead."""
        if self.estimate is None:
            return None
        base = self.declared if self.held else self.estimate
        if math.isnan(self.model_lag):
            return base
        return base + self.model_lag - self.lag_applied

    def traction_share(self, noise_xy: float = 0.0) -> float:
        """The share of the traction estimate put in use with the camera's noise
        ``noise_xy`` (m, std): ``traction_margin`` less ``traction_noise_margin`` per m of
        it, at most ``traction_lag_margin`` while a learned lag is led (at least 0.5)."""
        cfg = self.config
        share = cfg.traction_margin - cfg.traction_noise_margin * max(0.0, noise_xy)
        if self.lag is not None:
            share = min(share, cfg.traction_lag_margin)
        return max(0.5, share)

    def step_traction(self, dt: float, noise_xy: float = 0.0) -> float | None:
        """The acceleration limit in use after ``dt`` more seconds: toward
        :meth:`traction_share` (``noise_xy``: the camera's noise, m) of the estimate (at
        most a_max) by at most ``traction_rate`` per s; a_max until a window shows slip;
        None without an a_max."""
        if self.a_max is None:
            return None
        if self.traction is not None:
            target = min(self.a_max, self.traction_share(noise_xy) * self.traction)
            step = self.config.traction_rate * max(0.0, dt)
            self.traction_applied += max(-step, min(step, target - self.traction_applied))
        return self.traction_applied

    def slip_lag(self, accel: float) -> float:
        """s the base makes the commands late on the floor as last estimated, hwcomm limiting
        the acceleration to ``accel`` in cycles as far apart as the newest commands (the
        median of their spacing); 0 while no slip is known."""
        if self.traction is None or len(self._cmds) < 2:
            return 0.0
        stamps = [c[0] for c in itertools.islice(reversed(self._cmds), SLIP_HOLDS)]
        hold = float(np.median(-np.diff(stamps)))
        return slip_lag(hold, accel, self.traction)

    def step_applied(self, dt: float, lo: float, hi: float) -> float:
        """The delay in use after ``dt`` more seconds: toward :meth:`target` at most
        ``adapt_rate`` s per s, within [lo, hi]; unchanged without an excited estimate."""
        if self.estimate is not None and self.state != 'no_excitation':
            step = self.config.adapt_rate * max(0.0, dt)
            self.applied += max(-step, min(step, self.target() - self.applied))
        self.applied = max(lo, min(hi, self.applied))
        return self.applied


@dataclass(frozen=True)
class DelayRanges:
    """The declared ranges (lo, hi) of the two delays, s: adaptation stays within them."""
    actuation: tuple[float, float]
    sensing: tuple[float, float]

    @property
    def whole(self) -> tuple[float, float]:
        return (self.actuation[0] + self.sensing[0], self.actuation[1] + self.sensing[1])


def slow_enough(vx: float, vy: float, w: float, robot_radius: float, speed: float) -> bool:
    """Whether a base moving at (vx, vy, w) is slow enough to take new values in use:
    slower than ``speed`` (m/s) at its fastest point, |v| + r |w| (0: at any speed). A
    change of the delay in use moves the prediction by that speed times the change at
    once (at 2.5 m/s, a centimetre for 4 ms), and the plan made from it with it."""
    return speed <= 0.0 or math.hypot(vx, vy) + robot_radius * abs(w) < speed


def split_applied(applied: float, use_odom_stamps: bool, sensing_estimate: float | None,
                  sensing_delay: float, motion_delay: float,
                  ranges: DelayRanges) -> tuple[str, float]:
    """Where the whole delay in use D (``applied``) goes, as ('actuation', d_a) or
    ('sensing', d_s): with trusted stamps the stamps carry the sensing part (the estimate's,
    else the parameter's), so d_a = D - d_s; without them the pose is taken as true at
    receipt - d_s, with d_s = D - the robot's motion delay. Each within its range."""
    def clamp(v, r):
        return min(max(v, r[0]), r[1])
    if use_odom_stamps:
        s = sensing_estimate if sensing_estimate is not None else sensing_delay
        return 'actuation', clamp(applied - s, ranges.actuation)
    return 'sensing', clamp(applied - motion_delay, ranges.sensing)
