"""The delay predictor (paper §3).

The paper predicts the pose at the time the current command reaches the actuators as

    p_pred = p_sensed + rem * c_{n-1} + sum_{i = sensed-n .. sensed-1} c_i * dt,
    n = floor(t_delay / t_cycle),  rem = delay - n * dt,

from a buffer of the commands HWcomm *executed* (after the limiters and saturation),
each active for a whole cycle with uniform motion. :func:`predict_lockstep` is that
formula literally. :func:`predict_pose` is the same idea worked from time stamps, so the
agent and HWcomm may run at different rates: the motion between the instant the sensed
pose was true and the instant a new command takes effect is made of the executed
commands that were in effect in between, each for the time it was in effect — n whole
cycles plus a remainder when the rates match.

**What is fed back.** HWcomm feeds back the body twist the wheels really make: the
forward kinematics of the final wheel setpoints, i.e. *after* chord-arc compensation,
the limiter and saturation. Held for its cycle that twist draws an arc, so both the
plant and this predictor integrate it exactly as a constant body twist
(:func:`cambada_motion.core.geometry.integrate_twist`), not as a straight step; the
arc ends on the compensated straight line, and a partial cycle lands on the arc, where
the robot really is.
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass
from typing import Iterable, Sequence

from .geometry import Pose2D, integrate_twist, wrap_angle

#: Relative tolerance of the floor in :func:`paper_window` (0.12/0.04 = 2.9999999999999996).
_FLOOR_EPS = 1e-9


@dataclass(frozen=True)
class ExecutedCommand:
    """A body twist HWcomm applied at ``stamp`` (s); in effect until the next one."""

    stamp: float
    vx: float
    vy: float
    w: float


def paper_window(delay: float, dt: float) -> tuple[int, float]:
    """n = floor(delay/dt) whole cycles and the remainder rem = delay - n*dt.

    A floor, with a tolerance so that an exact multiple (0.12 s at 0.04 s) gives n = 3,
    rem = 0; a ceil-sized buffer would drop a whole cycle in that case.
    """
    if dt <= 0.0:
        raise ValueError('dt must be positive')
    if delay < 0.0:
        raise ValueError('delay must not be negative')
    n = math.floor(delay / dt + _FLOOR_EPS)
    rem = max(0.0, delay - n * dt)
    return n, rem


def predict_lockstep(pose: Pose2D, commands: Sequence[ExecutedCommand],
                     delay: float, dt: float) -> Pose2D:
    """The paper's formula for commands issued every ``dt`` (oldest first).

    The newest n commands each act for a whole cycle; the one before them (the one in
    effect when the pose was sensed) acts for the remainder ``rem``, first. Missing
    older commands count as standing still.
    """
    n, rem = paper_window(delay, dt)
    recent = list(commands[-n:]) if n else []
    p = pose
    if rem > 0.0 and len(commands) > n:
        c = commands[-n - 1]
        p = integrate_twist(p, c.vx, c.vy, c.w, rem)
    for c in recent:
        p = integrate_twist(p, c.vx, c.vy, c.w, dt)
    return p


class CommandHistory:
    """The buffer of executed commands, ordered by stamp, pruned by age."""

    def __init__(self, horizon: float = 2.0):
        if horizon <= 0.0:
            raise ValueError('horizon must be positive')
        self.horizon = horizon
        self._cmds: deque[ExecutedCommand] = deque()
        self._stamps: deque[float] = deque()

    def __len__(self) -> int:
        return len(self._cmds)

    @property
    def newest_stamp(self) -> float | None:
        return self._stamps[-1] if self._stamps else None

    @property
    def newest(self) -> ExecutedCommand | None:
        return self._cmds[-1] if self._cmds else None

    def clear(self) -> None:
        self._cmds.clear()
        self._stamps.clear()

    def add(self, cmd: ExecutedCommand) -> bool:
        """Append a command; one not newer than the newest (out of order, duplicated) is
        refused (returns False), so the buffer stays ordered. Another command with the
        newest one's stamp replaces it: two cycles at one instant (on the simulated clock,
        a cycle on a fresh command at the instant of a regular one), where the motors take
        the later frame."""
        if self._cmds and cmd.stamp <= self._stamps[-1]:
            if cmd.stamp == self._stamps[-1] and cmd != self._cmds[-1]:
                self._cmds[-1] = cmd
                return True
            return False
        self._cmds.append(cmd)
        self._stamps.append(cmd.stamp)
        cutoff = cmd.stamp - self.horizon
        # Keep one command older than the horizon: it is in effect at its start.
        while len(self._stamps) > 1 and self._stamps[1] <= cutoff:
            self._cmds.popleft()
            self._stamps.popleft()
        return True

    def segments(self, t0: float, t1: float, lag: float) -> Iterable[tuple[float, ExecutedCommand | None]]:
        """(duration, command) pieces covering plant time [t0, t1].

        A command applied at ``stamp`` moves the robot from ``stamp + lag`` (the
        actuation delay) until the next command takes over; None means no command was
        in effect yet (standing still). The newest command is assumed to stay in effect.
        """
        if t1 <= t0:
            return
        stamps = list(self._stamps)
        i = bisect.bisect_right(stamps, t0 - lag) - 1   # command in effect at t0
        t = t0
        while t < t1:
            nxt = stamps[i + 1] + lag if i + 1 < len(stamps) else math.inf
            end = min(nxt, t1)
            if end > t:
                yield end - t, (self._cmds[i] if i >= 0 else None)
            t = end
            i += 1


def predict_pose(pose: Pose2D, t_sensed: float, t_target: float,
                 history: CommandHistory, actuation_delay: float,
                 slip_lag: float = 0.0) -> Pose2D:
    """The pose at ``t_target`` from the pose sensed (true) at ``t_sensed``.

    Integrates, exactly, every executed command over the time it was in effect on the
    robot (its stamp plus ``actuation_delay``) inside [t_sensed, t_target].

    With ``slip_lag`` > 0 the floor moves the base that much later than the wheels turn
    (below the traction each velocity step takes that long on average to be made,
    core/traction_estimation.py), and the rotation is not late: the pose is the wheels'
    (where the base will be ``slip_lag`` later, its heading now), and the sensed position
    is where the wheels had taken the base ``slip_lag`` before ``t_sensed``.
    """
    if slip_lag > 0.0:
        before = _turned(history.segments(t_sensed - slip_lag, t_sensed, actuation_delay))
        pose = Pose2D(pose.x, pose.y, pose.theta - before)
        t_sensed -= slip_lag
    return _integrate(pose, history.segments(t_sensed, t_target, actuation_delay))


def sensed_pose(pose: Pose2D, t_sensed: float, t: float, history: CommandHistory,
                actuation_delay: float, slip_lag: float = 0.0) -> Pose2D:
    """The pose a camera sees at ``t`` (the base's): :func:`predict_pose`'s position of
    ``slip_lag`` before, its heading at ``t``."""
    if slip_lag <= 0.0:
        return predict_pose(pose, t_sensed, t, history, actuation_delay)
    p = predict_pose(pose, t_sensed, t - slip_lag, history, actuation_delay, slip_lag)
    turned = _turned(history.segments(t - slip_lag, t, actuation_delay))
    return Pose2D(p.x, p.y, wrap_angle(p.theta + turned))


def _integrate(pose: Pose2D, segments) -> Pose2D:
    for dt, c in segments:
        if c is not None:
            pose = integrate_twist(pose, c.vx, c.vy, c.w, dt)
    return pose


def _turned(segments) -> float:
    """rad the commands of ``segments`` turn the robot."""
    return sum(c.w * dt for dt, c in segments if c is not None)
