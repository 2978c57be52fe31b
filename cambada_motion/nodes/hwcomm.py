"""hwcomm: the low-level communication handler (paper §2.1–§2.3).

Takes ``cmd_vel`` (the agent, Nav2, teleop) or the agent's ``motion_plan``, and
``cmd_vel_teleop`` before both (twist_mux's priorities: core/hwcomm_cycle.py); every
``cycle_period``, and at once on a fresh command (``cycle_on_cmd``: the period restarts
there, so at most two CAN frames go out per period), runs one
:class:`~cambada_motion.core.hwcomm_cycle.HwcommCycle` (limiter, chord-arc compensation,
kinematics, saturation, motor lag lead), sends the wheel setpoints as a CAN frame
(``config/cambada_wheels.dbc``) and on ``wheel_setpoints``, and the executed body twist
on ``cmd_vel_executed`` for the agent's predictor. Beside it: :mod:`.hwcomm_params`,
:mod:`.hwcomm_inputs`, :mod:`.hwcomm_diagnostics`. Safety (docs/safety.md): bad commands
are refused, a stale one brakes to zero through the limiter, ``emergency_stop`` holds
zero, CAN sends never block the cycle, and motors-off goes out on exit.
"""
from __future__ import annotations

from geometry_msgs.msg import TwistStamped
from rclpy.lifecycle import LifecycleNodeMixin
from sensor_msgs.msg import JointState

import msg_defs
from msg_defs.conversions import to_sec, to_stamp

from ..can import WheelBus, WheelFrameCodec
from ..core.cycle_monitor import CycleMonitor, LatencyWindow
from ..core.hwcomm_cycle import HwcommCycle
from ..core.validation import Rejections, check_twist
from ..process import main_for, set_thread_priority
from ..share import package_share_file
from ..throttle import ThrottledLog
from .background_publisher import BackgroundPublisher, PublishingThread
from .diagnostics import diagnostic
from .hwcomm_diagnostics import hwcomm_status, log_can_state
from .hwcomm_inputs import read_plan
from .hwcomm_lifecycle import HwcommLifecycle
from .hwcomm_params import PARAMS, check_values, hwcomm_config
from .lockstep import LockstepNode
from .params import ParamSet, apply_scheduling, frames_of, robot_from

__all__ = ['HwcommNode', 'PARAMS', 'main']


