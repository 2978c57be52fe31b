"""A time-stamped motion plan (:class:`MotionPlan`), the limits a plan may use, and how
HWcomm samples it (:func:`body_command`). The planner that makes plans is
:mod:`cambada_motion.core.motion_plan`.

The plan: samples at instants after ``t0``, the instant (wheel time: setpoints on the bus
at t move the wheels from t + d_a) its first sample is in effect; velocities in odom
(m/s, rad/s), heading in odom. Between samples the velocity is linear (the acceleration
is piecewise constant, as the limiter's), and after the last sample the plan commands
rest.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass

from .geometry import rotate, wrap_angle


@dataclass(frozen=True)
class MotionPlan:
    """Velocity over the floor and heading against time (see the module doc)."""

    t0: float                    # s: the instant the first sample is in effect at the wheels
    times: tuple[float, ...]     # s after t0, increasing, the first 0
    vx: tuple[float, ...]        # m/s, odom
    vy: tuple[float, ...]
    w: tuple[float, ...]         # rad/s
    theta: tuple[float, ...]     # rad, odom heading (unwrapped along the plan)
    x: tuple[float, ...] = ()    # m, odom position (for display; HWcomm does not need it)
    y: tuple[float, ...] = ()
    accel_fraction: float = 1.0  # the translation's share of a_max (plan_motion's frame)
    via: float | None = None     # rad: the cruise heading it turns to first, if any

    @property
    def duration(self) -> float:
        return self.times[-1] if self.times else 0.0

    def _where(self, t: float) -> tuple[int, int, float] | None:
        tau = t - self.t0
        ts = self.times
        if not ts or tau < 0.0 or tau > ts[-1]:
            return None
        j = min(bisect.bisect_right(ts, tau), len(ts) - 1)
        i = max(j - 1, 0)
        span = ts[j] - ts[i]
        return i, j, ((tau - ts[i]) / span if span > 0.0 else 0.0)

    def sample(self, t: float) -> tuple[float, float, float] | None:
        """(vx, vy, w) in odom at instant ``t`` (linear between samples); None before t0
        or after the end (the plan then commands rest)."""
        k = self._where(t)
        if k is None:
            return None
        i, j, f = k
        return (self.vx[i] + f * (self.vx[j] - self.vx[i]),
                self.vy[i] + f * (self.vy[j] - self.vy[i]),
                self.w[i] + f * (self.w[j] - self.w[i]))

    def interpolate(self, values: tuple[float, ...], t: float) -> float:
        """One value per sample (e.g. :meth:`heading_steps`) at instant ``t``, linear
        between samples; the first before t0, the last after the end."""
        k = self._where(t)
        if k is None:
            return values[0] if t < self.t0 else values[-1]
        i, j, f = k
        return values[i] + f * (values[j] - values[i])

    @property
    def end(self) -> float:
        """The instant (wheel time) after which the plan commands rest."""
        return self.t0 + self.duration

    def state(self, t: float) -> tuple[float, float, float, float, float, float] | None:
        """(x, y, theta, vx, vy, w) in odom at instant ``t``, linear between samples (the
        position is quadratic there: off by at most a_max h^2 / 8, 0.04 mm at 10 ms);
        None outside the plan or without positions."""
        k = self._where(t)
        if k is None or not self.x:
            return None
        i, j, f = k
        return tuple(s[i] + f * (s[j] - s[i])
                     for s in (self.x, self.y, self.theta, self.vx, self.vy, self.w))

    def since(self, t: float, dx: float = 0.0, dy: float = 0.0,
              dtheta: float = 0.0) -> 'MotionPlan':
        """The rest of the plan from ``t`` (its new t0; needs ``t0 <= t <= end``), its
        own samples after t, shifted by (dx, dy, dtheta): what is sent again while the
        robot follows it, corrected by how far the prediction is off it."""
        tau = t - self.t0
        first = bisect.bisect_right(self.times, tau)
        s = self.state(t)
        if s is None:
            raise ValueError('since(): t outside the plan, or a plan without positions')
        pick = lambda seq, k, off=0.0: (s[k] + off,) + tuple(v + off for v in seq[first:])  # noqa: E731
        return MotionPlan(t, (0.0,) + tuple(v - tau for v in self.times[first:]),
                          pick(self.vx, 3), pick(self.vy, 4), pick(self.w, 5),
                          pick(self.theta, 2, dtheta), pick(self.x, 0, dx),
                          pick(self.y, 1, dy), self.accel_fraction, self.via)

    def heading_steps(self) -> tuple[float, ...]:
        """rad, per sample: how far the heading has stepped since t0 beyond the rotation
        of ``w`` (linear between samples, so its integral is the trapezoid's), wrapped
        (headings may come wrapped, as from a message). Zero along a plan of one piece; a
        correction spliced in with the robot's heading (:meth:`moved`) steps it."""
        out, turned = [0.0], 0.0
        for k in range(1, len(self.times)):
            turned += 0.5 * (self.w[k] + self.w[k - 1]) * (self.times[k] - self.times[k - 1])
            out.append(wrap_angle(self.theta[k] - self.theta[0] - turned))
        return tuple(out)

    def moved(self, dx: float, dy: float, dtheta: float,
              about: tuple[float, float]) -> 'MotionPlan':
        """The plan as a robot drives it whose pose is (dx, dy, dtheta) off it at the
        point ``about``: turned by dtheta about that point, velocities with it, then
        shifted by (dx, dy). HWcomm turns the plan's velocities into base_link by the
        heading it believes, the plan's, so a robot dtheta off in heading drives them
        turned by dtheta."""
        ax, ay = about
        rel = [rotate(x - ax, y - ay, dtheta) for x, y in zip(self.x, self.y)]
        vel = [rotate(vx, vy, dtheta) for vx, vy in zip(self.vx, self.vy)]
        return MotionPlan(self.t0, self.times, tuple(v[0] for v in vel),
                          tuple(v[1] for v in vel), self.w,
                          tuple(v + dtheta for v in self.theta),
                          tuple(ax + dx + r[0] for r in rel), tuple(ay + dy + r[1] for r in rel),
                          self.accel_fraction, self.via)

    def spliced(self, then: 'MotionPlan') -> 'MotionPlan':
        """This plan until ``then`` starts (then.t0 > t0), then ``then``."""
        cut = bisect.bisect_left(self.times, then.t0 - self.t0 - 1e-9)
        off = then.t0 - self.t0
        pick = lambda a, b: tuple(a[:cut]) + tuple(b)   # noqa: E731
        return MotionPlan(self.t0, tuple(self.times[:cut]) + tuple(v + off for v in then.times),
                          pick(self.vx, then.vx), pick(self.vy, then.vy), pick(self.w, then.w),
                          pick(self.theta, then.theta), pick(self.x, then.x),
                          pick(self.y, then.y), then.accel_fraction, then.via)

    def decimated(self, every: int, horizon: float) -> 'MotionPlan':
        """Every ``every``-th sample up to ``horizon`` s, and the last one if within it:
        what goes on the wire (linear interpolation in between loses little)."""
        idx = [k for k in range(0, len(self.times), every) if self.times[k] <= horizon]
        last = len(self.times) - 1
        if self.times[last] <= horizon and idx[-1] != last:
            idx.append(last)
        pick = lambda seq: tuple(seq[k] for k in idx) if seq else ()   # noqa: E731
        return MotionPlan(self.t0, pick(self.times), pick(self.vx), pick(self.vy),
                          pick(self.w), pick(self.theta), pick(self.x), pick(self.y),
                          self.accel_fraction, self.via)


@dataclass(frozen=True)
class PlanLimits:
    """What the plan may use: the hwcomm/robot limits themselves."""

    linear_accel: float          # a_max, m/s^2 (over the floor)
    angular_accel: float         # rad/s^2
    max_speed: float             # m/s: a cap on |v| (the fastest direction: C r / cos 30)
    max_angular_speed: float     # rad/s
    max_wheel_speed: float       # C, rad/s


def body_command(plan: MotionPlan, t: float, heading: float) -> tuple[float, float, float]:
    """The plan's velocity at ``t`` in base_link for the robot at ``heading`` (rest after
    the plan's end)."""
    s = plan.sample(t)
    if s is None:
        return 0.0, 0.0, 0.0
    bx, by = rotate(s[0], s[1], -heading)
    return bx, by, s[2]
