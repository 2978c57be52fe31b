"""hwcomm: the low-level communication handler (paper §2.1–§2.3).

Takes ``cmd_vel`` (from the agent, Nav2 or teleop); every ``cycle_period``, and at once
when a fresh command arrives (``cycle_on_cmd``: the period then restarts from that cycle,
so every cycle's setpoints hold for the period their chord-arc compensation assumes; a
second command within the period waits for the next cycle, so at most two CAN frames go
out per period), runs one
:class:`~cambada_motion.core.hwcomm_cycle.HwcommCycle` (limiter, chord-arc compensation,
kinematics, saturation), sends the wheel setpoints as a CAN frame (layout in
``config/cambada_wheels.dbc``) and publishes them on ``wheel_setpoints``, and publishes the
executed body twist on ``cmd_vel_executed`` for the agent's predictor.

Safety (docs/safety.md): a non-finite or absurd ``cmd_vel`` is refused, counted and
logged (throttled), and the last good command ages into the watchdog; when ``cmd_vel``
goes stale (``cmd_timeout``) it decelerates to zero through the limiter; ``emergency_stop``
true sends zero at once until false. CAN sends never block the cycle
(:class:`~cambada_motion.can.WheelBus`); on exit it sends motors-off. Diagnostics on
``/diagnostics`` once a second.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from sensor_msgs.msg import JointState

import msg_defs
from msg_defs.conversions import to_sec, to_stamp, trajectory_to_plan

from ..can import WheelBus, WheelFrameCodec
from ..core.cycle_monitor import CycleMonitor, LatencyWindow
from ..core.hwcomm_cycle import LIMITER_FRAMES, HwcommConfig, HwcommCycle, config_error
from ..core.limiters import LIMITERS
from ..core.motion_plan import MotionPlan
from ..core.validation import Rejections, check_twist
from ..process import main_for, set_thread_priority
from ..throttle import ThrottledLog
from ..share import package_share_file
from .background_publisher import BackgroundPublisher, PublishingThread
from .diagnostics import diagnostic
from .lockstep import LOCKSTEP, LockstepNode
from .params import (FRAME_PREFIX, Param, ParamSet, apply_scheduling, check_geometry, frames_of,
                     robot_from, robot_params)

#: The robot's quantities (the config's /** section) first, then hwcomm's own.
PARAMS = robot_params('wheel_angles', 'robot_radius', 'wheel_radius', 'max_wheel_speed',
                      'max_linear_accel', 'max_angular_accel', 'actuation_delay',
                      'motor_timeout', 'limiter_frame') + (
    FRAME_PREFIX, LOCKSTEP,
    Param('cycle_period', 0.01, 'HWcomm cycle, s; one CAN frame per cycle; also the dt '
          'of chord-arc compensation and of the acceleration limits', lo=0.001, hi=0.5),
    Param('cycle_on_cmd', True, 'Also run a cycle as soon as a fresh cmd_vel arrives and '
          'restart the period there (at most one such cycle per period), so a command '
          'reaches the bus without waiting for the next tick; false = the fixed-rate loop'),
    Param('limiter', 'direction_priority', 'Acceleration limiter: classic (paper §2.2, '
          'Fig. 5) or direction_priority (paper §3.1, Fig. 7)', choices=tuple(LIMITERS)),
    Param('chord_arc', True, 'Chord-arc compensation (paper §2.1)'),
    Param('saturation_scaling', True, 'Scale all setpoints by C/|S| on saturation (paper '
          '§2.3); false = each wheel clips on its own'),
    Param('cmd_timeout', 0.5, 'cmd_vel older than this is stale: decelerate to zero '
          'through the limiter (the dead-agent watchdog), s', lo=0.01, hi=10.0),
    Param('max_cmd_linear_speed', 10.0, 'cmd_vel faster than this is absurd and refused '
          '(merely fast ones are limited and saturated), m/s', lo=0.1, hi=1000.0),
    Param('max_cmd_angular_speed', 50.0, 'cmd_vel turning faster than this is refused, rad/s',
          lo=0.1, hi=10000.0),
    Param('cmd_vel_stamped', False, 'Take cmd_vel as geometry_msgs/TwistStamped (Nav2 with '
          'enable_stamped_cmd_vel, teleop stamped:=true) instead of Twist', read_only=True),
    Param('thread_priority', 50, 'SCHED_FIFO priority (1-99) of this process\'s threads, '
          'so that other work on the computer cannot delay the 100 Hz cycle, as '
          'ros2_control\'s thread_priority; 0 = the normal scheduler. Needs root, '
          'CAP_SYS_NICE or an rtprio limit; without them a WARN and the normal scheduler; '
          'per computer (-p thread_priority:=0)', lo=0, hi=99, read_only=True, per_robot=True),
    Param('can_interface', 'virtual', 'python-can interface (socketcan on a robot); per '
          'robot: give it with -p or a robot params file (not in the package config)',
          read_only=True, per_robot=True),
    Param('can_channel', 'cambada_motion', 'python-can channel (can0 on a robot); per robot',
          read_only=True, per_robot=True),
    Param('can_bitrate', 500000, 'CAN bitrate, bit/s; per robot', lo=10000, hi=1000000,
          read_only=True, per_robot=True),
    Param('can_dbc', '', 'DBC file of the setpoint frame ("" = the installed '
          'config/cambada_wheels.dbc)', read_only=True),
    Param('can_log_file', '', 'Also write every frame sent to this file (.log candump, '
          '.asc, .blf, .csv); "" = off; per run', read_only=True, per_robot=True),
    Param('can_send_timeout', 0.005, 'Longest wait of one CAN send (in the writer thread, '
          'never in the cycle), s', lo=0.0, hi=0.1, read_only=True),
    Param('can_reopen_after', 10, 'Consecutive failed sends after which the bus is closed '
          'and reopened (once a second until it works)', lo=1, hi=10000, read_only=True),
)


def _check(values: dict) -> str | None:
    """The combination check: usable wheel geometry, and settings the cycle can run."""
    return check_geometry(values) or config_error(hwcomm_config(values),
                                                  robot_from(values).kinematics())


def hwcomm_config(values: dict) -> HwcommConfig:
    """One HWcomm cycle's settings from the node's parameter values."""
    robot = robot_from(values)
    return HwcommConfig(
        cycle_period=values['cycle_period'], limiter=values['limiter'],
        limiter_frame=robot.limiter_frame, max_linear_accel=robot.max_linear_accel,
        max_angular_accel=robot.max_angular_accel, chord_arc=values['chord_arc'],
        saturation_scaling=values['saturation_scaling'],
        max_wheel_speed=robot.max_wheel_speed, cmd_timeout=values['cmd_timeout'],
        actuation_delay=robot.actuation_delay, motor_timeout=robot.motor_timeout)


class HwcommNode(LockstepNode):
    def __init__(self):
        super().__init__('hwcomm')
        self.log = ThrottledLog(self.get_logger())
        self.params = ParamSet(self, PARAMS, check=_check, on_change=self._configure)
        self.setup_lockstep(self.params['lockstep'])
        self.frames = frames_of(self, self.params.values)
        self.cycle: HwcommCycle | None = None
        self._timer = None
        self.monitor = CycleMonitor(self.params['cycle_period'])
        self._configure(set())
        self.bus: WheelBus | None = None
        self._bus_error = ''
        self._can_state = ''
        self._open_bus()
        self._priority = apply_scheduling(self, 'thread_priority', self.params['thread_priority'],
                                          set_thread_priority, 'threads')
        # Every topic of hwcomm is written by a thread of its own: a middleware write that
        # waits (333 ms, see background_publisher) must not hold up the CAN frames, not
        # even the diagnostics' once a second.
        self._publishing = PublishingThread('hwcomm_publishing')
        inline = self.lockstep     # in lockstep the simulated clock waits for a write
        self._wheel_pub = BackgroundPublisher(msg_defs.WHEEL_SETPOINTS.publisher(self),
                                              self._publishing, inline=inline)
        self._exec_pub = BackgroundPublisher(msg_defs.CMD_VEL_EXECUTED.publisher(self),
                                             self._publishing, inline=inline)
        self._diag_pub = BackgroundPublisher(msg_defs.DIAGNOSTICS.publisher(self),
                                             self._publishing, capacity=10, inline=inline)
        cmd = msg_defs.CMD_VEL_STAMPED if self.params['cmd_vel_stamped'] else msg_defs.CMD_VEL
        self._cmd_sub = cmd.subscription(self, self._on_cmd_vel)
        self._cmd_type = cmd.type_name
        self._mismatched: set[str] = set()
        msg_defs.EMERGENCY_STOP.subscription(self, self._on_emergency_stop)
        msg_defs.MOTION_PLAN.subscription(self, self._on_plan)
        self._plans_received = 0
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(1.0, lambda: self.bus is None and self._open_bus())
        self._last = None
        self._extra_since_tick = False
        self._start_timer = None        # a plan's first cycle (_cycle_at)
        self.rejections = Rejections()
        self._received = 0
        self.cmd_latency = LatencyWindow()
        self._saturated = 0
        self._limited = 0

    def _open_bus(self) -> None:
        """Loads the DBC and starts the CAN writer; the bus itself is (re)opened by the
        writer (:class:`WheelBus`) until it works. A bad DBC is reported and retried."""
        p = self.params
        dbc = p['can_dbc'] or package_share_file('config', 'cambada_wheels.dbc')
        if self._bus_error == '':   # the first attempt: say which bus, so a wrong one shows
            self.get_logger().info(
                f"CAN bus: interface {p['can_interface']}, channel {p['can_channel']}, "
                f"{p['can_bitrate']} bit/s, frames from {dbc}"
                + (' (virtual: no motor boards; only a simulated robot moves)'
                   if p['can_interface'] == 'virtual' else ''))
        try:
            self.bus = WheelBus(WheelFrameCodec(dbc), p['can_interface'], p['can_channel'],
                                p['can_bitrate'], p['can_log_file'],
                                send_timeout=p['can_send_timeout'],
                                reopen_after=p['can_reopen_after'])
        except Exception as exc:   # cantools / file errors
            err = f'CAN frame definition {dbc} unusable: {exc}'
            if err != self._bus_error:
                self.get_logger().error(err + '; retrying every second')
            self._bus_error = err
            return
        self._bus_error = ''

    def _configure(self, changed: set) -> None:
        p = self.params
        cfg, kin = hwcomm_config(p.values), robot_from(p.values).kinematics()
        if self.cycle is None:
            self.cycle = HwcommCycle(cfg, kin)
        else:   # keep the motion state: the limiter must not see a jump
            self.cycle.reconfigure(cfg, kin)
        if self._timer is None or 'cycle_period' in changed:
            self._restart_timer()
            self.monitor.period = p['cycle_period']

    def _restart_timer(self) -> None:
        """A new regular timer, one period from now. (Timer.reset() would do, but under the
        CAN-fault drill's load a reset racing the timer's own expiry now and then lost a
        whole tick: the cycle interval's p99 was 19-20 ms in three of four runs with
        reset(), 11.3-11.6 ms in four with a new timer.)"""
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(self.params['cycle_period'], self._on_timer)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, topic: str, reason: str) -> None:
        self.rejections.add(topic, reason)
        self.log.warning(f'reject {topic}', f'{reason}: message ignored')

    def _on_cmd_vel(self, msg) -> None:
        stamp = None
        if isinstance(msg, TwistStamped):
            stamp = to_sec(msg.header.stamp)
            self.cmd_latency.add(self._now() - stamp)
            msg = msg.twist
        v = (msg.linear.x, msg.linear.y, msg.angular.z)
        p = self.params
        err = check_twist(msg_defs.CMD_VEL.name, *v, p['max_cmd_linear_speed'],
                          p['max_cmd_angular_speed'])
        if err:
            self._reject(msg_defs.CMD_VEL.name, err)
            return
        self._received += 1
        if self.cycle.set_command(*v, self._now(), stamp=stamp):
            self._extra_cycle()

    def _extra_cycle(self) -> None:
        """A fresh input: a cycle at once (cycle_on_cmd), at most one per period."""
        if self.params['cycle_on_cmd'] and not self._extra_since_tick:
            self._extra_since_tick = True
            self._step()
            self._restart_timer()   # the next cycle one whole period after this one

    def _on_plan(self, msg) -> None:
        """A motion plan (the agent's time_optimal): checked, then the newest input; a
        cycle at once, as for a fresh cmd_vel."""
        topic = msg_defs.MOTION_PLAN.name
        if self.cycle.emergency_stop:
            return            # as a cmd_vel then: not taken, and not an error
        frame = msg.header.frame_id
        if frame and frame != self.frames.odom:
            self._reject(topic, f'{topic}: frame {frame!r} is not {self.frames.odom!r}')
            return
        try:
            f = trajectory_to_plan(msg)
        except ValueError as exc:
            self._reject(topic, f'{topic}: {exc}')
            return
        p = self.params
        fast = max((abs(complex(a, b)) for a, b in zip(f['vx'], f['vy'])), default=0.0)
        turn = max((abs(v) for v in f['w']), default=0.0)
        if fast > p['max_cmd_linear_speed'] or turn > p['max_cmd_angular_speed']:
            self._reject(topic, f'{topic}: a velocity beyond max_cmd_linear_speed / '
                                f'max_cmd_angular_speed ({fast:.3g} m/s, {turn:.3g} rad/s)')
            return
        plan = MotionPlan(f['t0'], tuple(f['times']), tuple(f['vx']), tuple(f['vy']),
                          tuple(f['w']), tuple(f['theta']), tuple(f['x']), tuple(f['y']))
        err = self.cycle.set_plan(plan, self._now())
        if err:
            self._reject(topic, f'{topic}: {err}')
            return
        self._plans_received += 1
        if not self.cycle.plan_changed:
            return            # the plan in effect, sent again: the cycle goes on as it is
        wait = plan.t0 - self.cycle.config.actuation_delay - self._now()
        if self.params['cycle_on_cmd'] and 0.0 < wait < self.params['cycle_period']:
            self._cycle_at(wait)
        else:
            self._extra_cycle()

    def _cycle_at(self, wait: float) -> None:
        """A plan that starts within the period: its first cycle exactly then, when its
        first hold begins at the wheels (d_a later), and the period from there; the robot
        waits for the next regular cycle otherwise, up to a period."""
        if self._start_timer is not None:
            self.destroy_timer(self._start_timer)

        def start():
            self.destroy_timer(self._start_timer)
            self._start_timer = None
            self._extra_since_tick = True
            self._step()
            self._restart_timer()
        self._start_timer = self.create_timer(wait, start)

    def _on_emergency_stop(self, msg) -> None:
        active = bool(msg.data)
        engaged = active and not self.cycle.emergency_stop
        if engaged:
            self.get_logger().error('emergency stop: zero setpoints until released')
        elif not active and self.cycle.emergency_stop:
            self.get_logger().info('emergency stop released: waiting for a fresh cmd_vel')
        self.cycle.set_emergency_stop(active)
        if engaged:           # zero on the bus now, not at the next cycle (up to a period)
            self._step()
            self._restart_timer()

    def _on_timer(self) -> None:
        self._extra_since_tick = False
        self._step()

    def _step(self) -> None:
        start = self.work_time()
        now = self._now()
        # Setpoints that cannot reach the motors: the boards stop the wheels, so zero is
        # what is executed, and the robot restarts from rest once the bus works again.
        cut_off = self.bus is None or not self.bus.delivering()
        pauses = self.cycle.pauses
        out = self.cycle.step(now, hold_zero=cut_off)
        if self.cycle.pauses != pauses:
            self.log.warning('pause', 'no cycle for motor_timeout or longer: the motor boards '
                             'have stopped the wheels; starting again from rest')
        stamp = to_stamp(now)
        t_cycle = self.work_time()
        if self.bus is not None:
            self.bus.submit(out.setpoints, now)
            if self.lockstep:    # sent before the round ends: no frame is ever superseded
                self.bus.flush()
        t_bus = self.work_time()
        js = JointState()
        js.header.stamp = stamp
        js.header.frame_id = self.frames.base
        js.name = list(msg_defs.WHEEL_JOINTS)
        js.velocity = [float(v) for v in out.setpoints]
        self._wheel_pub.publish(js)
        ex = TwistStamped()
        ex.header.stamp = stamp
        ex.header.frame_id = self.frames.base
        ex.twist.linear.x, ex.twist.linear.y, ex.twist.angular.z = out.executed
        self._exec_pub.publish(ex)
        self._last = out
        self._saturated += out.saturation_factor < 1.0
        self._limited += out.limited
        end = self.work_time()
        if self.monitor.record(start, end) and end - start > self.monitor.period:
            self.log.warning('overrun', lambda: (
                f'cycle overran its period: {1e3 * (end - start):.1f} ms of work (cycle '
                f'{1e3 * (t_cycle - start):.1f}, CAN submit {1e3 * (t_bus - t_cycle):.1f}, '
                f'publishing {1e3 * (end - t_bus):.1f})'))

    def _log_can_state(self, bus: WheelBus) -> None:
        """Logs each change of the CAN state (checked once a second)."""
        err = '' if bus.healthy else bus.last_error or 'bus not open'
        if err != self._can_state:
            if err:
                self.get_logger().error(f'{err} (send errors so far: {bus.send_errors}; '
                                        'retrying, the cycle goes on)')
            else:
                self.get_logger().info(f'CAN bus {bus.describe} working')
            self._can_state = err

    def _publish_diagnostics(self) -> None:
        out, bus = self._last, self.bus
        if bus is not None:
            self._log_can_state(bus)
        timing = self.monitor.window()
        values = {'cycle_rate_hz': f"{timing['rate_hz']:.1f}",
                  'cycle_period_s': self.params['cycle_period'],
                  'cycle_on_cmd': self.params['cycle_on_cmd'],
                  'cycle_max_interval_ms': f"{timing['max_interval_ms']:.1f}",
                  'cycle_max_work_ms': f"{timing['max_work_ms']:.2f}",
                  'cycles': timing['cycles'], 'overruns': timing['overruns'],
                  'scheduling': self._priority,
                  **self._publishing_stats(),
                  'cmd_vel_received': self._received,
                  'motion_plans_received': self._plans_received,
                  'rejected_motion_plan': self.rejections.counts[msg_defs.MOTION_PLAN.name],
                  'command_source': self.cycle.source,
                  'rejected_cmd_vel': self.rejections.counts[msg_defs.CMD_VEL.name],
                  'last_rejection': self.rejections.last.get(msg_defs.CMD_VEL.name, ''),
                  'watchdog': ('emergency_stop' if self.cycle.emergency_stop
                               else 'can_fault_hold_zero' if out is not None and out.stopped
                               else 'stale' if out is None or out.stale else 'fresh'),
                  'limiter': self.params['limiter'], 'limited_cycles': self._limited,
                  'saturated_cycles': self._saturated,
                  'can_frames_sent': bus.frames_sent if bus else 0,
                  'can_frames_dropped': bus.frames_dropped if bus else 0,
                  'can_send_errors': bus.send_errors if bus else 0,
                  'can_reopens': bus.reopens if bus else 0,
                  'can_frames_clamped': bus.clamped if bus else 0,
                  'can_interface': self.params['can_interface'],
                  'can_channel': self.params['can_channel']}
        lat = self.cmd_latency.window()
        if lat['count']:     # stamped cmd_vel only
            values.update(cmd_vel_latency_median_ms=f"{lat['median_ms']:.3f}",
                          cmd_vel_latency_p99_ms=f"{lat['p99_ms']:.3f}")
        if out is not None:
            values['saturation_factor'] = f'{out.saturation_factor:.3f}'
        if self._bus_error:
            level, text = DiagnosticStatus.ERROR, f'CAN: {self._bus_error}'
        elif bus is not None and not bus.healthy:
            level, text = DiagnosticStatus.ERROR, f'CAN: {bus.last_error}'
        elif self.cycle.emergency_stop:
            level, text = DiagnosticStatus.WARN, 'emergency stop: holding zero'
        elif (others := self._other_type_publishers()):
            level, text = DiagnosticStatus.WARN, (
                f'cmd_vel of the other type ignored: {", ".join(others)}; hwcomm takes '
                f'{self._cmd_type}')
        elif self.params['can_interface'] == 'virtual' and not self._simulated_robot():
            level, text = DiagnosticStatus.WARN, (
                'CAN interface virtual and no simulated robot (fake_odometry) listening: '
                'nothing moves; set can_interface and can_channel for the robot')
        elif out is None or out.stale:
            level, text = DiagnosticStatus.WARN, 'no fresh cmd_vel: braking to / holding zero'
        elif timing['late']:
            level, text = DiagnosticStatus.WARN, f"{timing['late']} late control cycles"
        elif out.saturation_factor < 1.0:
            level, text = DiagnosticStatus.OK, 'saturated: scaled'
        elif not any(out.executed):
            level, text = DiagnosticStatus.OK, 'at rest: commanded zero'
        else:
            level, text = DiagnosticStatus.OK, 'driving'
        self._diag_pub.publish(diagnostic(self, level, text, values))

    def _other_type_publishers(self) -> list[str]:
        """Publishers on cmd_vel of the other type (Twist vs TwistStamped): DDS never
        delivers their messages here. Each is logged once."""
        out = []
        for i in self.get_publishers_info_by_topic(self._cmd_sub.topic_name):
            if i.topic_type != self._cmd_type:
                who = f'{i.node_namespace.rstrip("/")}/{i.node_name} ({i.topic_type})'
                out.append(who)
                if who not in self._mismatched:
                    self._mismatched.add(who)
                    self.get_logger().warning(
                        f'{who} publishes {self._cmd_sub.topic_name}, but hwcomm takes '
                        f'{self._cmd_type} (cmd_vel_stamped: {self.params["cmd_vel_stamped"]}): '
                        'its commands never arrive; set cmd_vel_stamped to match')
        return out

    def _simulated_robot(self) -> bool:
        """A simulated robot (fake_odometry) subscribes to this hwcomm's wheel setpoints."""
        return any(i.node_name == 'fake_odometry' for i in
                   self.get_subscriptions_info_by_topic(self._wheel_pub.publisher.topic_name))

    def _publishing_stats(self) -> dict:
        """hwcomm's topics over the last window: the longest middleware write (ms; the
        cycle did not wait for it), the most messages queued, and messages dropped."""
        st = [p.stats() for p in (self._wheel_pub, self._exec_pub, self._diag_pub)]
        return {'publish_in_background': self._wheel_pub.in_background,
                'publish_max_write_ms': f"{max(s['max_write_ms'] for s in st):.1f}",
                'publish_max_queued': max(s['max_queued'] for s in st),
                'publish_dropped': sum(s['dropped'] for s in st),
                'publish_failed': sum(s['failed'] for s in st)}

    def close(self) -> None:
        if self.bus is not None:
            self.bus.close(self._now())
        self._publishing.close()


def main(args=None):
    return main_for(HwcommNode, args)


if __name__ == '__main__':
    main()
