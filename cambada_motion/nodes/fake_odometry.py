"""fake_odometry: the simulated robot and camera, with the paper's delay.

Wheel setpoints from ``wheel_setpoints`` reach the simulated wheels ``actuation_delay``
after their stamp (:mod:`cambada_motion.core.plant`). At ``camera_rate`` the pose true
``sensing_delay`` ago is published on ``odom`` (with optional seeded noise), stamped with
the time it was true (``stamp_mode: capture``) or with the publish time (``receive``, a
camera without trustworthy stamps). The true, undelayed pose goes on ``ground_truth``.
Like real motor boards, the simulated wheels stop on their own when no setpoint has
arrived for the robot's ``motor_timeout`` (hwcomm dead).
"""
from __future__ import annotations

import random

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry

import msg_defs
from msg_defs import cdr
from msg_defs.conversions import odom_to_tf, to_stamp, yaw_to_quaternion

from ..core.geometry import Pose2D, wrap_angle
from ..core.cycle_monitor import LatencyWindow
from ..core.dropouts import DropoutSchedule
from ..core.plant import OmniPlant
from ..core.validation import Rejections, check_wheels
from ..process import main_for, set_executor_priority
from ..throttle import ThrottledLog
from .diagnostics import diagnostic
from .fake_odometry_params import (PARAMS, SENSING_DELAY, TRUTH_BACKFILL, check_values,
                                   dropout_config, plant_config)
from .lockstep import LockstepNode
from .params import (ParamSet, apply_middleware_priority, apply_scheduling, frames_of,
                     robot_from)

__all__ = ['FakeOdometryNode', 'PARAMS', 'main']

