"""agent: the pose controller with the delay predictor (paper §2 and §3).

On each ``odom`` message (``control_trigger: odom``, as the paper's agent runs on each
vision frame) or every ``control_period`` (``timer``) it predicts the pose for the instant
its command takes effect, from the executed commands on ``cmd_vel_executed``, and
publishes the controller's twist on ``cmd_vel`` (or time_optimal's ``motion_plan``) and
that pose on ``predicted_pose``; goals come on ``goal_pose``. The timing model is stated
once, in :mod:`cambada_motion.core.agent_cycle`. Beside this adapter: its parameters
(:mod:`.agent_params`), input checks (:mod:`.agent_inputs`), worker processes
(:mod:`.agent_workers`), TF intake (:mod:`.tf_intake`) and diagnostics
(:mod:`.agent_diagnostics`). Safety: docs/safety.md.
"""
from __future__ import annotations

import msg_defs
from msg_defs.conversions import body_twist, odom_to_tf, plan_to_trajectory, pose_stamped

from ..core.agent_cycle import FALLBACK_DELAY, AgentCycle
from ..core.controller import DEPRECATED_STRATEGIES, PoseController
from ..core.cycle_monitor import CycleMonitor, LatencyWindow
from ..core.online_delay import OnlineDelayConfig, OnlineDelayEstimator, slow_enough
from ..core.validation import Rejections
from ..process import main_for, set_executor_priority
from ..throttle import ThrottledLog
from .agent_adapt import adapt, hwcomm_accel, hwcomm_lag
from .agent_diagnostics import agent_status
from .agent_goals import GoalIntake
from .agent_inputs import read_executed, read_odom
from .agent_params import PARAMS, controller_config, cycle_settings
from .agent_workers import PLAN_WORKER_NICE, DelayWorker, PlanOptimizerWorker
from .diagnostics import diagnostic
from .lockstep import LockstepNode
from .params import ParamSet, apply_middleware_priority, apply_scheduling, frames_of, robot_from
from .tf_intake import TfIntake

__all__ = ['AgentNode', 'PARAMS', 'main']


