"""The core stages' cost: microseconds per call of each stage of the paper's pipeline and of
a whole agent and HWcomm cycle (``timeit``), with a tiny numpy matrix for comparison."""
from __future__ import annotations

import math
import timeit

from ..harness.launcher import robot as robot_description


def core_costs(repeat: int = 5, calls: int = 2000, params: str | None = None) -> dict:
    """Microseconds per call: the best of ``repeat`` timings of ``calls`` calls (a hundredth
    of them for the plan builders and the optimiser)."""
    import numpy as np

    from ...core.agent_cycle import AgentCycle
    from ...core.compensation import chord_arc_compensate
    from ...core.controller import ControllerConfig, PidGains, PoseController
    from ...core.geometry import Pose2D
    from ...core.hwcomm_cycle import HwcommConfig, HwcommCycle
    from ...core.limiters import classic_limit, direction_priority_limit
    from ...core.motion_plan import PlanLimits, fastest_speed, plan_motion
    from ...core.predictor import CommandHistory, ExecutedCommand, predict_pose
    from ...core.saturation import scale_setpoints

    robot = robot_description(params)   # the robot of the params file (default: the config's)
    kin = robot.kinematics()
    hist = CommandHistory()
    for k in range(200):                       # 2 s of 100 Hz executed commands
        hist.add(ExecutedCommand(k * 0.01, 1.5, 0.2, 1.0))
    pose = Pose2D(1.0, 2.0, 0.5)

    def ctl(strategy):
        return PoseController(ControllerConfig(
            PidGains(4.0), PidGains(6.0), max_speed=robot.rim_speed,
            max_angular_speed=robot.max_angular_speed, plan_linear_accel=robot.max_linear_accel,
            plan_angular_accel=robot.max_angular_accel, rim_speed=robot.rim_speed,
            robot_radius=robot.robot_radius, strategy=strategy))
    pid, to = ctl('pid'), ctl('time_optimal')
    limits = PlanLimits(robot.max_linear_accel, robot.max_angular_accel,
                        fastest_speed(kin, robot.max_wheel_speed), robot.max_angular_speed,
                        robot.max_wheel_speed)
    goal = Pose2D(0.0, 0.0, 3.0)
    hw = HwcommCycle(HwcommConfig(max_linear_accel=robot.max_linear_accel,
                                  max_angular_accel=robot.max_angular_accel,
                                  max_wheel_speed=robot.max_wheel_speed), kin)
    hw.set_command(1.5, 0.5, 2.0, 0.0)
    t_hw = [0.0]

    def hw_step():
        t_hw[0] += 0.01
        hw.step(t_hw[0])
    from ...core.optimal_plan import WARM_UP_MOVE, Job, OptimizerConfig, TrajectoryOptimizer
    optimizer = TrajectoryOptimizer(OptimizerConfig(limits, tuple(robot.wheel_angles),
                                                    robot.robot_radius, robot.wheel_radius))

    def job_for(start, goal):
        plan = plan_motion(start, (0.0, 0.0, 0.0), goal, t0=0.0, limits=limits,
                           kinematics=kin, frame='world', vias=(None,))
        d = math.hypot(goal.x - start.x, goal.y - start.y)
        return Job(0.0, (start.x, start.y, start.theta, 0.0, 0.0, 0.0),
                   (goal.x, goal.y, plan.theta[-1]),
                   (goal.x, goal.y, (goal.x - start.x) / d, (goal.y - start.y) / d), 0.003,
                   plan)
    turn = job_for(Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, 2.967))
    sideways = job_for(Pose2D(3.0, 0.0, math.pi / 2), Pose2D(0.0, 0.0, math.pi / 2))
    dist, angle = WARM_UP_MOVE
    long_turn = job_for(Pose2D(dist, 0.0, 0.0), Pose2D(0.0, 0.0, angle))
    optimizer.solve(turn)                      # built once, as the agent's worker at start

    def refine():
        optimizer.solve(turn)

    def refine_sideways():
        optimizer.solve(sideways)

    def refine_long_turn():
        optimizer.solve(long_turn)
    agent = AgentCycle(ctl('pid'), robot.actuation_delay)
    agent.history = hist
    agent.on_pose(pose, 1.835)
    agent.set_goal(goal)
    m = np.array(kin._m)
    v = np.array([1.5, 0.5, 2.0])
    stages = {
        'chord-arc compensation': lambda: chord_arc_compensate(1.5, 0.5, 2.0, 0.01),
        'classic limiter': lambda: classic_limit((1.0, 0.5), (2.0, -0.5), 0.03),
        'direction-priority limiter': lambda: direction_priority_limit((1.0, 0.5), (2.0, -0.5),
                                                                       0.03),
        'saturation scaling': lambda: scale_setpoints((50.0, -20.0, 10.0),
                                                      robot.max_wheel_speed),
        'inverse kinematics': lambda: kin.inverse(1.5, 0.5, 2.0),
        'forward kinematics': lambda: kin.forward((10.0, -5.0, 3.0)),
        'inverse kinematics, numpy 3x3': lambda: m @ v,
        'predictor (0.165 s of 100 Hz commands)': lambda: predict_pose(pose, 1.835, 2.0, hist,
                                                                       robot.actuation_delay),
        'PID controller': lambda: pid.compute(pose, goal, 0.04),
        'time-optimal controller (plan_output cmd_vel)': lambda: to.compute(
            pose, goal, 0.04, (1.5, 0.2, 1.0)),
        'time-optimal plan, 3 m with a 170 deg turn, world frame': lambda: plan_motion(
            Pose2D(3.0, 0.0, 0.0), (0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 2.967), t0=0.0,
            limits=limits, kinematics=kin, frame='world'),
        'time-optimal plan, the same, body frame, one fraction of a_max': lambda: plan_motion(
            Pose2D(3.0, 0.0, 0.0), (0.0, 0.0, 0.0), Pose2D(0.0, 0.0, 2.967), t0=0.0,
            limits=limits, kinematics=kin, frame='body', accel_fractions=(0.85,)),
        'plan optimiser (IPOPT, N = 40): the same move, from the plan above': refine,
        'plan optimiser (IPOPT, N = 40): 3 m sideways, from its plan': refine_sideways,
        'plan optimiser (IPOPT, N = 40): 5 m with a 90 deg turn (its warm-up), from its plan':
            refine_long_turn,
        'whole hwcomm cycle': hw_step,
        'whole agent cycle': lambda: agent.step(2.0, 0.04),
    }
    stages.update(fast_path_stages())
    out = {}
    for name, fn in stages.items():
        n = calls if 'plan,' not in name and 'optimiser' not in name else max(1, calls // 100)
        best = min(timeit.repeat(fn, number=n, repeat=repeat)) / n
        out[name] = best * 1e6
    _close_fast_path_node()
    return out


_FAST_PATH_NODE: list = []


def fast_path_stages() -> dict:
    """Each fast path (:mod:`cambada_motion.fastpaths`) and what it replaces, on the same
    message: a row "..., fast path" and a row "..., plain rclpy" each. hwcomm's publish:
    what the cycle itself pays (the fast path's hand-over: the message's C struct, which
    the writer thread then publishes; plain: the whole publish, middleware write included)."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from msg_defs import cdr
    from ...nodes.background_publisher import rcl_writer
    tw = TwistStamped()
    tw.twist.linear.x, tw.twist.angular.z = 1.5, 0.3
    js = JointState(name=['w1', 'w2', 'w3'], velocity=[10.0, -5.0, 3.0])
    tw_data, js_data = serialize_message(tw), serialize_message(js)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('benchmark_fast_paths', context=ctx)
    pub = node.create_publisher(JointState, 'benchmark_fast_paths', 10)
    _FAST_PATH_NODE[:] = [ctx, node]
    rows = {'cmd_vel_executed read (raw_cdr), fast path': lambda: cdr.twist_stamped(tw_data),
            'cmd_vel_executed read (raw_cdr), plain rclpy':
                lambda: cdr._twist_stamped_via_rclpy(tw_data),
            'wheel_setpoints read (raw_cdr), fast path': lambda: cdr.joint_state(js_data),
            'wheel_setpoints read (raw_cdr), plain rclpy':
                lambda: cdr._joint_state_via_rclpy(js_data),
            'wheel_setpoints publish in the cycle (rcl_publish), plain rclpy':
                lambda: pub.publish(js)}
    writer = rcl_writer(pub)
    if writer is not None:
        prepare, _, free = writer
        rows['wheel_setpoints publish in the cycle (rcl_publish), fast path'] = \
            lambda: free(prepare(js))
    return rows


def _close_fast_path_node() -> None:
    if _FAST_PATH_NODE:
        import rclpy
        ctx, node = _FAST_PATH_NODE
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        _FAST_PATH_NODE.clear()
