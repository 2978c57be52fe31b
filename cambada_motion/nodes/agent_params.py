"""The agent's parameters (declared by :mod:`.agent`, listed in docs/reference.md) and the
controller's settings made from their values. No node here: tools and tests read the
table without starting one."""
from __future__ import annotations

import math

from ..core.controller import (DEFAULT_DECEL_FRACTION, DEPRECATED_STRATEGIES, PLAN_OUTPUTS,
                               STRATEGIES, ControllerConfig, PidGains)
from ..core.lag_estimation import TAUS
from ..core.online_delay import MODES as ONLINE_MODES
from ..core.online_delay import DelayRanges, OnlineDelayConfig
from ..core.pose_filter import PoseFilterConfig
from ..core.optimal_plan import OPTIMIZERS, OptimizerConfig, PlanRefiner
from .lockstep import LOCKSTEP
from .params import FRAME_PREFIX, MIDDLEWARE_PRIORITY, Param, robot_from, robot_params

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
    Param('pose_filter_model_error_yaw', 0.0005, 'The same for the heading, rad',
          lo=0.0, hi=1.0),
    Param('delay_estimation', 'adapt', 'The delay, the motors\' lag and the floor\'s '
          'traction measured while driving (core/online_delay.py, in a worker process): '
          'off; monitor = report them in diagnostics; adapt = also drive the predictor with '
          'the delay, give hwcomm the lag to lead by and the traction as its acceleration '
          'limit (gradually, within their ranges)',
          choices=ONLINE_MODES),
    Param('delay_window', OnlineDelayConfig.window,
          'Seconds of odom and executed commands per estimate',
          lo=2.0, hi=120.0, read_only=True),
    Param('delay_adapt_rate', OnlineDelayConfig.adapt_rate,
          'adapt: the delay in use changes by at most this many '
          'seconds per second', lo=0.0001, hi=0.1, read_only=True),
    Param('delay_adapt_significance', OnlineDelayConfig.adapt_significance,
          'adapt: the robot description\'s delay stays in '
          'use until a window\'s estimate differs from it by more than this many of the '
          'estimate\'s standard errors; from then on the estimates are followed; 0 = follow '
          'them from the first', lo=0.0, hi=100.0, read_only=True),
    Param('adapt_below_speed', 0.0, 'adapt: new values are put in use only while the base '
          'moves slower than this at its fastest point (the newest executed command, m/s), '
          'since a change of the delay in use moves the prediction by that speed times the '
          'change; meanwhile the time counts, and they move as far once it is slow; 0 = at '
          'any speed', lo=0.0, hi=10.0),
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
    Param('plan_return_speed', PlanRefiner.RETURN_SPEED, 'time_optimal, plan_optimizer '
          'ipopt: a plan from off the goal\'s line comes back to within 3 mm of it at this '
          'speed across, m/s (core/optimal_plan.py, Job.funnel; at 0.04 it costs the combined '
          'condition time, docs/robustness.md); 0 = it may keep as far off as the robot is', lo=0.0, hi=1.0),
    Param('plan_line_weight', OptimizerConfig.line_weight, 'time_optimal, plan_optimizer '
          'ipopt: the optimum minimises its time plus this times the mean squared distance '
          'of its path from the goal\'s line, s/m^2 (core/optimal_plan.py, '
          'OptimizerConfig.line_weight): of the paths of about the least time the one '
          'nearest the line; 0 = the least time alone, anywhere in the band', lo=0.0,
          hi=1.0e5),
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
    Param('goal_tolerance_xy', 0.02, 'Goal reached within this distance (diagnostics; a '
          'navigate_to_pose goal succeeds when the robot stands within it), m',
          lo=0.0, hi=10.0),
    Param('goal_tolerance_yaw', 0.035, 'Goal reached within this heading error, rad',
          lo=0.0, hi=math.pi),
    Param('hold_goal', False, 'After arrival keep commanding the goal pose (holding it '
          'against pushes); false = command zero once and go quiet on cmd_vel, so that '
          'teleop or another controller can drive (core/navigation.py: arrived)'),
)


#: (lo, hi) of the declared parameters.
PARAM_RANGES = {p.name: (p.lo, p.hi) for p in PARAMS if p.lo is not None}
#: The delays' ranges: adaptation stays within them.
DELAY_RANGES = DelayRanges(PARAM_RANGES['actuation_delay'], PARAM_RANGES['sensing_delay'])
#: s: the motor lag adapt may give hwcomm (the lags the estimator searches)
LAG_RANGE = (0.0, float(TAUS[-1]))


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
        max_wheel_speed=robot.plan_wheel_speed, plan_max_speed=values['max_speed'])


def cycle_settings(values: dict, controller) -> dict:
    """AgentCycle's settings (its constructor's and reconfigure's keywords, but the
    refiner) from the node's parameter values and the controller made from them."""
    robot = robot_from(values)
    return dict(controller=controller,
                actuation_delay=robot.actuation_delay, bus_delay=robot.actuation_delay,
                use_predictor=values['use_predictor'],
                feedback_timeout=values['feedback_timeout'],
                pose_filter=PoseFilterConfig(values['pose_filter_model_error'],
                                             values['pose_filter_model_error_yaw']))
