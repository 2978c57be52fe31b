"""agent: the pose controller with the delay predictor (paper §2 and §3).

Subscribes ``odom`` (the sensed pose), ``goal_pose`` (RViz "2D Goal Pose") and
``cmd_vel_executed`` (HWcomm's feedback); on each odom message (``control_trigger:
odom``, as the paper's agent runs on each vision frame) or every ``control_period``
(``timer``, the fixed-rate loop) it predicts the pose for the instant its command takes
effect and publishes the controller's body twist on ``cmd_vel`` and that pose on
``predicted_pose``. The timing model is stated once, in
:mod:`cambada_motion.core.agent_cycle`.

Safety (docs/safety.md): goals, odometry and executed commands are checked field by
field (:mod:`cambada_motion.core.validation`); a bad one is refused, counted and logged
(throttled), and the agent keeps its last safe behaviour. Out-of-order or duplicated
odom and executed commands are refused by stamp; through a camera dropout it steers on
its prediction, and without odom for ``odom_timeout`` it commands zero; after
``feedback_timeout`` without executed commands (hwcomm down) the predictor's buffer starts
clean. Diagnostics on ``/diagnostics`` once a second.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped

import msg_defs
from msg_defs import cdr
from msg_defs.conversions import (odom_to_tf, plan_to_trajectory, quaternion_to_yaw,
                                  to_sec, to_stamp, yaw_to_quaternion)

from ..core.agent_cycle import FALLBACK_DELAY, AgentCycle
from ..core.controller import (DEFAULT_DECEL_FRACTION, DEPRECATED_STRATEGIES, PLAN_OUTPUTS,
                               STRATEGIES, ControllerConfig, PidGains, PoseController)
from ..core.cycle_monitor import CycleMonitor, LatencyWindow
from ..core.frames import Transform, TransformTree
from ..core.optimal_plan import (OPTIMIZERS, SIMULATED_SOLVE_TIME, OptimizerConfig, Pending,
                                 PlanRefiner, solve_job, warm_up)
from ..core.online_delay import MODES as ONLINE_MODES
from ..core.online_delay import (OnlineDelayConfig, OnlineDelayEstimator, estimate_window,
                                 quick_verdict)
from ..core.geometry import Pose2D, wrap_angle
from ..core.pose_filter import PoseFilterConfig
from ..core.predictor import ExecutedCommand
from ..core.validation import (Rejections, check_frame, check_goal_distance, check_position,
                               check_quaternion, check_twist)
from ..process import die_with_parent, main_for, run_in_background, set_executor_priority
from ..throttle import ThrottledLog
from .diagnostics import diagnostic
from .lockstep import LOCKSTEP, LockstepNode
from .params import (FRAME_PREFIX, MIDDLEWARE_PRIORITY, Param, ParamSet,
                     apply_middleware_priority, apply_scheduling, frames_of, robot_from,
                     robot_params)

CONTROL_TRIGGERS = ('odom', 'timer')

#: The robot's quantities (the config's /** section) first, then the agent's own.
PARAMS = robot_params('wheel_angles', 'robot_radius', 'wheel_radius', 'max_wheel_speed',
                      'max_linear_accel',
                      'max_angular_speed', 'max_angular_accel', 'actuation_delay',
                      'sensing_delay', 'motor_time_constant', 'limiter_frame') + (
    FRAME_PREFIX, MIDDLEWARE_PRIORITY, LOCKSTEP,
    Param('control_priority', 40, 'SCHED_FIFO priority (1-99) of the agent\'s executor thread '
          '(each camera frame to its command), below hwcomm\'s thread_priority, so that '
          'other work on the computer (other robots\' nodes in a team) does not delay it; '
          'the optimiser and delay workers it starts do not inherit it '
          '(SCHED_RESET_ON_FORK). 0 = the normal scheduler. Needs root, CAP_SYS_NICE or an '
          'rtprio limit; without them a WARN and the normal scheduler; per computer '
          '(-p control_priority:=0)', lo=0, hi=99, read_only=True, per_robot=True),
    Param('publish_tf', False, 'Publish odom -> base_link on /tf from each odom message '
          '(when the pose source, e.g. a localisation, does not; fake_odometry does)',
          read_only=True),
    Param('tf_max_age', 1.0, 'A goal in another frame is taken into odom through /tf only '
          'if every moving transform on the way is at most this old (static ones never '
          'age), s', lo=0.01, hi=3600.0),
    Param('control_trigger', 'odom', 'odom = compute a command on each odom message (each '
          'camera frame, as the paper\'s agent; a fallback timer steers on the prediction '
          'through a camera dropout and commands zero when odom stops); '
          'timer = every control_period, free-running (the fixed-rate loop)',
          choices=CONTROL_TRIGGERS),
    Param('control_period', 0.04, 'timer: the control cycle, s (the paper: 25 Hz camera '
          'rate); odom: the expected odom period (cycle diagnostics) and the fallback '
          'timer\'s period', lo=0.001, hi=1.0),
    Param('use_predictor', True, 'Act on the pose predicted for when the command takes '
          'effect (paper §3); false = on the sensed pose'),
    Param('use_odom_stamps', True, 'Trust odom header stamps as the time the pose was true; '
          'false = the paper\'s single delay: the pose is taken as true at its receipt - '
          'sensing_delay'),
    Param('pose_filter_model_error', 0.001, 'How far the motion model may carry the pose '
          'off between camera frames, m (standard deviation): each camera position is fused '
          'with the last one carried to its instant through the executed commands, with the '
          'gain this and the odom message\'s covariance give (core/pose_filter.py); a zero '
          'covariance takes the camera\'s pose as it is; 0 = never filter', lo=0.0, hi=1.0),
    Param('pose_filter_model_error_yaw', 0.002, 'The same for the heading, rad',
          lo=0.0, hi=1.0),
    Param('delay_estimation', 'monitor', 'The delay measured while driving (core/'
          'online_delay.py, in a worker process): off; monitor = report it in diagnostics; '
          'adapt = also drive the predictor with it (gradually, within the delays\' ranges)',
          choices=ONLINE_MODES),
    Param('delay_window', 10.0, 'Seconds of odom and executed commands per estimate',
          lo=2.0, hi=120.0, read_only=True),
    Param('delay_adapt_rate', 0.005, 'adapt: the delay in use changes by at most this many '
          'seconds per second', lo=0.0001, hi=0.1),
    Param('strategy', 'pid', 'pid = translate and rotate together, PID on the pose (the '
          'paper\'s solution); rotate_first = the paper\'s baseline; time_optimal = a '
          'time-optimal plan, kept while the robot follows it (see plan_output); predictive = the old '
          'name of pid (deprecated)', choices=STRATEGIES + tuple(DEPRECATED_STRATEGIES)),
    Param('plan_output', 'plan', 'time_optimal: plan = publish the whole time-stamped plan '
          'on motion_plan (at the limits, with the direction-dependent wheel limit; hwcomm '
          'evaluates it at its own cycle, so a late agent cycle costs nothing); cmd_vel = one '
          'velocity per cycle on cmd_vel, with the margins below (for a base driver that '
          'takes only cmd_vel)', choices=PLAN_OUTPUTS),
    Param('plan_horizon', 0.6, 'time_optimal, plan_output plan: seconds of the plan put on '
          'motion_plan each cycle (every 20 ms); a late agent cycle is bridged up to this '
          'long, after which hwcomm brakes to rest', lo=0.05, hi=30.0),
    Param('plan_optimizer', 'ipopt', 'time_optimal, plan_output plan, the robot\'s '
          'limiter_frame world: ipopt = refine each '
          'new plan by direct optimal control (CasADi + IPOPT, in a worker process; '
          'core/optimal_plan.py): the robot starts on the plan at once and the optimum takes '
          'over plan_optimizer_lead later if it is back by then; off = the plans alone',
          choices=OPTIMIZERS),
    Param('plan_optimizer_lead', 0.25, 'time_optimal, plan_optimizer ipopt: the optimum '
          'starts this long after the plan it refines (a solve takes some 20 ms, more on a busy '
          'machine), s',
          lo=0.05, hi=2.0),
    Param('plan_decel_fraction', DEFAULT_DECEL_FRACTION, 'time_optimal, plan_output cmd_vel: '
          'slow down at this fraction of max_linear_accel and of max_angular_accel (it '
          'speeds up at the whole of them): a margin, so that a late cycle does not '
          'overshoot', lo=0.05, hi=1.0),
    Param('plan_terminal_gain', 8.0, 'time_optimal, plan_output cmd_vel: in the last '
          'centimetres no faster than this times the distance (and the heading error), 1/s; '
          '0 = ride the braking curve to the end', lo=0.0, hi=100.0),
    Param('plan_lookahead', 2.0, 'time_optimal, plan_output cmd_vel: command the plan\'s '
          'velocity this many control periods after the command takes effect (1 = exact; 2 '
          'brakes a little early, so a late cycle does not overshoot)', lo=1.0, hi=10.0),
    Param('rotate_first_tolerance', 0.035, 'rotate_first: heading error below which the '
          'robot starts to translate, rad', lo=0.0, hi=math.pi),
    Param('linear_kp', 4.0, 'Position PID proportional gain, 1/s', lo=0.0, hi=100.0),
    Param('linear_ki', 0.0, 'Position PID integral gain, 1/s^2', lo=0.0, hi=100.0),
    Param('linear_kd', 0.0, 'Position PID derivative gain (dimensionless)', lo=0.0, hi=10.0),
    Param('linear_integral_limit', 0.2, 'Bound of the position integral term, m/s',
          lo=0.0, hi=10.0),
    Param('angular_kp', 6.0, 'Heading PID proportional gain, 1/s', lo=0.0, hi=100.0),
    Param('angular_ki', 0.0, 'Heading PID integral gain, 1/s^2', lo=0.0, hi=100.0),
    Param('angular_kd', 0.0, 'Heading PID derivative gain', lo=0.0, hi=10.0),
    Param('angular_integral_limit', 0.5, 'Bound of the heading integral term, rad/s',
          lo=0.0, hi=20.0),
    Param('max_speed', 0.0, 'Output limit of the linear speed, m/s; 0 = the rim speed '
          'max_wheel_speed x wheel_radius (what the wheels can do)', lo=0.0, hi=10.0),
    Param('approach_decel_fraction', DEFAULT_DECEL_FRACTION, 'Braking curves: speed <= '
          'sqrt(2 f a_max d) and angular speed <= sqrt(2 f max_angular_accel |heading error|) '
          'with f this fraction (0 = no braking curve)', lo=0.0, hi=1.0),
    Param('constant_angular_speed', 0.0, 'Nonzero: rotate at this angular velocity while '
          'moving and leave the heading uncontrolled (the paper\'s Fig. 9), rad/s',
          lo=-30.0, hi=30.0),
    Param('cmd_vel_stamped', False, 'Publish cmd_vel as geometry_msgs/TwistStamped instead '
          'of Twist (match hwcomm\'s setting)', read_only=True),
    Param('odom_timeout', 0.5, 'Without odom for this long the agent commands zero, s '
          '(12 frames at 25 fps); until then, through a camera dropout, it steers on its '
          'prediction from the last frame and the commands executed since (control_trigger '
          'odom: a cycle on the prediction 1.1 control_period after the last cycle while no '
          'frame comes)', lo=0.01, hi=10.0),
    Param('feedback_timeout', 0.5, 'Without cmd_vel_executed for this long hwcomm is taken '
          'as down: the predictor\'s buffer is cleared (the motor boards have stopped), s',
          lo=0.02, hi=10.0),
    Param('max_goal_distance', 100.0, 'Goals further than this from the robot are refused, m',
          lo=0.1, hi=100000.0),
    Param('max_coordinate', 10000.0, 'odom positions beyond +-this are refused, m',
          lo=1.0, hi=1e7),
    Param('max_cmd_linear_speed', 10.0, 'cmd_vel_executed faster than this is refused, m/s',
          lo=0.1, hi=1000.0),
    Param('max_cmd_angular_speed', 50.0, 'cmd_vel_executed turning faster than this is '
          'refused, rad/s', lo=0.1, hi=10000.0),
    Param('goal_tolerance_xy', 0.02, 'Goal reached within this distance (diagnostics), m',
          lo=0.0, hi=10.0),
    Param('goal_tolerance_yaw', 0.035, 'Goal reached within this heading error, rad',
          lo=0.0, hi=math.pi),
)


#: (lo, hi) of the declared parameters: adaptation stays within them.
PARAM_RANGES = {p.name: (p.lo, p.hi) for p in PARAMS if p.lo is not None}


def _worker_init(agent_pid: int) -> None:
    """The delay estimation worker runs only on CPU time the nodes leave (SCHED_IDLE: at
    nice 10, with several robots on one machine, it still delayed the agents), and dies
    with the agent: an agent killed with SIGKILL (a crash) would otherwise leave it behind
    for good."""
    import os
    import signal
    run_in_background(10)
    die_with_parent(signal.SIGKILL)
    if os.getppid() != agent_pid:       # the agent died before the prctl took
        os._exit(0)


def _plan_worker_init(agent_pid: int, config) -> None:
    """The optimiser's worker dies with the agent, gives way to the control processes a
    little, and builds the program and solves one move before the first goal needs it."""
    import os
    import signal
    try:
        os.nice(5)
    except OSError:
        pass
    die_with_parent(signal.SIGKILL)
    if os.getppid() != agent_pid:
        os._exit(0)
    warm_up(config)


def _latency_values(prefix: str, w: dict) -> dict:
    return {f'{prefix}_median_ms': f"{w['median_ms']:.3f}", f'{prefix}_p99_ms': f"{w['p99_ms']:.3f}"}


def controller_config(values: dict) -> ControllerConfig:
    """The controller's settings from the node's parameter values: the limits from the
    robot description, the margins and gains from the agent's own parameters."""
    robot = robot_from(values)
    decel, approach = values['plan_decel_fraction'], values['approach_decel_fraction']
    return ControllerConfig(
        linear=PidGains(values['linear_kp'], values['linear_ki'], values['linear_kd'],
                        values['linear_integral_limit']),
        angular=PidGains(values['angular_kp'], values['angular_ki'], values['angular_kd'],
                         values['angular_integral_limit']),
        max_speed=values['max_speed'] or robot.rim_speed,
        max_angular_speed=robot.max_angular_speed,
        approach_decel=approach * robot.max_linear_accel,
        approach_angular_decel=approach * robot.max_angular_accel,
        strategy=values['strategy'],   # an old name: PoseController maps it and warns
        rotate_first_tolerance=values['rotate_first_tolerance'],
        constant_angular_speed=values['constant_angular_speed'],
        plan_linear_accel=robot.max_linear_accel,
        plan_linear_decel=decel * robot.max_linear_accel,
        plan_angular_accel=robot.max_angular_accel,
        plan_angular_decel=decel * robot.max_angular_accel,
        plan_terminal_gain=values['plan_terminal_gain'], plan_lookahead=values['plan_lookahead'],
        rim_speed=robot.rim_speed, robot_radius=robot.robot_radius,
        plan_output=values['plan_output'], wheel_angles=robot.wheel_angles,
        wheel_radius=robot.wheel_radius, plan_frame=robot.limiter_frame,
        max_wheel_speed=robot.max_wheel_speed, plan_max_speed=values['max_speed'])


