"""The interface contract of cambada_motion: every topic, its type, QoS, frame and unit.

Nodes, tests, the recorder and the experiment runner take topic names from here and
nowhere else. Names are *relative* (but ``/diagnostics``, the standard aggregate topic,
and ``/clock``), so ``--ros-args -r __ns:=/robot2`` moves a whole
robot's graph into its own namespace. Units and axes follow REP 103 (m, rad, s; x
forward, y left, z up, counter-clockwise positive); frames follow REP 105
(``odom`` -> ``base_link``).

Only standard messages are used, so RViz, Nav2, Foxglove and bag tools need nothing of
this package.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, replace

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                       ReliabilityPolicy)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import MultiDOFJointTrajectory

try:       # Nav2's interfaces (scripts/bootstrap.sh builds NavigateToPose on a PyPI install)
    from nav2_msgs.action import NavigateToPose
except ImportError:         # the agent then says so and takes goals on goal_pose only
    NavigateToPose = None

#: REP 105 frames (unprefixed: a robot's frames are ``frame_prefix + name``, see
#: :func:`frame_prefix`).
#: hwcomm's node name: the agent gives it the motor lag it learns through
#: ``hwcomm/set_parameters`` (its motor_time_constant)
HWCOMM_NODE = 'hwcomm'

ODOM_FRAME = 'odom'
BASE_FRAME = 'base_link'


def frame_prefix(value: str, namespace: str) -> str:
    """A robot's TF frame prefix: ``value`` when set ('/' = none), else its namespace
    ('/robot2' -> 'robot2/', the root namespace -> ''), as robot_state_publisher's
    frame_prefix and Nav2's multi-robot setups spell frames."""
    if value:
        value = value.strip('/')
        return f'{value}/' if value else ''
    ns = namespace.strip('/')
    return f'{ns}/' if ns else ''


@dataclass(frozen=True)
class Frames:
    """The frame ids of one robot."""

    prefix: str = ''

    @property
    def odom(self) -> str:
        return self.prefix + ODOM_FRAME

    @property
    def base(self) -> str:
        return self.prefix + BASE_FRAME

#: Joint names of the three wheels in JointState (index = wheel index of the kinematics).
WHEEL_JOINTS = ('wheel_0_joint', 'wheel_1_joint', 'wheel_2_joint')

#: Reliable, volatile, last 10: the default of rclpy publishers, of RViz's goal tool and of
#: ``ros2 bag record``'s subscriptions.
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


@dataclass(frozen=True)
class TopicDef:
    name: str           # relative name
    type: type          # message class
    qos: QoSProfile
    frame: str          # header.frame_id ('' = no header)
    unit: str
    description: str

    def publisher(self, node):
        """``node.create_publisher`` for this topic, with its type, name and QoS."""
        return node.create_publisher(self.type, self.name, self.qos)

    def subscription(self, node, callback, depth: int | None = None, raw: bool = False):
        """``node.create_subscription`` for this topic, with its type, name and QoS;
        ``depth`` replaces the QoS's queue depth (a measuring reader that must lose nothing);
        ``raw``: the callback gets the serialized message (bytes)."""
        qos = self.qos
        if depth is not None:
            qos = copy.copy(self.qos)
            qos.depth = depth
        return node.create_subscription(self.type, self.name, callback, qos, raw=raw)

    @property
    def type_name(self) -> str:
        """'pkg/msg/Name', as rosbag2 and ros2 topic spell it."""
        mod = self.type.__module__.split('.')[0]
        return f'{mod}/msg/{self.type.__name__}'


GOAL_POSE = TopicDef(
    'goal_pose', PoseStamped, RELIABLE, ODOM_FRAME, 'm; yaw as quaternion',
    'Target pose, as RViz "2D Goal Pose" sends it: in the robot\'s odom (empty = odom) or '
    'in any frame /tf and /tf_static connect to it (e.g. map); transformed once, on arrival.')
CMD_VEL = TopicDef(
    'cmd_vel', Twist, RELIABLE, BASE_FRAME, 'm/s (linear.x, linear.y), rad/s (angular.z)',
    'Desired body twist in base_link; the agent publishes it, Nav2 or teleop may instead.')
#: The same topic as TwistStamped (Nav2 with enable_stamped_cmd_vel, teleop with stamped:=true):
#: agent and hwcomm take it with their parameter ``cmd_vel_stamped``.
CMD_VEL_STAMPED = replace(CMD_VEL, type=TwistStamped,
                          description=CMD_VEL.description + ' Stamped variant.')