class AgentNode(LockstepNode):
    #: motion_plan carries every this-many samples of the plan (10 ms apart): 20 ms
    PLAN_DECIMATION = 2

    def __init__(self):
        super().__init__('agent')
        self.log = ThrottledLog(self.get_logger())
        self.monitor = CycleMonitor(0.04)
        self.core: AgentCycle | None = None
        self.params = ParamSet(self, PARAMS, on_change=self._configure)
        self.setup_lockstep(self.params['lockstep'])
        self.optimizer = PlanOptimizerWorker(self.lockstep, self.log, self.hold)
        self.delay_worker = DelayWorker(self.lockstep, self.log)
        self.scheduling = apply_middleware_priority(self, self.params['middleware_priority'])
        control = apply_scheduling(self, 'control_priority', self.params['control_priority'],
                                   set_executor_priority, 'the control thread', 'control ')
        self.scheduling = f'{self.scheduling}; {control}'
        if control.startswith('control SCHED_FIFO'):
            self.optimizer.nice = PLAN_WORKER_NICE['fifo']
        self.sensing_in_use = self.params['sensing_delay']
        r = robot_from(self.params.values)
        self.delay = OnlineDelayEstimator(
            OnlineDelayConfig(window=self.params['delay_window'],
                              adapt_rate=self.params['delay_adapt_rate'],
                              adapt_significance=self.params['delay_adapt_significance']),
            r.delay, r.motor_time_constant, r.max_linear_accel)
        self.hwcomm_lag = hwcomm_lag(self, r.motor_time_constant)
        self.hwcomm_accel = hwcomm_accel(self, r.max_linear_accel)
        self._configure(set())
        self._cmd_topic = msg_defs.CMD_VEL_STAMPED if self.params['cmd_vel_stamped'] \
            else msg_defs.CMD_VEL
        self._cmd_pub = self._cmd_topic.publisher(self)
        self._plan_pub = msg_defs.MOTION_PLAN.publisher(self)
        self._pred_pub = msg_defs.PREDICTED_POSE.publisher(self)
        self._diag_pub = msg_defs.DIAGNOSTICS.publisher(self)
        msg_defs.ODOM.subscription(self, self._on_odom)
        self.goals = GoalIntake(self)      # goal_pose and navigate_to_pose
        # raw: read from the bytes, not built as message objects (agent_inputs)
        msg_defs.CMD_VEL_EXECUTED.subscription(self, self._on_executed, raw=True)
        msg_defs.EMERGENCY_STOP.subscription(self, self._on_emergency_stop)
        self.frames = frames_of(self, self.params.values)
        self.tf = TfIntake(self, self.frames.odom, self._reject)
        self._tf_pub = msg_defs.TF.publisher(self) if self.params['publish_tf'] else None
        self._timer = self.create_timer(self._timer_period(), self._on_timer)
        self._last_cycle: float | None = None
        self.create_timer(1.0, lambda: self._diag_pub.publish(
            diagnostic(self, *agent_status(self, self._now()))))
        self._delay_tick: float | None = None
        self._adapt_due: float | None = None   # s of adapt waiting for a slow robot
        self.create_timer(1.0, self._on_delay_timer)
        self._odom_received_at: float | None = None
        self.counts_seen = dict(odom=0, goal=0, executed=0, out_of_order=0, plans_sent=0,
                                predicted_cycles=0)   # cycles on the prediction alone
        self.rejections = Rejections()
        self.executed_latency = LatencyWindow()

    def _configure(self, changed: set) -> None:
        p = self.params
        if 'sensing_delay' in changed:
            self.sensing_in_use = p['sensing_delay']
        if p['strategy'] in DEPRECATED_STRATEGIES:
            self.get_logger().warning(
                f"strategy {p['strategy']!r} is deprecated (it is the same as "
                f"{DEPRECATED_STRATEGIES[p['strategy']]!r}, which replaces it in the next release)")
        # plans leave hwcomm the headroom to lead the lag in use (learned, or declared) and
        # keep within the acceleration its limiter allows (the floor's traction, learned)
        self.plan_lag = self.hwcomm_lag.sent
        self.plan_accel = min(self.hwcomm_accel.sent, p['max_linear_accel'])
        controller = PoseController(controller_config(dict(
            p.values, motor_time_constant=self.plan_lag, max_linear_accel=self.plan_accel)))
        settings = dict(cycle_settings(p.values, controller), refiner=self.optimizer.
                        for_controller(controller, p.values, self.get_logger()))
        if self.core is None:
            self.core = AgentCycle(clock=self._now, **settings)
        else:   # keep what was learned across a reconfiguration
            self.core.reconfigure(**settings)
        self.monitor.period = p['control_period']
        if p['delay_estimation'] != 'off':
            self.delay_worker.start()
        if changed & {'control_period', 'control_trigger'}:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(self._timer_period(), self._on_timer)

    def _timer_period(self) -> float:
        """timer: the control period; odom: the fallback's, FALLBACK_DELAY periods, restarted
        by every cycle, so that it fires only while frames are missing."""
        p = self.params
        return p['control_period'] * (1.0 if p['control_trigger'] == 'timer' else FALLBACK_DELAY)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, topic: str, reason: str) -> None:
        self.rejections.add(topic, reason)
        self.log.warning(f'reject {topic}', f'{reason}: message ignored')

    # --- inputs ---------------------------------------------------------------------------
    def _on_odom(self, msg) -> None:
        got = read_odom(msg, self.frames.odom, self.params['max_coordinate'])
        if isinstance(got, str):
            self._reject(msg_defs.ODOM.name, got)
            return
        pose, stamp, std_xy, std_yaw = got
        now = self._now()
        t_sensed = stamp if self.params['use_odom_stamps'] else now - self.sensing_in_use
        if not self.core.on_pose(pose, t_sensed, std_xy, std_yaw):
            self.counts_seen['out_of_order'] += 1
            self.log.warning('odom_order', 'odom not newer than the last one (out of order '
                             'or duplicated): ignored')
            return
        self.counts_seen['odom'] += 1
        self._odom_received_at = now
        if self.params['delay_estimation'] != 'off':
            self.delay.add_pose(now, stamp, pose.x, pose.y, pose.theta)
        if self._tf_pub is not None:
            msg.header.frame_id, msg.child_frame_id = self.frames.odom, self.frames.base
            self._tf_pub.publish(odom_to_tf(msg))
        if self.params['control_trigger'] == 'odom':
            self._cycle()

    def _on_emergency_stop(self, msg) -> None:
        active = bool(msg.data)
        if active == self.core.emergency_stop:
            return
        dropped = self.core.set_emergency_stop(active)
        log = self.get_logger()
        if active:
            self._last_cycle = None
            self.goals.on_emergency_stop()
            what = (f'goal x={dropped.x:.3f} y={dropped.y:.3f} yaw={dropped.theta:.3f} dropped'
                    if dropped is not None else 'no goal to drop')
            log.error(f'emergency stop: {what}; goals are refused until the release')
        else:
            log.info('emergency stop released: idle until a new goal')

    def _on_executed(self, data: bytes) -> None:
        p = self.params
        cmd = read_executed(data, p['max_cmd_linear_speed'], p['max_cmd_angular_speed'])
        if isinstance(cmd, str):
            self._reject(msg_defs.CMD_VEL_EXECUTED.name, cmd)
            return
        self.executed_latency.add(self._now() - cmd.stamp)
        resets = self.core.resets
        if self.core.on_executed(cmd):
            self.counts_seen['executed'] += 1
            if self.core.resets != resets:     # hwcomm restarted: a gap in the commands
                self.delay.clear_commands()
            if self.params['delay_estimation'] != 'off':
                self.delay.add_command(cmd.stamp, cmd.vx, cmd.vy, cmd.w, self.hwcomm_lag.sent)
        else:
            self.counts_seen['out_of_order'] += 1

    # --- the delay measured while driving (core/online_delay.py) ---------------------------
    def _on_delay_timer(self) -> None:
        """Once a second: the worker's estimate collected and the next asked for; with
        adapt, the delay, the motor lag and the acceleration limit in use moved toward it
        (agent_adapt.py)."""
        p = self.params
        now = self._now()
        dt = 0.0 if self._delay_tick is None else now - self._delay_tick
        self._delay_tick = now
        if p['delay_estimation'] == 'off':
            return
        self.delay_worker.tick(self.delay)
        if p['delay_estimation'] == 'adapt':
            self._adapt_due = (self._adapt_due or 0.0) + dt
            self._adapt_if_slow()

    def _adapt_if_slow(self) -> None:
        """adapt for the time it has waited, if the robot is slow enough
        (``adapt_below_speed``; the newest executed command)."""
        if self._adapt_due is None:
            return
        if self.params['delay_estimation'] != 'adapt':
            self._adapt_due = None
            return
        c, p = self.core.history.newest, self.params
        if c is not None and not slow_enough(c.vx, c.vy, c.w, p['robot_radius'],
                                             p['adapt_below_speed']):
            return
        due, self._adapt_due = self._adapt_due, None
        adapt(self, due)

    def close(self) -> None:
        self.goals.close()
        self.delay_worker.close()
        self.optimizer.close()

    # --- the control cycle ----------------------------------------------------------------
    def odom_fresh(self, now: float) -> bool:
        return (self._odom_received_at is not None
                and now - self._odom_received_at <= self.params['odom_timeout'])

    def _on_timer(self) -> None:
        if self.params['control_trigger'] == 'timer':
            self._cycle()
            return
        # odom-triggered: the timer is the fallback, restarted by every cycle. No frame for
        # FALLBACK_DELAY periods (a camera dropout): a cycle on the prediction, which knows
        # every command executed since the last frame; odom silent for odom_timeout: zero.
        now = self._now()
        if self.core.goal is None:
            return
        if not self.odom_fresh(now):
            self._publish_cmd(now, (0.0, 0.0, 0.0))
            self.monitor.restart()     # a silent camera is not a late control cycle
            self._last_cycle = None
        else:
            self.counts_seen['predicted_cycles'] += 1
            self._cycle()

    def _cycle(self) -> None:
        start = self.work_time()
        try:
            self._control(self._now())
        finally:
            self.monitor.record(start, self.work_time())
            if self.params['control_trigger'] == 'odom':
                self._timer.reset()      # the fallback waits for the next missing frame

    def _control(self, now: float) -> None:
        self._adapt_if_slow()          # values waiting for the robot to be slow
        if self.core.goal is None:
            return
        if self.core.feedback_stale(now):   # no hwcomm executing (inactive, gone):
            self.core.reset_history()       # its commands say nothing now; send nothing
            return
        if not self.odom_fresh(now):
            if self.goals.on_odom_stale():
                self.core.set_goal(None)
            self._publish_cmd(now, (0.0, 0.0, 0.0))
            return
        period = self.params['control_period']
        # the controller's dt: the time since the last cycle (odom frames may come late)
        dt = period if self._last_cycle is None else min(max(now - self._last_cycle, 1e-4),
                                                         3.0 * period)
        self._last_cycle = now
        out = self.core.step(now, dt)
        if out is not None:
            self._pred_pub.publish(pose_stamped(out.t_target, out.predicted.x,
                                                out.predicted.y, out.predicted.theta,
                                                self.frames.odom))
        if self.goals.on_cycle(now, out):          # over: zero once, then quiet
            self.core.set_goal(None)
            self._publish_cmd(now, (0.0, 0.0, 0.0))
            return
        if out is None:
            return
        if out.plan is not None:
            p = out.plan.decimated(self.PLAN_DECIMATION, self.params['plan_horizon'])
            self._plan_pub.publish(plan_to_trajectory(p.t0, p.times, p.x, p.y, p.theta, p.vx,
                                                      p.vy, p.w, self.frames.odom,
                                                      self.frames.base))
            self.counts_seen['plans_sent'] += 1
        else:
            self._publish_cmd(now, out.command)

    def _publish_cmd(self, now: float, twist) -> None:
        self._cmd_pub.publish(body_twist(self._cmd_topic.type, twist, now, self.frames.base))


#: The agent serves an action: rclpy's EventsExecutor (experimental) crashed it there
#: (a segfault in spin_once, right after an action goal was accepted; docs/limits.md)
EXECUTOR = 'single'


def main(args=None):
    return main_for(AgentNode, args, EXECUTOR)


if __name__ == '__main__':
    main()