class AgentNode(LockstepNode):
    def __init__(self):
        super().__init__('agent')
        self.log = ThrottledLog(self.get_logger())
        self.monitor = CycleMonitor(0.04)
        self._plan_pool = None          # plan_optimizer's worker
        self._plan_config = None
        self._plan_ready = None
        self.params = ParamSet(self, PARAMS, on_change=self._configure)
        self.setup_lockstep(self.params['lockstep'])
        if self.lockstep:    # the clock waits for the optimiser's warm-up
            self.holds.append(lambda: self._plan_ready is not None and not self._plan_ready.done())
        self._scheduling = apply_middleware_priority(self, self.params['middleware_priority'])
        control = apply_scheduling(self, 'control_priority', self.params['control_priority'],
                                   set_executor_priority, 'the control thread', 'control ')
        self._scheduling = f'{self._scheduling}; {control}'
        self.core: AgentCycle | None = None
        self._configure(set())
        self._cmd_topic = msg_defs.CMD_VEL_STAMPED if self.params['cmd_vel_stamped'] else msg_defs.CMD_VEL
        self._cmd_pub = self._cmd_topic.publisher(self)
        self._plan_pub = msg_defs.MOTION_PLAN.publisher(self)
        self._plans_sent = 0
        self._pred_pub = msg_defs.PREDICTED_POSE.publisher(self)
        self._diag_pub = msg_defs.DIAGNOSTICS.publisher(self)
        msg_defs.ODOM.subscription(self, self._on_odom)
        msg_defs.GOAL_POSE.subscription(self, self._on_goal)
        # raw: read from the bytes (msg_defs.cdr), not built as message objects; it comes
        # with every hwcomm cycle
        msg_defs.CMD_VEL_EXECUTED.subscription(self, self._on_executed, raw=True)
        msg_defs.EMERGENCY_STOP.subscription(self, self._on_emergency_stop)
        self.frames = frames_of(self, self.params.values)
        self.tf = TransformTree()
        msg_defs.TF.subscription(self, lambda m: self._on_tf(m, static=False))
        msg_defs.TF_STATIC.subscription(self, lambda m: self._on_tf(m, static=True))
        self._tf_pub = msg_defs.TF.publisher(self) if self.params['publish_tf'] else None
        self._timer = self.create_timer(self._timer_period(), self._on_timer)
        self._last_cycle: float | None = None
        self.create_timer(1.0, self._publish_diagnostics)
        r = robot_from(self.params.values)
        self.delay = OnlineDelayEstimator(OnlineDelayConfig(window=self.params['delay_window']),
                                          r.motion_delay + r.sensing_delay)
        self._delay_job = None          # the worker's pending estimate
        self._delay_pool = None
        self._start_delay_worker()
        self._sensing_in_use = self.params['sensing_delay']
        self._delay_tick: float | None = None
        self.create_timer(1.0, self._on_delay_timer)
        self._odom_received_at: float | None = None
        self._predicted_cycles = 0      # cycles on the prediction alone (camera dropouts)
        self._executed_count = 0
        self._odom_count = 0
        self._goal_count = 0
        self._out_of_order = 0
        self.rejections = Rejections()
        self.executed_latency = LatencyWindow()

    def _configure(self, changed: set) -> None:
        p = self.params
        if 'sensing_delay' in changed:
            self._sensing_in_use = p['sensing_delay']
        if p['strategy'] in DEPRECATED_STRATEGIES:
            self.get_logger().warning(
                f"strategy {p['strategy']!r} is deprecated (it is the same as "
                f"{DEPRECATED_STRATEGIES[p['strategy']]!r}, which replaces it in the next release)")
        robot = robot_from(p.values)
        settings = dict(controller=PoseController(controller_config(p.values)),
                        actuation_delay=robot.motion_delay, bus_delay=robot.actuation_delay,
                        use_predictor=p['use_predictor'],
                        feedback_timeout=p['feedback_timeout'],
                        pose_filter=PoseFilterConfig(p['pose_filter_model_error'],
                                                     p['pose_filter_model_error_yaw']))
        if self.core is None:
            self.core = AgentCycle(**settings)
        else:   # keep what was learned across a reconfiguration
            self.core.reconfigure(**settings)
        self.core.clock = self._now
        self.core.refiner = self._refiner(settings['controller'])
        self.monitor.period = p['control_period']
        if 'delay_estimation' in changed:
            self._start_delay_worker()
        if changed & {'control_period', 'control_trigger'}:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(self._timer_period(), self._on_timer)

    def _timer_period(self) -> float:
        """timer: the control period; odom: the fallback's, FALLBACK_DELAY periods, restarted
        by every cycle, so that it fires only while frames are missing."""
        p = self.params
        return p['control_period'] * (1.0 if p['control_trigger'] == 'timer' else FALLBACK_DELAY)

    def _refiner(self, controller: PoseController) -> PlanRefiner | None:
        """The optimiser for time_optimal's plans (plan_optimizer), with its worker
        process (started now and warmed up, so the first goal does not wait for it)."""
        p = self.params
        if not controller.plans or p['plan_optimizer'] == 'off':
            return None
        if p['limiter_frame'] != 'world':
            self.get_logger().info('plan_optimizer: only with the world-frame limiter '
                                   '(the robot\'s limiter_frame world); the plans are not '
                                   'refined', once=True)
            return None
        import importlib.util
        if importlib.util.find_spec('casadi') is None:
            self.get_logger().error('plan_optimizer ipopt needs casadi (pip install casadi): '
                                    'not found, the plans are not refined')
            return None
        r = robot_from(p.values)
        config = OptimizerConfig(controller.plan_limits, tuple(r.wheel_angles), r.robot_radius,
                                 r.wheel_radius)
        if self._plan_pool is None or self._plan_config != config:
            import concurrent.futures
            import multiprocessing
            import os
            if self._plan_pool is not None:
                self._plan_pool.shutdown(wait=False, cancel_futures=True)
            self._plan_pool = concurrent.futures.ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context('spawn'),
                initializer=_plan_worker_init, initargs=(os.getpid(), config))
            # start the worker (and its warm-up) now; done = ready
            self._plan_ready = self._plan_pool.submit(int)
            self._plan_config = config

        def submit(job, now):
            fut = self._plan_pool.submit(solve_job, config, job)

            def result():
                try:
                    return fut.result()
                except Exception as exc:           # the worker died, or IPOPT raised
                    self.log.error('plan_optimizer', f'plan optimizer: {exc!r}', 5.0)
                    return None
            if self.lockstep:    # a fixed simulated time after the request; the clock waits
                return Pending(lambda t: t >= now + SIMULATED_SOLVE_TIME, result)
            return Pending(lambda t: fut.done(), result)
        return PlanRefiner(submit, lead=p['plan_optimizer_lead'])

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, topic: str, reason: str) -> None:
        self.rejections.add(topic, reason)
        self.log.warning(f'reject {topic}', f'{reason}: message ignored')

    def _pose_error(self, field: str, position, orientation) -> str | None:
        q = orientation
        return (check_position(f'{field}.position', position.x, position.y,
                               self.params['max_coordinate'])
                or check_quaternion(f'{field}.orientation', q.x, q.y, q.z, q.w))

    def _on_odom(self, msg) -> None:
        p = msg.pose.pose
        err = (check_frame(f'{msg_defs.ODOM.name}.header', msg.header.frame_id, ('', self.frames.odom))
               or self._pose_error(f'{msg_defs.ODOM.name}.pose.pose', p.position, p.orientation))
        if err:
            self._reject(msg_defs.ODOM.name, err)
            return
        pose = Pose2D(p.position.x, p.position.y, quaternion_to_yaw(p.orientation))
        now = self._now()
        if self.params['use_odom_stamps']:
            t_sensed = to_sec(msg.header.stamp)
        else:
            t_sensed = now - self._sensing_in_use
        cov = msg.pose.covariance      # the camera's noise: x, y and yaw variances
        std_xy = math.sqrt(max(cov[0], cov[7])) if cov[0] >= 0.0 and cov[7] >= 0.0 else 0.0
        std_yaw = math.sqrt(cov[35]) if cov[35] >= 0.0 else 0.0
        if not self.core.on_pose(pose, t_sensed, std_xy, std_yaw):
            self._out_of_order += 1
            self.log.warning('odom_order', 'odom not newer than the last one (out of order '
                             'or duplicated): ignored')
            return
        self._odom_count += 1
        self._odom_received_at = now
        if self.params['delay_estimation'] != 'off':
            self.delay.add_pose(now, to_sec(msg.header.stamp), pose.x, pose.y, pose.theta)
        if self._tf_pub is not None:
            msg.header.frame_id, msg.child_frame_id = self.frames.odom, self.frames.base
            self._tf_pub.publish(odom_to_tf(msg))
        if self.params['control_trigger'] == 'odom':
            self._cycle()

    def _on_goal(self, msg: PoseStamped) -> None:
        name = msg_defs.GOAL_POSE.name
        err = self._pose_error(f'{name}.pose', msg.pose.position, msg.pose.orientation)
        goal = None
        if err is None:
            goal = Pose2D(msg.pose.position.x, msg.pose.position.y,
                          quaternion_to_yaw(msg.pose.orientation))
            goal, err = self._in_odom(goal, msg.header.frame_id)
        sensed = self.core.sensed
        err = err or check_goal_distance(f'{name}.pose.position', goal.x, goal.y,
                                         (sensed.x, sensed.y) if sensed else None,
                                         self.params['max_goal_distance'])
        if err:
            self._reject(name, err + ' (the current goal is kept)')
            return
        if not self.core.set_goal(goal):
            self._reject(name, 'emergency stop engaged: goal refused '
                         '(send it again after the release)')
            return
        self._goal_count += 1
        where = '' if msg.header.frame_id in ('', self.frames.odom) else \
            f' (given in {msg.header.frame_id})'
        self.get_logger().info(f'new goal x={goal.x:.3f} y={goal.y:.3f} yaw={goal.theta:.3f}'
                               f' in {self.frames.odom}{where}')
        if self.params['control_trigger'] == 'odom' and self._odom_fresh(self._now()):
            self._cycle()   # act now, not at the next camera frame (up to a period later)

    def _in_odom(self, goal: Pose2D, frame: str) -> tuple[Pose2D | None, str | None]:
        """The goal in this robot's odom frame, through /tf when given in another frame."""
        if frame in ('', self.frames.odom):
            return goal, None
        try:
            t = self.tf.lookup(self.frames.odom, frame, self._now(), self.params['tf_max_age'])
        except LookupError as exc:
            return None, f'{msg_defs.GOAL_POSE.name}.header.frame_id {frame!r}: {exc}'
        return t.apply(goal), None

    def _on_tf(self, msg, static: bool) -> None:
        for t in msg.transforms:
            tr, r = t.transform.translation, t.transform.rotation
            try:
                tf = Transform.checked(tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w)
            except ValueError as exc:
                self._reject(msg_defs.TF.name, f'{t.header.frame_id} -> {t.child_frame_id}: {exc}')
                continue
            err = self.tf.set(t.header.frame_id, t.child_frame_id, tf,
                              to_sec(t.header.stamp), static)
            if err:
                self._reject(msg_defs.TF.name, err)

    def _on_emergency_stop(self, msg) -> None:
        active = bool(msg.data)
        if active == self.core.emergency_stop:
            return
        dropped = self.core.set_emergency_stop(active)
        log = self.get_logger()
        if active:
            self._last_cycle = None
            what = (f'goal x={dropped.x:.3f} y={dropped.y:.3f} yaw={dropped.theta:.3f} dropped'
                    if dropped is not None else 'no goal to drop')
            log.error(f'emergency stop: {what}; goals are refused until the release')
        else:
            log.info('emergency stop released: idle until a new goal')

    def _on_executed(self, data: bytes) -> None:
        msg = cdr.twist_stamped(data)
        (vx, vy, _), (_, _, w) = msg.linear, msg.angular
        p = self.params
        err = check_twist(msg_defs.CMD_VEL_EXECUTED.name + '.twist', vx, vy, w,
                          p['max_cmd_linear_speed'], p['max_cmd_angular_speed'])
        stamp = msg.stamp
        if err is None and not math.isfinite(stamp):
            err = f'{msg_defs.CMD_VEL_EXECUTED.name}.header.stamp is not finite'
        if err:
            self._reject(msg_defs.CMD_VEL_EXECUTED.name, err)
            return
        self.executed_latency.add(self._now() - stamp)
        resets = self.core.resets
        if self.core.on_executed(ExecutedCommand(stamp, vx, vy, w)):
            self._executed_count += 1
            if self.core.resets != resets:     # hwcomm restarted: a gap in the commands
                self.delay.clear_commands()
            if self.params['delay_estimation'] != 'off':
                self.delay.add_command(stamp, vx, vy, w)
        else:
            self._out_of_order += 1

    # --- the delay measured while driving (core/online_delay.py) ---------------------------
    def _on_delay_timer(self) -> None:
        """Once a second: collect the worker's estimate, start the next, and (adapt) move
        the delay in use. The estimate runs in a separate process: a control cycle never
        waits for it, not even for the GIL."""
        mode = self.params['delay_estimation']
        now = self._now()
        dt = 0.0 if self._delay_tick is None else now - self._delay_tick
        self._delay_tick = now
        if mode == 'off':
            return
        job = self._delay_job
        if job is not None and (job.done() or self.lockstep):   # lockstep: a second on
            self._delay_job = None
            try:
                self.delay.update(job.result())
            except Exception as exc:     # a broken worker: say so, try a new one later
                self.log.error('delay_estimation', f'delay estimation failed: {exc}', 10.0)
                self._delay_pool = None
        if self._delay_job is None:
            snap = self.delay.snapshot()
            verdict = None if snap is None else quick_verdict(snap)
            if verdict is not None:          # at rest or cruising: nothing to estimate
                self.delay.update(verdict)
            elif snap is not None:
                self._delay_job = self._pool().submit(estimate_window, snap)
        if mode == 'adapt':
            self._adapt(dt)

    def _start_delay_worker(self) -> None:
        """Starts the estimation worker now, when the node starts or the estimation is
        turned on: its start (its imports, at normal priority before it can go to
        SCHED_IDLE) must not fall on a motion, where it took the CPU from the control
        processes."""
        if self.params['delay_estimation'] != 'off' and self._delay_pool is None:
            self._pool().submit(int)

    def _pool(self):
        if self._delay_pool is None:
            import concurrent.futures
            import multiprocessing
            import os
            # spawn, not fork: a forked copy of this process would carry DDS's threads
            self._delay_pool = concurrent.futures.ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context('spawn'), initializer=_worker_init,
                initargs=(os.getpid(),))
        return self._delay_pool

    def _adapt(self, dt: float) -> None:
        """The predictor follows the estimated whole delay D: with trusted stamps the
        stamps carry the sensing part, so d_a = D - (receipt - stamp); without, the pose is
        taken as true at receipt - (D - d_a)."""
        p = self.params
        lo = PARAM_RANGES['actuation_delay'][0] + PARAM_RANGES['sensing_delay'][0]
        hi = PARAM_RANGES['actuation_delay'][1] + PARAM_RANGES['sensing_delay'][1]
        applied = self.delay.step_applied(dt, lo, hi)
        if p['use_odom_stamps']:
            s = self.delay.sensing if self.delay.sensing is not None else p['sensing_delay']
            d_a = min(max(applied - s, PARAM_RANGES['actuation_delay'][0]),
                      PARAM_RANGES['actuation_delay'][1])
            if abs(d_a - self.core.actuation_delay) > 1e-6:
                self.core.set_actuation_delay(d_a)
        else:
            self._sensing_in_use = min(max(applied - robot_from(p.values).motion_delay,
                                           PARAM_RANGES['sensing_delay'][0]),
                                       PARAM_RANGES['sensing_delay'][1])

    def _delay_values(self) -> dict:
        d = self.delay
        values = {'delay_estimate_state': d.state if self.params['delay_estimation'] != 'off'
                  else 'off',
                  'estimated_delay_s': '' if d.estimate is None else f'{d.estimate:.4f}',
                  'estimated_delay_ci_s': '' if d.ci_half is None else f'{d.ci_half:.4f}',
                  'delay_in_use_s': f'{self.core.actuation_delay + self._sensing_in_use:.4f}'
                  if not self.params['use_odom_stamps'] or d.sensing is None
                  else f'{self.core.actuation_delay + d.sensing:.4f}',
                  'delay_windows': d.windows, 'delay_windows_used': d.used}
        values['delay_estimate_note'] = d.reason
        return values

    def close(self) -> None:
        for pool in (self._delay_pool, self._plan_pool):
            if pool is not None:
                pool.shutdown(wait=False, cancel_futures=True)

    def _odom_fresh(self, now: float) -> bool:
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
        if not self._odom_fresh(now):
            self._publish_cmd(now, (0.0, 0.0, 0.0))
            self.monitor.restart()     # a silent camera is not a late control cycle
            self._last_cycle = None
        else:
            self._predicted_cycles += 1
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
        if self.core.goal is None:
            return
        if not self._odom_fresh(now):
            self._publish_cmd(now, (0.0, 0.0, 0.0))
            return
        period = self.params['control_period']
        # the controller's dt: the time since the last cycle (odom frames may come late)
        dt = period if self._last_cycle is None else min(max(now - self._last_cycle, 1e-4),
                                                         3.0 * period)
        self._last_cycle = now
        out = self.core.step(now, dt)
        if out.plan is not None:
            self._publish_plan(out.plan)
        else:
            self._publish_cmd(now, out.command)
        pred = PoseStamped()
        pred.header.stamp = to_stamp(out.t_target)
        pred.header.frame_id = self.frames.odom
        pred.pose.position.x, pred.pose.position.y = out.predicted.x, out.predicted.y
        pred.pose.orientation = yaw_to_quaternion(out.predicted.theta)
        self._pred_pub.publish(pred)

    #: motion_plan carries every this-many samples of the plan (10 ms apart): 20 ms
    PLAN_DECIMATION = 2

    def _publish_plan(self, plan) -> None:
        p = plan.decimated(self.PLAN_DECIMATION, self.params['plan_horizon'])
        self._plan_pub.publish(plan_to_trajectory(p.t0, p.times, p.x, p.y, p.theta, p.vx,
                                                  p.vy, p.w, self.frames.odom,
                                                  self.frames.base))
        self._plans_sent += 1

    def _publish_cmd(self, now: float, twist) -> None:
        msg = self._cmd_topic.type()
        if isinstance(msg, TwistStamped):
            msg.header.stamp = to_stamp(now)
            msg.header.frame_id = self.frames.base
            body = msg.twist
        else:
            body = msg
        body.linear.x, body.linear.y, body.angular.z = twist
        self._cmd_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        now = self._now()
        core = self.core
        timing = self.monitor.window()
        rej = self.rejections.counts
        values = {'cycle_rate_hz': f"{timing['rate_hz']:.1f}",
                  'cycle_max_interval_ms': f"{timing['max_interval_ms']:.1f}",
                  'cycle_max_work_ms': f"{timing['max_work_ms']:.2f}",
                  'cycles': timing['cycles'], 'overruns': timing['overruns'],
                  'scheduling': self._scheduling,
                  'odom_received': self._odom_count,
                  'goals_received': self._goal_count,
                  'executed_commands_received': self._executed_count,
                  'rejected_odom': rej[msg_defs.ODOM.name], 'rejected_goal_pose': rej[msg_defs.GOAL_POSE.name],
                  'rejected_cmd_vel_executed': rej[msg_defs.CMD_VEL_EXECUTED.name],
                  'rejected_tf': rej[msg_defs.TF.name], 'tf_frames': len(self.tf.frames()),
                  'odom_frame': self.frames.odom,
                  'out_of_order': self._out_of_order,
                  'last_rejection': '; '.join(self.rejections.last.values()),
                  'odom_watchdog': 'fresh' if self._odom_fresh(now) else 'stale',
                  'cycles_on_prediction': self._predicted_cycles,
                  'executed_buffer': len(core.history),
                  'executed_feedback': 'stale' if core.feedback_stale(now) else 'fresh',
                  'predictor_resets': core.resets,
                  **_latency_values('executed_latency', self.executed_latency.window()),
                  'strategy': self.params['strategy'],
                  'output': 'motion_plan' if core.controller.plans else 'cmd_vel',
                  'plans_sent': self._plans_sent, 'plans_made': core.replans,
                  **self._optimizer_values(core.refiner),
                  'control_trigger': self.params['control_trigger'],
                  'use_predictor': self.params['use_predictor'],
                  'emergency_stop': core.emergency_stop, **self._delay_values()}
        if core.emergency_stop:
            level, text = DiagnosticStatus.WARN, 'emergency stop: goal dropped, goals refused'
        elif core.goal is None:
            level, text = DiagnosticStatus.OK, 'idle: no goal'
        elif not self._odom_fresh(now):
            level, text = DiagnosticStatus.ERROR, 'odom stale: commanding zero'
        elif core.feedback_stale(now):
            level, text = DiagnosticStatus.WARN, 'no cmd_vel_executed: hwcomm down? ' \
                'predicting from the sensed pose'
        else:
            d = core.sensed.distance_to(core.goal)
            e = abs(wrap_angle(core.goal.theta - core.sensed.theta))
            values.update(distance_to_goal=f'{d:.4f}', heading_error=f'{e:.4f}')
            reached = d <= self.params['goal_tolerance_xy'] and (
                e <= self.params['goal_tolerance_yaw'] or self.params['constant_angular_speed'])
            level, text = DiagnosticStatus.OK, 'goal reached' if reached else 'moving to goal'
        if level == DiagnosticStatus.OK and timing['late']:
            level, text = DiagnosticStatus.WARN, text + f"; {timing['late']} late control cycles"
        self._diag_pub.publish(diagnostic(self, level, text, values))


    def _optimizer_values(self, refiner: PlanRefiner | None) -> dict:
        if refiner is None:
            return {'plan_optimizer': 'off'}
        ready = self._plan_ready
        state = 'starting' if not ready.done() else 'failed' if ready.exception() else 'ready'
        return {'plan_optimizer': 'ipopt', 'plan_optimizer_state': state,
                'optimizer_jobs': refiner.sent,
                'optimizer_taken': refiner.taken, 'optimizer_late': refiner.late,
                'optimizer_failed': refiner.failed}


def main(args=None):
    return main_for(AgentNode, args)


if __name__ == '__main__':
    main()
