"""Read a rosbag2 (MCAP or sqlite3) of the suite's topics into numpy arrays, with rosbags.

Topic names come from :mod:`msg_defs` (prefixed with the robot's namespace). Times are the
messages' header stamps in seconds: the time a pose was true, a command was applied, a
prediction is for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

import msg_defs

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _t(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


@dataclass
class Series:
    """Columns of one topic; ``t`` sorted ascending."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cols: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, k: str) -> np.ndarray:
        return self.cols[k]

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class RunData:
    truth: Series        # ground_truth (or odom when there is none): x, y, yaw, vx, vy, w
    odom: Series         # x, y, yaw
    executed: Series     # vx, vy, w (base_link)
    predicted: Series    # x, y, yaw at the stamp
    setpoints: Series    # w0, w1, w2
    goals: list[tuple[float, float, float, float]]   # (t, x, y, yaw)
    truth_is_odom: bool = False


def _pack(rows: list[tuple], names: tuple[str, ...]) -> Series:
    if not rows:
        return Series(np.zeros(0), {n: np.zeros(0) for n in names})
    rows.sort(key=lambda r: r[0])
    arr = np.asarray(rows, dtype=float)
    return Series(arr[:, 0], {n: arr[:, i + 1] for i, n in enumerate(names)})


def read_run(path: str, namespace: str = '') -> RunData:
    ns = namespace.rstrip('/')

    def name(topic: msg_defs.TopicDef) -> str:
        return f'{ns}/{topic.name}' if ns else f'/{topic.name}'

    want = {name(t): t for t in (msg_defs.GROUND_TRUTH, msg_defs.ODOM, msg_defs.CMD_VEL_EXECUTED, msg_defs.PREDICTED_POSE,
                                 msg_defs.WHEEL_SETPOINTS, msg_defs.GOAL_POSE)}
    rows: dict[str, list] = {t.name: [] for t in want.values()}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in want]
        for conn, _, raw in reader.messages(connections=conns):
            topic = want[conn.topic]
            m = _TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            if topic in (msg_defs.GROUND_TRUTH, msg_defs.ODOM):
                p, tw = m.pose.pose, m.twist.twist
                rows[topic.name].append((_t(m.header), p.position.x, p.position.y,
                                         _yaw(p.orientation), tw.linear.x, tw.linear.y,
                                         tw.angular.z))
            elif topic is msg_defs.CMD_VEL_EXECUTED:
                rows[topic.name].append((_t(m.header), m.twist.linear.x, m.twist.linear.y,
                                         m.twist.angular.z))
            elif topic in (msg_defs.PREDICTED_POSE, msg_defs.GOAL_POSE):
                rows[topic.name].append((_t(m.header), m.pose.position.x, m.pose.position.y,
                                         _yaw(m.pose.orientation)))
            elif topic is msg_defs.WHEEL_SETPOINTS:
                rows[topic.name].append((_t(m.header), *list(m.velocity)[:3]))
    pose_cols = ('x', 'y', 'yaw', 'vx', 'vy', 'w')
    truth = _pack(rows[msg_defs.GROUND_TRUTH.name], pose_cols)
    odom = _pack(rows[msg_defs.ODOM.name], pose_cols)
    truth_is_odom = len(truth) == 0
    if truth_is_odom:
        truth = odom
    return RunData(truth=truth, odom=odom,
                   executed=_pack(rows[msg_defs.CMD_VEL_EXECUTED.name], ('vx', 'vy', 'w')),
                   predicted=_pack(rows[msg_defs.PREDICTED_POSE.name], ('x', 'y', 'yaw')),
                   setpoints=_pack(rows[msg_defs.WHEEL_SETPOINTS.name], ('w0', 'w1', 'w2')),
                   goals=sorted(rows[msg_defs.GOAL_POSE.name]), truth_is_odom=truth_is_odom)


#: Pose message types estimate_delay reads, and command types (a Twist has no stamp: its
#: receive time stands in).
POSE_TYPES = ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseStamped',
              'geometry_msgs/msg/PoseWithCovarianceStamped')
TWIST_TYPES = ('geometry_msgs/msg/TwistStamped', 'geometry_msgs/msg/Twist')


@dataclass
class DelaySeries:
    """What the delay estimator needs from a bag, times in seconds.

    ``pose_received`` is the bag's receive time of each pose (when it was available to
    the graph); ``pose_stamp`` its header stamp (for the suite's odom: when it was true).
    """

    cmd_t: np.ndarray
    cmd: np.ndarray            # (K, 3): vx, vy, w
    pose_received: np.ndarray
    pose_stamp: np.ndarray
    pose: np.ndarray           # (N, 3): x, y, yaw
    cmd_stamped: bool


def read_delay_series(path: str, pose_topic: str, cmd_topic: str) -> DelaySeries:
    """Executed commands and sensed poses of a bag (full topic names, e.g. /odom)."""
    cmds, poses = [], []
    stamped = True
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for topic, allowed in ((pose_topic, POSE_TYPES), (cmd_topic, TWIST_TYPES)):
            if topic not in types:
                raise ValueError(f'{path} has no topic {topic} (it has: '
                                 f'{", ".join(sorted(types)) or "none"})')
            if types[topic] not in allowed:
                raise ValueError(f'{topic} is a {types[topic]}; expected one of '
                                 f'{", ".join(allowed)}')
        conns = [c for c in reader.connections if c.topic in (pose_topic, cmd_topic)]
        for conn, received, raw in reader.messages(connections=conns):
            m = _TYPESTORE.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == cmd_topic:
                if conn.msgtype.endswith('TwistStamped'):
                    t, tw = _t(m.header), m.twist
                else:
                    t, tw, stamped = received * 1e-9, m, False
                cmds.append((t, tw.linear.x, tw.linear.y, tw.angular.z))
            else:
                p = m.pose.pose if conn.msgtype != 'geometry_msgs/msg/PoseStamped' else m.pose
                poses.append((received * 1e-9, _t(m.header), p.position.x, p.position.y,
                              _yaw(p.orientation)))
    if not cmds or not poses:
        raise ValueError(f'{path}: {len(cmds)} messages on {cmd_topic}, {len(poses)} on '
                         f'{pose_topic}; need both')
    c = np.asarray(sorted(cmds), dtype=float)
    p = np.asarray(sorted(poses), dtype=float)
    return DelaySeries(c[:, 0], c[:, 1:4], p[:, 0], p[:, 1], p[:, 2:5], stamped)
