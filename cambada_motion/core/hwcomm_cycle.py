"""One HWcomm cycle: desired body twist -> wheel setpoints and the executed twist.

The order, and why:

1. **Hold the command's world direction.** ``cmd_vel`` is expressed in base_link as the
   robot will be when setpoints put on the bus at the command's reference instant take
   effect (the agent predicts that pose: docs/timing.md). The reference
   instant is the command's stamp when it has one, else its arrival. Setpoints put on
   the bus later take effect later, after the robot has turned further, so the linear
   velocity is turned back by the rotation executed since the reference instant. That
   is the only place the wait for this cycle is accounted for; the agent does not add
   it. A command means "this straight line while rotating", as in the paper.
2. **Acceleration limiter** (§2.2 classic or §3.1 direction-priority) against the
   current velocity, the straight-line (chord) velocity of the previous cycle. With
   ``limiter_frame = 'body'`` (the paper) it is compared as it was, in base_link: what
   the wheels (and the motor currents) see, so holding a straight line while rotating
   at w costs w*|v| of the acceleration budget — which is why the classic limiter bends
   the path (Fig. 6) and the direction-priority one slows down to turn (Fig. 8). With
   ``'world'`` it is first turned by the rotation of that cycle, so only the robot's
   real acceleration over the floor is limited. Angular limit beside it.
3. **Chord-arc compensation** (§2.1) of the limited twist.
4. **Kinematics** to wheel setpoints, then **saturation** (§2.3): all velocities are
   scaled by C/|S|. Scaling changes w, and with it the compensation's angle, so the
   scale is found on the *uncompensated* twist (a fixed-point iteration, exact in a few
   steps) and the compensation redone for the scaled w; a last C/|S| guard makes sure
   no setpoint exceeds C. With ``saturation_scaling`` off each wheel clips on its own,
   as bare motors would, and the direction is lost.
5. **Executed twist** = forward kinematics of the final setpoints: the motion the wheels
   really make (post-compensation), fed back to the agent's predictor.
6. **Motor lag lead.** Wheels that follow their setpoints through a first-order lag of
   ``motor_time_constant`` (tau) are sent u = y + (r - y) / (1 - exp(-dt/tau)), where r
   is the setpoint of step 4 carried on by its trend for half a cycle and y the wheel
   speed a model of the lag says the wheels have now: they reach r at the middle of the
   cycle, so that in the mean over it they make r, as wheels without lag would, and the
   executed twist stays what they make. u is clipped to C; near C the wheels approach r
   more slowly.

**A teleop twist** (:meth:`HwcommCycle.set_teleop`) has priority over both, as twist_mux's
priorities would give it: while the newest is at most ``teleop_timeout`` old it is the
desired body twist (through the limiter as any other); after that the agent's input, if
fresh, drives again, else the robot brakes to rest.

**A motion plan** (:class:`~cambada_motion.core.motion_plan.MotionPlan`, the agent's
``time_optimal`` output) replaces step 1 while it is the newest input: each cycle puts on
the bus the plan's velocity over the floor at the middle of the hold these setpoints will
have at the wheels (now + d_a + dt/2: the mean velocity of a hold of a linear profile),
turned into base_link by the heading the plan started from plus the rotation executed
since (the same account of the wait as for ``cmd_vel``), plus the steps of the plan's own
heading until then (:meth:`MotionPlan.heading_steps`: a correction spliced in with the
robot's heading and its velocity turned with it, which HWcomm then commands on without a
step). A late agent cycle thus changes nothing: the plan says when to brake. After its
end it commands rest; a ``cmd_vel`` that arrives later takes over, and a plan that
arrives later takes over from ``cmd_vel``; both age into the stale-command braking alike.

Nothing here knows about ROS; :mod:`cambada_motion.nodes.hwcomm` calls :meth:`step`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .compensation import chord_arc_compensate, chord_velocity
from .geometry import rotate
from .kinematics import OmniKinematics
from .limiters import LIMITERS, angular_limit
from .plan import MotionPlan
from .robot import DEFAULT_ROBOT as _R
from .robot import LIMITER_FRAMES
from .saturation import clip_setpoints, scale_setpoints

#: A command beyond this (m/s, rad/s) is refused even by the core: no robot moves so, and
#: squares of it overflow (the nodes refuse far smaller ones, by parameter).
ABSURD = 1e6


@dataclass
class HwcommConfig:
    """The defaults are hwcomm's (the robot description's limits)."""

    cycle_period: float = 0.01          # s
    limiter: str = 'direction_priority'  # or 'classic'
    limiter_frame: str = _R.limiter_frame            # 'world' or 'body'
    max_linear_accel: float = _R.max_linear_accel    # m/s^2 (a_max)
    max_angular_accel: float = _R.max_angular_accel  # rad/s^2
    chord_arc: bool = True
    saturation_scaling: bool = True
    max_wheel_speed: float = _R.max_wheel_speed      # rad/s (C)
    cmd_timeout: float = 0.5            # s without cmd_vel -> decelerate to zero
    teleop_timeout: float = 0.5         # s a teleop twist keeps priority over the agent's input
    actuation_delay: float = _R.actuation_delay   # s, bus to wheel (d_a): to sample plans
    motor_timeout: float = _R.motor_timeout       # s: the motor boards' setpoint watchdog
    motor_time_constant: float = _R.motor_time_constant   # s: the wheels' lag, led (step 6)


@dataclass(frozen=True)
class CycleOutput:
    setpoints: tuple[float, float, float]   # wheel angular speeds, rad/s
    executed: tuple[float, float, float]    # body twist the wheels make (vx, vy, w)
    saturation_factor: float                # 1 = not saturated
    stale: bool                             # no fresh cmd_vel: decelerating to zero
    limited: bool = False                   # the acceleration limiter changed the command
    stopped: bool = False                   # emergency stop: zero at once


def max_rotation(config: HwcommConfig, kinematics: OmniKinematics) -> float:
    """The fastest rotation the wheels can make, rad/s: C over the largest wheel speed
    of a pure rotation at 1 rad/s (C r / R with equal wheel radii)."""
    return config.max_wheel_speed / max(abs(v) for v in kinematics.inverse(0.0, 0.0, 1.0))


def config_error(config: HwcommConfig, kinematics: OmniKinematics) -> str | None:
    """Why the cycle cannot run with these settings, or None. Chord-arc compensation
    needs |alpha| = |w| dt / 2 < pi/2 for every w the cycle passes it, and the cycle
    passes it at most :func:`max_rotation` (faster rotations are scaled back first)."""
    if config.limiter not in LIMITERS:
        return f'unknown limiter {config.limiter!r}; one of {tuple(LIMITERS)}'
    if config.limiter_frame not in LIMITER_FRAMES:
        return f'unknown limiter_frame {config.limiter_frame!r}; one of {LIMITER_FRAMES}'
    w_max, dt = max_rotation(config, kinematics), config.cycle_period
    if config.chord_arc and w_max * dt / 2.0 >= math.pi / 2.0:
        return (f'cycle_period {dt} s too long for chord-arc compensation: at the largest '
                f'rotation C r / R = {w_max:.3g} rad/s a cycle turns {w_max * dt:.3g} rad, '
                f'which must stay below pi')
    return None


def _same(a, b, tol: float = 1e-9) -> bool:
    """Two plan samples (or None) agree."""
    if a is None or b is None:
        return a is b
    return all(abs(x - y) <= tol for x, y in zip(a, b))


class HwcommCycle:
    def __init__(self, config: HwcommConfig, kinematics: OmniKinematics):
        self.reconfigure(config, kinematics)
        self._cmd: tuple[float, float, float] | None = None
        self._plan: MotionPlan | None = None   # the newest input, when it is a plan
        self._plan_steps: tuple[float, ...] = ()   # its heading_steps()
        self._cmd_time = -math.inf      # arrival (staleness)
        self._teleop: tuple[float, float, float] | None = None
        self._teleop_time = -math.inf
        self._turned_since_cmd = 0.0    # rotation executed since the command's reference
        self._line = (0.0, 0.0)     # limited linear velocity of the last cycle, uncompensated
        self._w = 0.0               # executed angular velocity of the last cycle
        self._last_step: float | None = None
        self.emergency_stop = False
        self.pauses = 0     # cycles after a pause of motor_timeout or more (from rest)
        self.plan_changed = False
        self._wheel_model = (0.0, 0.0, 0.0)  # the lagging wheels' speeds, as modelled
        self._sent = (0.0, 0.0, 0.0)         # the setpoints last put on the bus
        self._target = (0.0, 0.0, 0.0)       # ... and the speeds they were led towards

    def reconfigure(self, config: HwcommConfig, kinematics: OmniKinematics) -> None:
        """New settings; the motion state (current velocity, held command) is kept.
        Raises ValueError for settings the cycle cannot run (:func:`config_error`)."""
        err = config_error(config, kinematics)
        if err:
            raise ValueError(err)
        self.config = config
        self.kinematics = kinematics
        self._limit = LIMITERS[config.limiter]
        self._w_cap = max_rotation(config, kinematics)

    def set_command(self, vx: float, vy: float, w: float, now: float,
                    stamp: float | None = None) -> bool:
        """A new desired body twist, arrived at ``now``; ``stamp`` (optional) is the
        instant its base_link refers to (a TwistStamped's header), else ``now``.

        A non-finite one is refused (False): the last good command stays, and ages into
        the stale-command braking. During an emergency stop every command is refused, and
        so is one beyond ``ABSURD``. A stamp in the future or older than ``cmd_timeout``
        (another clock) is not trusted: the arrival is used."""
        if self.emergency_stop or not all(math.isfinite(v) for v in (vx, vy, w, now)):
            return False
        if math.hypot(vx, vy) > ABSURD or abs(w) > ABSURD:   # would overflow the limiter
            return False
        ref = now
        if stamp is not None and math.isfinite(stamp) and \
                now - self.config.cmd_timeout <= stamp <= now:
            ref = stamp
        self._cmd = (vx, vy, w)
        self._plan = None
        self._cmd_time = now
        # The setpoints in effect since the reference instant turn at the last executed w.
        self._turned_since_cmd = self._w * (now - ref)
        return True

    def set_teleop(self, vx: float, vy: float, w: float, now: float) -> bool:
        """A teleop body twist, arrived at ``now``: it drives for ``teleop_timeout``,
        before the agent's input. Refused (False) as :meth:`set_command` refuses."""
        if self.emergency_stop or not all(math.isfinite(v) for v in (vx, vy, w, now)):
            return False
        if math.hypot(vx, vy) > ABSURD or abs(w) > ABSURD:
            return False
        self._teleop, self._teleop_time = (vx, vy, w), now
        return True

    def teleop_active(self, now: float) -> bool:
        return self._teleop is not None and now - self._teleop_time <= self.config.teleop_timeout

    def set_plan(self, plan: MotionPlan, now: float) -> str | None:
        """A new motion plan, arrived at ``now``; None if taken, else why it is refused
        (the last good input then stays and ages as usual): during an emergency stop, a
        non-finite or absurd value, times not increasing from 0, or a start that is not
        within ``cmd_timeout`` of now (older: stale already; later than d_a + 1 s: another
        clock)."""
        if self.emergency_stop:
            return 'emergency stop engaged'
        n = len(plan.times)
        if n == 0 or not (len(plan.vx) == len(plan.vy) == len(plan.w) == len(plan.theta) == n):
            return 'a plan needs times, velocities and headings of one length (>= 1)'
        values = (plan.t0, now) + plan.times + plan.vx + plan.vy + plan.w + plan.theta
        if not all(math.isfinite(v) for v in values):
            return 'a plan value is not finite'
        if plan.times[0] != 0.0 or any(b <= a for a, b in zip(plan.times, plan.times[1:])):
            return 'plan times must start at 0 and increase'
        if max(max(map(abs, plan.vx)), max(map(abs, plan.vy)), max(map(abs, plan.w))) > ABSURD:
            return 'a plan velocity is absurd'
        ref = plan.t0 - self.config.actuation_delay      # the bus time of its start
        if not now - self.config.cmd_timeout <= ref <= now + 1.0:
            return (f'plan starts {plan.t0 - now:+.3f} s from now: not within '
                    f'[-{self.config.cmd_timeout}, +1] s of this clock')
        old, dt = self._plan, self.config.cycle_period
        t = now + self.config.actuation_delay + 0.5 * dt
        #: False when the plan only repeats the one in effect (the agent sends the plan it
        #: keeps on every frame): the cycle needs no extra run for it
        self.plan_changed = old is None or any(
            not _same(old.sample(tt), plan.sample(tt)) for tt in (t, t + dt, t + 2 * dt))
        self._plan, self._cmd = plan, None
        self._plan_steps = plan.heading_steps()
        self._cmd_time = now
        self._turned_since_cmd = self._w * max(0.0, now - ref)
        return None

    def plan_start_wait(self, now: float) -> float | None:
        """Seconds from ``now`` until the plan in effect must be on the bus (its start
        t0 - d_a): the instant of its first cycle; None without a plan."""
        if self._plan is None:
            return None
        return self._plan.t0 - self.config.actuation_delay - now

    @property
    def source(self) -> str:
        """'plan', 'cmd_vel' or 'none': what the agent's newest input is (a teleop twist
        takes priority while :meth:`teleop_active`)."""
        return 'plan' if self._plan is not None else 'cmd_vel' if self._cmd is not None \
            else 'none'

    def set_emergency_stop(self, active: bool) -> None:
        """Active: every cycle sends zero at once (no limiter) and forgets the command;
        released, the robot starts from rest and waits for a fresh cmd_vel."""
        if active:
            self._cmd, self._plan, self._cmd_time = None, None, -math.inf
            self._teleop, self._teleop_time = None, -math.inf
            self._from_rest()
        self.emergency_stop = active

    def drop_inputs(self) -> None:
        """Forgets every command (cmd_vel, plan, teleop): the cycle brakes to rest through
        the limiter and then holds zero until a fresh one (hwcomm deactivated)."""
        self._cmd, self._plan, self._cmd_time = None, None, -math.inf
        self._teleop, self._teleop_time = None, -math.inf

    def is_stale(self, now: float) -> bool:
        if self.teleop_active(now):
            return False
        return (self._cmd is None and self._plan is None) or \
            now - self._cmd_time > self.config.cmd_timeout

    def _plan_command(self, now: float) -> tuple[float, float, float]:
        """The plan's velocity for the hold that starts at the wheels at now + d_a, in
        base_link as the robot will then be: the plan's first heading + the rotation
        executed since its start was put on the bus + the steps of the plan's heading
        until then (a correction spliced in with the robot's heading; rest after the
        plan's end)."""
        plan = self._plan
        t = now + self.config.actuation_delay + 0.5 * self.config.cycle_period
        s = plan.sample(t)
        if s is None:
            return 0.0, 0.0, 0.0
        step = plan.interpolate(self._plan_steps, t)     # where the velocity is sampled
        bx, by = rotate(s[0], s[1], -(plan.theta[0] + self._turned_since_cmd + step))
        return bx, by, s[2]

    def _wheels_for(self, vx: float, vy: float, w: float) -> tuple[float, float, float]:
        if self.config.chord_arc:
            vx, vy = chord_arc_compensate(vx, vy, w, self.config.cycle_period)
        return self.kinematics.inverse(vx, vy, w)

    def _from_rest(self) -> None:
        """The wheels stand (stopped, or the motor boards stopped them): the limiter
        starts again from rest."""
        self._line, self._w = (0.0, 0.0), 0.0
        self._wheel_model = self._sent = self._target = (0.0, 0.0, 0.0)

    def _lead(self, wheels, held: float) -> tuple[float, float, float]:
        """Step 6: the setpoints that make lagging wheels turn at ``wheels`` in the mean
        over the coming cycle; ``held``: how long the previous setpoints were in effect."""
        tau = self.config.motor_time_constant
        if tau <= 0.0:
            return tuple(wheels)
        dt = self.config.cycle_period
        decay = math.exp(-held / tau)                 # the model's wheels, now
        y = tuple(u + (v - u) * decay for v, u in zip(self._wheel_model, self._sent))
        # the end of the cycle: the setpoints' trend carried on for half a cycle, so
        # that the wheels pass through them at its middle
        ahead = 0.5 * dt / max(held, 0.1 * dt)
        end = tuple(r + (r - p) * ahead for r, p in zip(wheels, self._target))
        reach = 1.0 - math.exp(-dt / tau)             # the part of a step made in dt
        c = self.config.max_wheel_speed
        sent = tuple(max(-c, min(c, v + (e - v) / reach)) for v, e in zip(y, end))
        self._wheel_model, self._sent, self._target = y, sent, tuple(wheels)
        return sent

    def step(self, now: float, hold_zero: bool = False) -> CycleOutput:
        """One cycle at ``now`` (s). ``hold_zero``: the setpoints cannot reach the motors
        (CAN fault), whose boards then stop the wheels: output zero and start again from
        rest (through the limiter) once it clears; the command is kept and ages as usual.
        The same after a pause of the cycle itself of ``motor_timeout`` or more: the
        boards' watchdog has stopped the wheels meanwhile (counted in ``pauses``).

        The setpoints are compensated (chord-arc) for a hold of ``cycle_period``: the
        next cycle must come one period later. A cycle cut short leaves the arc off the
        line by about |v| h w (dt - h) / 2 (held h of dt), so a caller that runs an extra
        cycle (on a command's arrival) restarts its period there."""
        cfg = self.config
        dt = cfg.cycle_period
        # How long the previous setpoints really were in effect (a late cycle held them
        # longer): the past rotation and the acceleration budget use it; the coming cycle
        # is assumed to last dt (chord-arc).
        gap = dt if self._last_step is None else max(now - self._last_step, 0.0)
        elapsed = min(gap, 5 * dt)
        self._last_step = now
        if cfg.motor_timeout > 0.0 and gap >= cfg.motor_timeout:
            # No setpoint for that long (the process paused, e.g. in the middleware): the
            # motor boards' watchdog has stopped the wheels. Start again from rest, as
            # after a CAN fault, not from the velocity of before the pause.
            self._from_rest()
            elapsed = dt
            self.pauses += 1
        if self.emergency_stop or hold_zero:
            self._from_rest()
            return CycleOutput((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, self.is_stale(now),
                               False, True)
        stale = self.is_stale(now)
        if self._cmd is not None or self._plan is not None:
            self._turned_since_cmd += self._w * min(elapsed, max(0.0, now - self._cmd_time))
        if stale:
            des = (0.0, 0.0, 0.0)
        elif self.teleop_active(now):
            des = self._teleop
        else:
            if self._plan is not None:
                des = self._plan_command(now)
            else:
                cx, cy = rotate(self._cmd[0], self._cmd[1], -self._turned_since_cmd)
                des = (cx, cy, self._cmd[2])

        v_cur = self._line
        if cfg.limiter_frame == 'world':
            v_cur = rotate(v_cur[0], v_cur[1], -self._w * elapsed)
        vx, vy = self._limit(v_cur, (des[0], des[1]), cfg.max_linear_accel * elapsed)
        w = angular_limit(self._w, des[2], cfg.max_angular_accel * elapsed)

        # A rotation faster than the wheels can make (a large angular acceleration budget
        # over a long cycle) is scaled back with the whole command before compensation:
        # saturation would scale it at least as far, and chord-arc stays defined.
        k_max = min(1.0, self._w_cap / abs(w)) if w else 1.0
        k = k_max
        wheels = self._wheels_for(k * vx, k * vy, k * w)
        c = cfg.max_wheel_speed
        if cfg.saturation_scaling:
            for _ in range(6):   # converges in 2-3 steps: chord-arc is nearly linear in k
                s = max(abs(v) for v in wheels)
                if s <= c and (k == k_max or s >= c * (1.0 - 1e-9)):
                    break
                k = min(k_max, k * c / s)
                wheels = self._wheels_for(k * vx, k * vy, k * w)
            wheels, guard = scale_setpoints(wheels, c)
            k *= guard
        else:
            wheels = clip_setpoints(wheels, c)

        executed = self.kinematics.forward(wheels)
        sent = self._lead(wheels, gap)
        self._w = executed[2]
        # The limiter's memory: the velocity it produced, as executed (after saturation),
        # i.e. the executed twist with the compensation undone.
        if cfg.chord_arc:
            self._line = chord_velocity(executed[0], executed[1], executed[2], dt)
        else:
            self._line = (executed[0], executed[1])
        limited = (abs(vx - des[0]) + abs(vy - des[1]) + abs(w - des[2])) > 1e-9
        return CycleOutput(sent, executed, k, stale, limited)
