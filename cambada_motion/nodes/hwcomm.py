"""hwcomm: the low-level communication handler (paper §2.1–§2.3).

Takes ``cmd_vel`` (from the agent, Nav2 or teleop); every ``cycle_period`` runs one
:class:`~cambada_motion.core.hwcomm_cycle.HwcommCycle` (limiter, chord-arc compensation,
kinematics, saturation), sends the wheel setpoints as a CAN frame (layout in
``config/cambada_wheels.dbc``) and publishes them on ``wheel_setpoints``, and publishes the
executed body twist on ``cmd_vel_executed`` for the agent's predictor. If ``cmd_vel``
goes stale it decelerates to zero through the limiter. On exit it sends motors-off.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

import msg_defs as T

from ..can import WheelBus, WheelFrameCodec
from ..core.hwcomm_cycle import LIMITER_FRAMES, HwcommConfig, HwcommCycle
from ..core.limiters import LIMITERS
from .common import (GEOMETRY_PARAMS, Param, ParamSet, check_geometry, diagnostic,
                     kinematics_from, main_for, package_share_file, to_stamp)

PARAMS = GEOMETRY_PARAMS + (
    Param('cycle_period', 0.01, 'HWcomm cycle, s; one CAN frame per cycle; also the dt '
          'of chord-arc compensation and of the acceleration limits', lo=0.001, hi=0.5),
    Param('limiter', 'direction_priority', 'Acceleration limiter: classic (paper §2.2, '
          'Fig. 5) or direction_priority (paper §3.1, Fig. 7)', choices=tuple(LIMITERS)),
    Param('limiter_frame', 'body', 'body = limit the change of the base_link velocity, '
          'as the paper (what the wheels feel); world = limit the acceleration over the '
          'floor, turning the previous velocity by the executed rotation',
          choices=LIMITER_FRAMES),
    Param('max_linear_accel', 3.0, 'a_max, m/s^2', lo=0.01, hi=100.0),
    Param('max_angular_accel', 10.0, 'Angular acceleration limit, rad/s^2', lo=0.01, hi=1000.0),
    Param('chord_arc', True, 'Chord-arc compensation (paper §2.1)'),
    Param('saturation_scaling', True, 'Scale all setpoints by C/|S| on saturation (paper '
          '§2.3); false = each wheel clips on its own'),
    Param('max_wheel_speed', 44.0, 'Saturation value C of the wheel setpoints, rad/s',
          lo=0.1, hi=1000.0),
    Param('cmd_timeout', 0.5, 'cmd_vel older than this is stale: decelerate to zero, s',
          lo=0.01, hi=10.0),
    Param('cmd_vel_stamped', False, 'Take cmd_vel as geometry_msgs/TwistStamped (Nav2 with '
          'enable_stamped_cmd_vel, teleop stamped:=true) instead of Twist', read_only=True),
    Param('can_interface', 'virtual', 'python-can interface (socketcan on a robot)',
          read_only=True),
    Param('can_channel', 'cambada_motion', 'python-can channel (can0 on a robot)',
          read_only=True),
    Param('can_bitrate', 500000, 'CAN bitrate, bit/s', lo=10000, hi=1000000, read_only=True),
    Param('can_dbc', '', 'DBC file of the setpoint frame ("" = the installed '
          'config/cambada_wheels.dbc)', read_only=True),
    Param('can_log_file', '', 'Also write every frame sent to this file (.log candump, '
          '.asc, .blf, .csv); "" = off', read_only=True),
)


def _check(values: dict) -> str | None:
    err = check_geometry(values)
    if err:
        return err
    # Chord-arc needs |alpha| = |w| dt / 2 < pi/2 for every w the wheels can make.
    kin = kinematics_from(values)
    w_max = values['max_wheel_speed'] * kin.wheel_radius / kin.robot_radius
    if w_max * values['cycle_period'] / 2.0 >= math.pi / 2.0:
        return 'cycle_period too long for chord-arc compensation at the largest rotation'
    return None


class HwcommNode(Node):
    def __init__(self):
        super().__init__('hwcomm')
        self.params = ParamSet(self, PARAMS, check=_check, on_change=self._configure)
        self.cycle: HwcommCycle | None = None
        self._timer = None
        self._configure(set())
        self.bus: WheelBus | None = None
        self._bus_error = ''
        self._open_bus()
        self._wheel_pub = T.WHEEL_SETPOINTS.publisher(self)
        self._exec_pub = T.CMD_VEL_EXECUTED.publisher(self)
        self._diag_pub = T.DIAGNOSTICS.publisher(self)
        cmd = T.CMD_VEL_STAMPED if self.params['cmd_vel_stamped'] else T.CMD_VEL
        cmd.subscription(self, self._on_cmd_vel)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(1.0, lambda: self.bus is None and self._open_bus())
        self._last = None
        self._rejected = 0

    def _open_bus(self) -> None:
        """Opens the CAN bus; on failure logs why, reports it and retries every second."""
        p = self.params
        dbc = p['can_dbc'] or package_share_file('config', 'cambada_wheels.dbc')
        try:
            self.bus = WheelBus(WheelFrameCodec(dbc), p['can_interface'], p['can_channel'],
                                p['can_bitrate'], p['can_log_file'])
        except Exception as exc:   # python-can raises many kinds (OSError, CanError, ...)
            err = f'CAN bus {p["can_interface"]}/{p["can_channel"]} (DBC {dbc}) unavailable: {exc}'
            if err != self._bus_error:
                self.get_logger().error(err + '; retrying every second')
            self._bus_error = err
            return
        if self._bus_error:
            self.get_logger().info('CAN bus open')
        self._bus_error = ''

    def _configure(self, changed: set) -> None:
        p = self.params
        cfg = HwcommConfig(
            cycle_period=p['cycle_period'], limiter=p['limiter'],
            limiter_frame=p['limiter_frame'], max_linear_accel=p['max_linear_accel'],
            max_angular_accel=p['max_angular_accel'], chord_arc=p['chord_arc'],
            saturation_scaling=p['saturation_scaling'], max_wheel_speed=p['max_wheel_speed'],
            cmd_timeout=p['cmd_timeout'])
        if self.cycle is None:
            self.cycle = HwcommCycle(cfg, kinematics_from(p.values))
        else:   # keep the motion state: the limiter must not see a jump
            self.cycle.reconfigure(cfg, kinematics_from(p.values))
        if self._timer is None or 'cycle_period' in changed:
            if self._timer is not None:
                self.destroy_timer(self._timer)
            self._timer = self.create_timer(p['cycle_period'], self._step)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_cmd_vel(self, msg) -> None:
        if isinstance(msg, TwistStamped):
            msg = msg.twist
        v = (msg.linear.x, msg.linear.y, msg.angular.z)
        if not all(math.isfinite(x) for x in v):
            self._rejected += 1
            self.get_logger().error(f'cmd_vel {v} is not finite: ignored',
                                    throttle_duration_sec=1.0)
            return
        self.cycle.set_command(*v, self._now())

    def _step(self) -> None:
        now = self._now()
        out = self.cycle.step(now)
        stamp = to_stamp(now)
        if self.bus is not None:
            err = self.bus.send(out.setpoints, now)
            if err and err != self._bus_error:
                self.get_logger().error(f'CAN send failed: {err}')
            self._bus_error = err or ''
        js = JointState()
        js.header.stamp = stamp
        js.header.frame_id = T.BASE_FRAME
        js.name = list(T.WHEEL_JOINTS)
        js.velocity = [float(v) for v in out.setpoints]
        self._wheel_pub.publish(js)
        ex = TwistStamped()
        ex.header.stamp = stamp
        ex.header.frame_id = T.BASE_FRAME
        ex.twist.linear.x, ex.twist.linear.y, ex.twist.angular.z = out.executed
        self._exec_pub.publish(ex)
        self._last = out

    def _publish_diagnostics(self) -> None:
        out = self._last
        values = {'frames_sent': self.bus.frames_sent if self.bus else 0,
                  'frames_clamped': self.bus.clamped if self.bus else 0,
                  'rejected_cmd_vel': self._rejected, 'limiter': self.params['limiter']}
        if out is not None:
            values.update(saturation_factor=f'{out.saturation_factor:.3f}', stale=out.stale)
        if self._bus_error:
            level, text = DiagnosticStatus.ERROR, f'CAN: {self._bus_error}'
        elif out is None or out.stale:
            level, text = DiagnosticStatus.WARN, 'no fresh cmd_vel: holding zero'
        elif out.saturation_factor < 1.0:
            level, text = DiagnosticStatus.OK, 'saturated: scaled'
        else:
            level, text = DiagnosticStatus.OK, 'driving'
        self._diag_pub.publish(diagnostic(self, level, text, values))

    def close(self) -> None:
        if self.bus is not None:
            self.bus.close(self._now())


def main(args=None):
    return main_for(HwcommNode, args)


if __name__ == '__main__':
    main()