class HwcommNode(HwcommLifecycle, LifecycleNodeMixin, LockstepNode):
    """A managed node (:mod:`.hwcomm_lifecycle`)."""

    def __init__(self):
        LockstepNode.__init__(self, msg_defs.HWCOMM_NODE)
        self.log = ThrottledLog(self.get_logger())
        self.params = ParamSet(self, PARAMS, check=check_values, on_change=self._configure)
        self.setup_lockstep(self.params['lockstep'])
        self.frames = frames_of(self, self.params.values)
        self.cycle: HwcommCycle | None = None
        self._timer = None
        self.monitor = CycleMonitor(self.params['cycle_period'])
        self._configure(set())
        self.bus: WheelBus | None = None
        self.bus_error = ''
        self._can_state = ''
        self.scheduling = apply_scheduling(self, 'thread_priority', self.params['thread_priority'],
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
        teleop = msg_defs.CMD_VEL_TELEOP_STAMPED if self.params['cmd_vel_stamped'] \
            else msg_defs.CMD_VEL_TELEOP
        teleop.subscription(self, lambda m: self._on_cmd_vel(m, teleop=True))
        self.cmd_type = cmd.type_name
        self._mismatched: set[str] = set()
        msg_defs.EMERGENCY_STOP.subscription(self, self._on_emergency_stop)
        msg_defs.MOTION_PLAN.subscription(self, self._on_plan)
        self.topic_writers = (self._wheel_pub, self._exec_pub, self._diag_pub)
        self.create_timer(1.0, self._publish_diagnostics)
        self.create_timer(1.0, lambda: self.bus is None and self.lifecycle in (
            'inactive', 'active') and self._open_bus())
        self.last_output = None
        self._extra_since_tick = False
        self._start_timer = None        # a plan's first cycle (_cycle_at)
        self.rejections = Rejections()
        self.counts_seen = dict(cmd_vel=0, cmd_vel_teleop=0, plans=0, saturated=0, limited=0)
        self.cmd_latency = LatencyWindow()
        LifecycleNodeMixin.__init__(self)
        self.start_life(self.params['autostart'])

    def _open_bus(self) -> None:
        """Loads the DBC and starts the CAN writer; the bus itself is (re)opened by the
        writer (:class:`WheelBus`) until it works. A bad DBC is reported and retried."""
        p = self.params
        dbc = p['can_dbc'] or package_share_file('config', 'cambada_wheels.dbc')
        if self.bus_error == '':   # the first attempt: say which bus, so a wrong one shows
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
            if err != self.bus_error:
                self.get_logger().error(err + '; retrying every second')
            self.bus_error = err
            return
        self.bus_error = ''

    def _configure(self, changed: set) -> None:
        p = self.params
        cfg, kin = hwcomm_config(p.values), robot_from(p.values).kinematics()
        if self.cycle is None:
            self.cycle = HwcommCycle(cfg, kin)
        else:   # keep the motion state: the limiter must not see a jump
            self.cycle.reconfigure(cfg, kin)
        if self._timer is not None and 'cycle_period' in changed:   # running (activated)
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

    def _on_cmd_vel(self, msg, teleop: bool = False) -> None:
        """cmd_vel (the agent, Nav2), or with ``teleop`` cmd_vel_teleop (its priority:
        core/hwcomm_cycle.py)."""
        stamp, topic = None, (msg_defs.CMD_VEL_TELEOP if teleop else msg_defs.CMD_VEL).name
        if not self.taking_commands:
            return                    # not active (lifecycle): refused, as in diagnostics
        if isinstance(msg, TwistStamped):
            stamp = to_sec(msg.header.stamp)
            self.cmd_latency.add(self._now() - stamp)
            msg = msg.twist
        v = (msg.linear.x, msg.linear.y, msg.angular.z)
        p = self.params
        err = check_twist(topic, *v, p['max_cmd_linear_speed'], p['max_cmd_angular_speed'])
        if err:
            self._reject(topic, err)
            return
        self.counts_seen[topic] += 1
        if self.cycle.set_teleop(*v, self._now()) if teleop else \
                self.cycle.set_command(*v, self._now(), stamp=stamp):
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
        if self.cycle.emergency_stop or not self.taking_commands:
            return            # as a cmd_vel then: not taken, and not an error
        p = self.params
        plan = read_plan(msg, self.frames.odom, p['max_cmd_linear_speed'],
                         p['max_cmd_angular_speed'])
        err = plan if isinstance(plan, str) else self.cycle.set_plan(plan, self._now())
        if err:
            self._reject(topic, err if isinstance(plan, str) else f'{topic}: {err}')
            return
        self.counts_seen['plans'] += 1
        if not self.cycle.plan_changed:
            return            # the plan in effect, sent again: the cycle goes on as it is
        wait = self.cycle.plan_start_wait(self._now())
        if p['cycle_on_cmd'] and 0.0 < wait < p['cycle_period']:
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
        if engaged and self._timer is not None:   # zero on the bus now, not in a period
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
        js = JointState(name=list(msg_defs.WHEEL_JOINTS))
        js.header.stamp, js.header.frame_id = stamp, self.frames.base
        js.velocity = [float(v) for v in out.setpoints]
        self._wheel_pub.publish(js)
        ex = TwistStamped()
        ex.header.stamp, ex.header.frame_id = stamp, self.frames.base
        ex.twist.linear.x, ex.twist.linear.y, ex.twist.angular.z = out.executed
        if self.publishing_executed:      # not while inactive and at rest (lifecycle)
            self._exec_pub.publish(ex)
        self.last_output = out
        self.counts_seen['saturated'] += out.saturation_factor < 1.0
        self.counts_seen['limited'] += out.limited
        end = self.work_time()
        if self.monitor.record(start, end) and end - start > self.monitor.period:
            self.log.warning('overrun', lambda: (
                f'cycle overran its period: {1e3 * (end - start):.1f} ms of work (cycle '
                f'{1e3 * (t_cycle - start):.1f}, CAN submit {1e3 * (t_bus - t_cycle):.1f}, '
                f'publishing {1e3 * (end - t_bus):.1f})'))

    def _publish_diagnostics(self) -> None:
        if self.bus is not None:
            log_can_state(self, self.bus)
        self._diag_pub.publish(diagnostic(self, *hwcomm_status(self)))

    def other_type_publishers(self) -> list[str]:
        """Publishers on cmd_vel of the other type (Twist vs TwistStamped): DDS never
        delivers their messages here. Each is logged once."""
        out = []
        for i in self.get_publishers_info_by_topic(self._cmd_sub.topic_name):
            if i.topic_type != self.cmd_type:
                who = f'{i.node_namespace.rstrip("/")}/{i.node_name} ({i.topic_type})'
                out.append(who)
                if who not in self._mismatched:
                    self._mismatched.add(who)
                    self.get_logger().warning(
                        f'{who} publishes {self._cmd_sub.topic_name}, but hwcomm takes '
                        f'{self.cmd_type} (cmd_vel_stamped: {self.params["cmd_vel_stamped"]}): '
                        'its commands never arrive; set cmd_vel_stamped to match')
        return out

    def close(self) -> None:
        if self.bus is not None:
            self.bus.close(self._now())
        self._publishing.close()


def main(args=None):
    return main_for(HwcommNode, args)


if __name__ == '__main__':
    main()