CMD_VEL_TELEOP = TopicDef(
    'cmd_vel_teleop', Twist, RELIABLE, BASE_FRAME, 'm/s (linear.x, linear.y), rad/s (angular.z)',
    'A teleop body twist in base_link (teleop_twist_keyboard, a joystick: remap its cmd_vel '
    'here): hwcomm executes it before cmd_vel and motion_plan while the newest is at most '
    'teleop_timeout old, as twist_mux would; the agent keeps its goal meanwhile.')
CMD_VEL_TELEOP_STAMPED = replace(CMD_VEL_TELEOP, type=TwistStamped)
MOTION_PLAN = TopicDef(
    'motion_plan', MultiDOFJointTrajectory, RELIABLE, ODOM_FRAME,
    'm, rad (transforms); m/s, rad/s over the floor in odom (velocities); s',
    'The agent\'s time_optimal plan (plan_output plan), sent on each camera frame from then on: '
    'header.stamp = when the first point is in effect at the wheels, joint_names = '
    '[base_link]; per point transforms[0] = planned pose, velocities[0] = planned twist '
    '(linear in odom, angular.z), time_from_start. hwcomm evaluates it at its own cycle '
    '(linear between points, rest after the last) while it is its newest input; a later '
    'cmd_vel takes over, and a later plan from cmd_vel.')
CMD_VEL_EXECUTED = TopicDef(
    'cmd_vel_executed', TwistStamped, RELIABLE, BASE_FRAME, 'm/s, rad/s',
    'Body twist HWcomm really applied (after limiter, chord-arc, saturation), '
    'stamped with the time it was put on the bus; fed back to the predictor.')
WHEEL_SETPOINTS = TopicDef(
    'wheel_setpoints', JointState, RELIABLE, BASE_FRAME, 'rad/s (velocity)',
    'Wheel angular speed setpoints sent to the motor boards, stamped when applied.')
ODOM = TopicDef(
    'odom', Odometry, RELIABLE, ODOM_FRAME, 'm, rad; twist m/s, rad/s in base_link',
    'Sensed pose (self-localisation), stamped with the time it was true, at camera rate.')
#: The simulated robot's true pose: a complete record at its rate, so 2 s of it queue.
TRUTH_QOS = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
GROUND_TRUTH = TopicDef(
    'ground_truth', Odometry, TRUTH_QOS, ODOM_FRAME, 'm, rad; twist m/s, rad/s in base_link',
    'Simulation only: the true, undelayed pose of the simulated robot, every sample at '
    'ground_truth_rate while something subscribes (a late tick also publishes the samples '
    'it missed, at their times).')
PREDICTED_POSE = TopicDef(
    'predicted_pose', PoseStamped, RELIABLE, ODOM_FRAME, 'm; yaw as quaternion',
    'The pose the agent predicted for the instant its command takes effect (the stamp).')
EMERGENCY_STOP = TopicDef(
    'emergency_stop', Bool, RELIABLE, '', 'true = stop',
    'true: hwcomm sends zero setpoints at once (no limiter) and holds them until false, '
    'and the agent drops its goal and refuses new ones until false (after the release the '
    'robot moves only on a new goal or a fresh cmd_vel); reliable and volatile, so '
    '`ros2 topic pub` and any publisher match.')
DIAGNOSTICS = TopicDef(
    '/diagnostics', DiagnosticArray, RELIABLE, '', '-',
    'Node health, on the standard aggregate topic (absolute, as diagnostic_aggregator and '
    'rqt_robot_monitor expect; the status names carry each node\'s namespace).')
#: Fault drills only: fake_odometry's odom remapped here, and relayed to ``odom`` by the
#: drill, which can then silence it (``cambada_motion.tools.drills.faults``).
ODOM_UNRELAYED = replace(ODOM, name='odom_unrelayed',
                         description='Fault drills: the simulated camera before the relay.')
#: Benchmark only: the raw rclpy two-process ping (``cambada_motion.tools.benchmark.ping``), the same
#: type and QoS as cmd_vel_executed.
PING = TopicDef('benchmark_ping', TwistStamped, RELIABLE, BASE_FRAME, 's (stamp)',
                'Benchmark only: a TwistStamped stamped when published, for the raw hop.')
CLOCK = TopicDef(
    '/clock', Clock, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT), '', 's',
    'Simulated time, when nodes run with use_sim_time (absolute by ROS convention).')