class FakeOdometryNode(LockstepNode):
    def __init__(self):
        super().__init__('fake_odometry')
        self.log = ThrottledLog(self.get_logger())
        self.params = ParamSet(self, PARAMS, check=check_values)
        p = self.params
        self.setup_lockstep(p['lockstep'])
        self._scheduling = apply_middleware_priority(self, p['middleware_priority'])
        sim = apply_scheduling(self, 'simulation_priority', p['simulation_priority'],
                               set_executor_priority, 'the simulation thread', 'simulation ')
        self._scheduling = f'{self._scheduling}; {sim}'
        self._plant_config = plant_config(p.values)
        self._kinematics = robot_from(p.values).kinematics()
        self._start = Pose2D(p['initial_x'], p['initial_y'], wrap_angle(p['initial_yaw']))
        # The simulated robot; the camera sees its pose of sensing_delay ago (exactly, from
        # the plant's history). Made at the first tick, when the clock (maybe /clock) runs.
        self.truth: OmniPlant | None = None
        self.dropouts: DropoutSchedule | None = None
        self._frames_lost = 0
        self._last_truth: float | None = None      # the last ground_truth sample's time
        self._rng = random.Random(p['noise_seed'])
        self.frames = frames_of(self, p.values)
        self._tf_pub = msg_defs.TF.publisher(self) if p['publish_tf'] else None
        self._odom_pub = msg_defs.ODOM.publisher(self)
        self._truth_pub = msg_defs.GROUND_TRUTH.publisher(self)
        self._diag_pub = msg_defs.DIAGNOSTICS.publisher(self)
        # raw: read from the bytes (msg_defs.cdr), not built as message objects; they come
        # with every hwcomm cycle
        msg_defs.WHEEL_SETPOINTS.subscription(self, self._on_setpoints, raw=True)
        self.create_timer(1.0 / p['camera_rate'], self._camera)
        self._truth_timer = self.create_timer(1.0 / p['ground_truth_rate'], self._ground_truth)
        self.create_timer(1.0, self._publish_diagnostics)
        self._received = 0
        self._last_setpoint_at: float | None = None
        self.rejections = Rejections()
        self.setpoint_latency = LatencyWindow()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _plants(self, now: float) -> bool:
        """Creates the plants once the clock runs; False while it does not (sim time)."""
        if self.truth is None:
            if now <= 0.0:
                return False
            # The camera looks into the robot's past: it keeps as much of it as the
            # largest sensing_delay (settable while running) needs.
            self.truth = OmniPlant(self._plant_config, self._kinematics, self._start, now,
                                   history=SENSING_DELAY.hi + 0.1)
            self.dropouts = DropoutSchedule(dropout_config(self.params.values), now)
        return True

    def _on_setpoints(self, data: bytes) -> None:
        msg = cdr.joint_state(data)
        v = list(msg.velocity)
        name = msg_defs.WHEEL_SETPOINTS.name
        err = check_wheels(f'{name}.velocity', v, 3, 100.0 * self.params['max_wheel_speed'])
        if err is None and msg.name and list(msg.name) != list(msg_defs.WHEEL_JOINTS):
            err = f'{name}.name is {list(msg.name)}, not {list(msg_defs.WHEEL_JOINTS)}'
        if err:
            self.rejections.add(name, err)
            self.log.error('reject', f'{err}: ignored')
            return
        t, now = msg.stamp, self._now()
        self.setpoint_latency.add(now - t)
        if not self._plants(now):
            return
        # It acts on receipt if it came later than its stamp + the actuation delay.
        self.truth.command(t, v, t_received=now)
        self._received += 1
        self._last_setpoint_at = now

    def _odometry(self, pose: Pose2D, twist, t: float) -> Odometry:
        m = Odometry()
        m.header.stamp = to_stamp(t)
        m.header.frame_id = self.frames.odom
        m.child_frame_id = self.frames.base
        m.pose.pose.position.x, m.pose.pose.position.y = pose.x, pose.y
        m.pose.pose.orientation = yaw_to_quaternion(pose.theta)
        m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z = twist
        return m

    def _camera(self) -> None:
        now = self._now()
        if not self._plants(now):
            return
        self._pace_truth()
        t_true = now - self.params['sensing_delay']
        self.truth.advance_to(now)
        if self.dropouts.lost(now):
            self._frames_lost += 1
            return
        pose, twist = self.truth.pose_at(t_true)
        sxy, syaw = self.params['noise_xy_std'], self.params['noise_yaw_std']
        if sxy > 0.0 or syaw > 0.0:
            pose = Pose2D(pose.x + self._rng.gauss(0.0, sxy), pose.y + self._rng.gauss(0.0, sxy),
                          wrap_angle(pose.theta + self._rng.gauss(0.0, syaw)))
        stamp = t_true if self.params['stamp_mode'] == 'capture' else now
        m = self._odometry(pose, twist, stamp)
        cov = [0.0] * 36
        cov[0] = cov[7] = sxy * sxy
        cov[35] = syaw * syaw
        m.pose.covariance = cov
        self._odom_pub.publish(m)
        if self._tf_pub is not None:
            self._tf_pub.publish(odom_to_tf(m))

    def _pace_truth(self) -> None:
        """ground_truth's timer runs only while something subscribes (looked at with each
        camera frame): its ticks cost the node about as much as its setpoints when nobody
        records the truth (a team on one machine). The plant goes on without it: the
        camera and the setpoints advance it."""
        wanted = self._truth_pub.get_subscription_count() > 0
        if wanted and self._truth_timer.is_canceled():
            self._last_truth = None          # a new record: no backfill from before it
            self._truth_timer.reset()
        elif not wanted and not self._truth_timer.is_canceled():
            self._truth_timer.cancel()

    def _ground_truth(self) -> None:
        now = self._now()
        if not self._plants(now):
            return
        pose = self.truth.advance_to(now)
        if self._truth_pub.get_subscription_count() == 0:
            # Nobody records the truth (a team on one machine, a plain demo): the plant
            # goes on, but no message is built or sent (a tenth of this node's work).
            self._last_truth = now
            return
        period = 1.0 / self.params['ground_truth_rate']
        last = self._last_truth
        if last is not None and now - last > 1.5 * period:
            # A late tick (the process paused, e.g. inside the middleware while a node it
            # talked to died): the simulated physics went on meanwhile. Publish the
            # samples it missed too, at their own times (from the plant's history), so
            # the record stays complete.
            if now - last > 0.1:
                self.log.warning('pause', f'simulation paused for {now - last:.3f} s: '
                                 'ground_truth filled in')
            t = max(last + period, now - TRUTH_BACKFILL)
            while t < now - 0.5 * period:
                past, twist = self.truth.pose_at(t)
                self._truth_pub.publish(self._odometry(past, twist, t))
                t += period
        self._truth_pub.publish(self._odometry(pose, self.truth.body_twist, now))
        self._last_truth = now

    def _publish_diagnostics(self) -> None:
        rejected = self.rejections.total
        timeout = self.params['motor_timeout']
        last = self._last_setpoint_at
        silent = last is None or (timeout > 0 and self._now() - last > timeout)
        values = {'setpoints_received': self._received, 'setpoints_rejected': rejected,
                  'last_rejection': '; '.join(self.rejections.last.values()),
                  'motor_watchdog': 'stopped: no setpoints' if silent else 'driving',
                  'scheduling': self._scheduling,
                  'camera_frames_lost': self._frames_lost,
                  'camera_dropouts': 0 if self.dropouts is None else self.dropouts.count}
        lat = self.setpoint_latency.window()
        values.update(setpoint_latency_median_ms=f"{lat['median_ms']:.3f}",
                      setpoint_latency_p99_ms=f"{lat['p99_ms']:.3f}")
        if silent and last is not None:
            level, text = DiagnosticStatus.WARN, 'no wheel setpoints: the wheels have stopped'
        elif rejected:
            level, text = DiagnosticStatus.WARN, 'simulating; some setpoints were refused'
        else:
            level, text = DiagnosticStatus.OK, 'simulating'
        self._diag_pub.publish(diagnostic(self, level, text, values))


def main(args=None):
    return main_for(FakeOdometryNode, args)


if __name__ == '__main__':
    main()
