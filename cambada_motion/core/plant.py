"""The simulated robot: what fake_odometry runs instead of motors and a camera.

Wheel setpoints applied at time t reach the wheels at ``t + actuation_delay``. The wheels
follow their setpoints through an optional first-order lag (``motor_time_constant``) and
are clipped to what the motors can do (``max_wheel_speed``). The body twist is the
forward kinematics of the wheel speeds. Optionally the floor limits the linear
acceleration the wheels can transmit (``traction_limit``, m/s^2; beyond it they slip),
which is the paper's explanation for the degradation at high a_max (Fig. 6).

Without lag and slip the motion is integrated exactly, piecewise constant twist; with
either, in fixed sub-steps of ``step`` seconds.

With ``history`` > 0 the plant keeps the last ``history`` seconds of its motion (the start
pose and twist of every constant-twist piece), and :meth:`OmniPlant.pose_at` gives the
pose of any instant in it exactly: a camera that sees the robot ``sensing_delay`` late
looks into this past (fake_odometry), so a delay changed at run time is followed at once.
"""
from __future__ import annotations

import bisect
import collections
import math
from dataclasses import dataclass

from .geometry import Pose2D, integrate_twist, rotate, wrap_angle
from .kinematics import OmniKinematics
from .robot import DEFAULT_ROBOT as _R


@dataclass
class PlantConfig:
    """The defaults are fake_odometry's (the robot description's delay and C)."""

    actuation_delay: float = _R.actuation_delay
    motor_time_constant: float = 0.0
    max_wheel_speed: float = _R.max_wheel_speed   # rad/s, motors clip here
    traction_limit: float = 0.0         # m/s^2, 0 = no slip
    step: float = 0.001                 # s, sub-step when lag or slip is modelled
    motor_timeout: float = _R.motor_timeout      # s; a setpoint older than this is dropped and the
                                        # wheels stop, as motor boards do (0 = never)


class OmniPlant:
    def __init__(self, config: PlantConfig, kinematics: OmniKinematics,
                 pose: Pose2D = Pose2D(), t0: float = 0.0, history: float = 0.0):
        self.config = config
        self.kinematics = kinematics
        self.pose = pose
        self.t = t0
        self.history = history
        #: (start time, start pose, body twist) of each piece of constant twist
        self._pieces: collections.deque = collections.deque()
        self._t0, self._start = t0, pose
        self._effect_times: list[float] = []   # when each setpoint reaches the wheels
        self._setpoints: list[tuple[float, float, float]] = []
        self._target = (0.0, 0.0, 0.0)          # setpoint currently in effect
        self._expiry = math.inf                 # when the motor boards' watchdog drops it
        self._wheels = (0.0, 0.0, 0.0)          # actual wheel speeds
        self._v_world = (0.0, 0.0)              # actual linear velocity (slip model)

    @property
    def body_twist(self) -> tuple[float, float, float]:
        return self.kinematics.forward(self._wheels)

    def command(self, t_applied: float, wheels, t_received: float = -math.inf) -> None:
        """Setpoints put on the bus at ``t_applied`` (s) and received by the motor boards
        at ``t_received``: they act at ``t_applied + actuation_delay``, or on receipt if
        they came later than that (a board cannot act on a setpoint it has not got). Two
        plants given the same arguments stay identical whatever their own clocks."""
        c = self.config.max_wheel_speed
        sp = tuple(max(-c, min(c, float(v))) for v in wheels)
        te = max(t_applied + self.config.actuation_delay, t_received)
        i = bisect.bisect_right(self._effect_times, te)
        self._effect_times.insert(i, te)
        self._setpoints.insert(i, sp)

    def advance_to(self, t: float) -> Pose2D:
        while self.t < t:
            if self._effect_times and self._effect_times[0] <= self.t:
                te = self._effect_times.pop(0)
                self._target = self._setpoints.pop(0)
                if self.config.motor_timeout > 0.0:
                    self._expiry = te + self.config.motor_timeout
                if not self._substepping:
                    self._wheels = self._target
                continue
            if self._expiry <= self.t:     # no new setpoint in time: the boards stop
                self._expiry = math.inf
                self._target = (0.0, 0.0, 0.0)
                if not self._substepping:
                    self._wheels = self._target
                continue
            end = min(t, self._expiry)
            if self._effect_times:
                end = min(end, self._effect_times[0])
            self._run(end - self.t)
            self.t = end
        return self.pose

    @property
    def _substepping(self) -> bool:
        return self.config.motor_time_constant > 0.0 or self.config.traction_limit > 0.0

    def _record(self, twist, t: float | None = None) -> None:
        if self.history <= 0.0:
            return
        t = self.t if t is None else t
        self._pieces.append((t, self.pose, twist))
        while len(self._pieces) > 1 and self._pieces[1][0] < t - self.history:
            self._pieces.popleft()

    def pose_at(self, t: float) -> tuple[Pose2D, tuple[float, float, float]]:
        """(pose, body twist) at an instant of the kept past (``history`` s) up to
        :attr:`t`; ValueError before it."""
        if t > self.t + 1e-9:
            raise ValueError(f'{t} is in the plant\'s future (now {self.t})')
        if t < self._t0:     # before the simulation: the robot stood at its start
            return self._start, (0.0, 0.0, 0.0)
        if not self._pieces:
            return self.pose, self.body_twist     # no motion recorded yet
        if t < self._pieces[0][0] - 1e-9:
            raise ValueError(f'{t} is older than the history kept ({self.history} s)')
        i = bisect.bisect_right([p[0] for p in self._pieces], t) - 1
        i = max(i, 0)
        t0, pose, (vx, vy, w) = self._pieces[i]
        return integrate_twist(pose, vx, vy, w, max(0.0, t - t0)), (vx, vy, w)

    def _run(self, duration: float) -> None:
        if not self._substepping:
            vx, vy, w = self.kinematics.forward(self._wheels)
            self._record((vx, vy, w))
            self.pose = integrate_twist(self.pose, vx, vy, w, duration)
            return
        cfg = self.config
        n = max(1, math.ceil(duration / cfg.step - 1e-9))
        h = duration / n
        for k in range(n):
            if cfg.motor_time_constant > 0.0:
                # exact first-order step; the pose uses the mean wheel speed over it
                tau = cfg.motor_time_constant
                a = 1.0 - math.exp(-h / tau)
                m = 1.0 - tau / h * a
                mean = tuple(c + m * (s - c) for c, s in zip(self._wheels, self._target))
                self._wheels = tuple(c + a * (s - c) for c, s in zip(self._wheels, self._target))
            else:
                self._wheels = mean = self._target
            vx, vy, w = self.kinematics.forward(mean)
            self._record((vx, vy, w), self.t + k * h)
            if cfg.traction_limit > 0.0:
                th_mid = self.pose.theta + 0.5 * w * h
                cmd_wx, cmd_wy = rotate(vx, vy, th_mid)
                dx, dy = cmd_wx - self._v_world[0], cmd_wy - self._v_world[1]
                dv = math.hypot(dx, dy)
                lim = cfg.traction_limit * h
                if dv > lim:
                    self._v_world = (self._v_world[0] + dx * lim / dv, self._v_world[1] + dy * lim / dv)
                else:
                    self._v_world = (cmd_wx, cmd_wy)
                p = self.pose
                self.pose = Pose2D(p.x + self._v_world[0] * h, p.y + self._v_world[1] * h,
                                   wrap_angle(p.theta + w * h))
            else:
                self.pose = integrate_twist(self.pose, vx, vy, w, h)