#: Reliable, volatile, deep: the lockstep driver's topics (none of their messages may go).
LOCKSTEP_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
LOCKSTEP_ROUND = TopicDef(
    '/lockstep_round', String, LOCKSTEP_QOS, '', 'JSON',
    'The lockstep clock driver\'s rounds (docs/simulated-time.md): JSON with the round, the '
    'simulated time (ns), the nodes that run in it and the messages published per topic so '
    'far. Absolute: one driver for every robot.')
LOCKSTEP = TopicDef(
    '/lockstep', String, LOCKSTEP_QOS, '', 'JSON',
    'Lockstep nodes\' reports to the clock driver, one per round run (docs/'
    'simulated-time.md): JSON with the node, the round, its clock and next timer due (ns), '
    'busy, and per topic the messages taken (sub) and published (pub). Absolute.')

#: As tf2_ros's TransformBroadcaster and TransformListener: reliable, volatile, last 100.
TF_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: As tf2_ros's static broadcaster and listener: reliable, transient local (latched).
TF_STATIC_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF = TopicDef(
    '/tf', TFMessage, TF_QOS, ODOM_FRAME, 'm; rotation as quaternion',
    'odom -> base_link (REP 105) from the node that publishes the pose (fake_odometry, or '
    'the agent with publish_tf), at the camera rate, stamped as odom, frames with the '
    'robot\'s frame_prefix; the agent also reads it to take goals in other frames. '
    'Absolute, as tf2 expects (one tree for all robots); remapped into the namespace, '
    'tf, for a tree per robot (NAMESPACED_TF_REMAPS, the launch file\'s namespaced_tf).')
TF_STATIC = TopicDef(
    '/tf_static', TFMessage, TF_STATIC_QOS, '', 'm; rotation as quaternion',
    'Read by the agent: static transforms such as map -> odom, for goals in other frames. '
    'Absolute and latched, as tf2 expects; tf_static in the namespace as /tf is.')

#: A team on one machine with a TF tree per robot (as Nav2's multi-robot bringup does): each
#: robot's nodes remap /tf and /tf_static into their namespace, so an agent reads its own
#: robot's transforms, not every robot's (the shared tree costs each agent N times the
#: messages). (from, to) pairs: ``--ros-args -r from:=to``, the launch file's
#: ``namespaced_tf:=true``.
NAMESPACED_TF_REMAPS = tuple((t.name, t.name.lstrip('/')) for t in (TF, TF_STATIC))

@dataclass(frozen=True)
class ActionDef:
    name: str           # relative name
    type: type | None   # action class (None: its package is not installed)
    type_name: str      # 'pkg/action/Name'
    description: str


NAVIGATE_TO_POSE = ActionDef(
    'navigate_to_pose', NavigateToPose, 'nav2_msgs/action/NavigateToPose',
    'A goal pose, as Nav2\'s bt_navigator takes it (nav2_simple_commander goToPose, RViz\'s '
    'Nav2 Goal): pose in any TF-connected frame; behavior_tree ignored. Feedback on each '
    'camera frame; the result says how it ended (NAVIGATE_ERRORS).')
#: error_code of an aborted navigate_to_pose goal: Nav2's codes where it has one (its
#: later releases name 9002 and 9003 so), cambada_motion's above them
NAVIGATE_ERRORS = {
    'none': 0,              # succeeded, or cancelled
    'unknown': 9000,
    'tf_error': 9002,       # the goal's frame is not connected to odom
    'timeout': 9003,        # not arrived within the move's timeout (core/navigation.py)
    'refused': 9100,        # too far away, not finite
    'emergency_stop': 9101,  # engaged before or during the goal
    'odom_stale': 9102,     # no odometry for odom_timeout
    'preempted': 9103,      # a newer goal (action or goal_pose) took over
}

ALL_TOPICS = (GOAL_POSE, CMD_VEL, CMD_VEL_TELEOP, MOTION_PLAN, CMD_VEL_EXECUTED, WHEEL_SETPOINTS, ODOM, GROUND_TRUTH,
              PREDICTED_POSE, EMERGENCY_STOP, DIAGNOSTICS, TF, TF_STATIC)


#: Other types a topic may carry, by name (the recorder records what is offered).
VARIANTS = {CMD_VEL.name: (CMD_VEL, CMD_VEL_STAMPED),
            CMD_VEL_TELEOP.name: (CMD_VEL_TELEOP, CMD_VEL_TELEOP_STAMPED)}
