"""navigate_to_pose: Nav2's NavigateToPose action on the agent, driven with rclpy's
ActionClient over the real graph on the simulated clock (timeouts in simulated s); and
the generated type against Jazzy's definition."""
import json
import math
import os

import pytest
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient

import msg_defs
from cambada_motion.core.navigation import SETTLE
from msg_defs.conversions import yaw_to_quaternion
from graph_support import pose_of, ready, sim_probe, start_sim

NavigateToPose = msg_defs.NAVIGATE_TO_POSE.type
ERR = msg_defs.NAVIGATE_ERRORS
pytestmark = pytest.mark.skipif(NavigateToPose is None, reason='nav2_msgs is not installed')

#: Jazzy's nav2_msgs/action/NavigateToPose (navigation2, jazzy branch), field by field
JAZZY = {
    'Goal': {'pose': 'geometry_msgs/PoseStamped', 'behavior_tree': 'string'},
    'Result': {'error_code': 'uint16', 'error_msg': 'string'},
    'Feedback': {'current_pose': 'geometry_msgs/PoseStamped',
                 'navigation_time': 'builtin_interfaces/Duration',
                 'estimated_time_remaining': 'builtin_interfaces/Duration',
                 'number_of_recoveries': 'int16', 'distance_remaining': 'float'},
}
#: The RIHS01 type hash of that definition, as rosidl computes it (docs/reference.md)
TYPE_HASH = 'RIHS01_a56dba8a3234a1215e610180dc703ae25bbf406dded8b54887891c9732857eab'


def test_the_generated_type_is_jazzys_field_for_field():
    for part, fields in JAZZY.items():
        assert getattr(NavigateToPose, part).get_fields_and_field_types() == fields, part
    from ament_index_python.packages import get_package_share_directory
    path = os.path.join(get_package_share_directory('nav2_msgs'), 'action',
                        'NavigateToPose.json')
    with open(path) as f:
        hashes = json.load(f)['type_hashes']
    top = next(h['hash_string'] for h in hashes if h['type_name'] == 'nav2_msgs/action/NavigateToPose')
    assert top == TYPE_HASH


def _graph(graphs, tmp_path, domain_id, **agent):
    g = start_sim(graphs, tmp_path, domain_id, agent=agent)
    probe = sim_probe(domain_id=domain_id, graphs=[g],
                      topics=(msg_defs.GROUND_TRUTH, msg_defs.CMD_VEL, msg_defs.PREDICTED_POSE,
                              msg_defs.DIAGNOSTICS, msg_defs.ODOM, msg_defs.CMD_VEL_EXECUTED),
                      publishes=(msg_defs.GOAL_POSE, msg_defs.CMD_VEL, msg_defs.EMERGENCY_STOP,
                                 msg_defs.CMD_VEL_TELEOP))
    ready(probe)
    client = ActionClient(probe.node, NavigateToPose, msg_defs.NAVIGATE_TO_POSE.name)
    assert probe.wait_for(client.server_is_ready, 10.0)
    return probe, client


def _goal(x, y, yaw, frame='odom'):
    g = NavigateToPose.Goal()
    g.pose.header.frame_id = frame
    g.pose.pose.position.x, g.pose.pose.position.y = float(x), float(y)
    g.pose.pose.orientation = yaw_to_quaternion(yaw)
    return g


def _send(probe, client, goal, feedback=None):
    fut = None
    for _ in range(3):    # rclpy's client drops a response that beats its own bookkeeping
        try:              # of the request, or fails on it (ValueError): send again
            fut = client.send_goal_async(goal, feedback_callback=feedback)
        except ValueError:
            continue
        if probe.wait_for(fut.done, 2.0):
            break
    assert fut is not None and fut.done()
    handle = fut.result()
    assert handle.accepted
    return handle


def _result(probe, handle, timeout):
    fut = handle.get_result_async()
    assert probe.wait_for(fut.done, timeout), 'no result'
    return fut.result()


def _speed(probe):
    m = probe.last(msg_defs.GROUND_TRUTH)
    return math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y) if m else 0.0


def test_a_goal_succeeds_with_feedback_and_the_agent_then_goes_quiet(graphs, tmp_path,
                                                                     domain_id):
    probe, client = _graph(graphs, tmp_path, domain_id)
    try:
        fb = []
        handle = _send(probe, client, _goal(2.0, 0.0, math.pi / 2), lambda m: fb.append(m))
        res = _result(probe, handle, 8.0)
        assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.error_msg
        assert res.result.error_code == ERR['none']
        x, y, yaw = pose_of(probe.last(msg_defs.GROUND_TRUTH))
        assert math.hypot(x - 2.0, y) < 0.02 and abs(yaw - math.pi / 2) < 0.035
        assert len(fb) > 25                       # every camera frame of a 1.8 s move
        dist = [f.feedback.distance_remaining for f in fb]
        assert dist[0] > 1.5 and dist[-1] < 0.05
        left = [f.feedback.estimated_time_remaining for f in fb]
        assert left[0].sec + left[0].nanosec * 1e-9 > 1.0
        # the time counts up; the goal ends after a second on the goal (a frame less:
        # a goal sent again when the first response was dropped starts on the goal)
        ours = [f.feedback.navigation_time for f in fb if f.goal_id == handle.goal_id]
        times = [t.sec + t.nanosec * 1e-9 for t in ours]
        assert times == sorted(times) and times[-1] >= SETTLE - 0.05
        # arrived: one zero twist, then nothing on cmd_vel (teleop may drive)
        n = len(probe.get(msg_defs.CMD_VEL))
        probe.sleep(1.0)
        assert len(probe.get(msg_defs.CMD_VEL)) == n
        cmd = probe.last(msg_defs.CMD_VEL)
        assert (cmd.linear.x, cmd.linear.y, cmd.angular.z) == (0.0, 0.0, 0.0)
    finally:
        probe.close()


def test_cancel_brakes_to_rest_through_the_limiter(graphs, tmp_path, domain_id):
    probe, client = _graph(graphs, tmp_path, domain_id)
    try:
        handle = _send(probe, client, _goal(4.0, 0.0, 0.0))
        assert probe.wait_for(lambda: _speed(probe) > 1.5, 5.0)
        v, t0 = _speed(probe), probe.now()
        cancel = handle.cancel_goal_async()
        assert probe.wait_for(cancel.done, 2.0)
        res = _result(probe, handle, 2.0)
        assert res.status == GoalStatus.STATUS_CANCELED
        assert probe.wait_for(lambda: _speed(probe) < 0.01, 3.0)
        # the bound: the delay (0.165 s), a camera frame and a cycle, then v / a_max
        assert probe.now() - t0 < 0.165 + 0.04 + 0.01 + v / 3.0 + 0.05
        x, _, _ = pose_of(probe.last(msg_defs.GROUND_TRUTH))
        probe.sleep(1.0)
        assert abs(pose_of(probe.last(msg_defs.GROUND_TRUTH))[0] - x) < 0.005   # stays
    finally:
        probe.close()


def test_a_newer_goal_preempts_the_running_one(graphs, tmp_path, domain_id):
    probe, client = _graph(graphs, tmp_path, domain_id)
    try:
        # 5 m: still moving after a send that rclpy made us repeat (2 s lost)
        first = _send(probe, client, _goal(5.0, 0.0, 0.0))
        assert probe.wait_for(lambda: _speed(probe) > 0.5, 5.0)
        assert probe.send_goal(-1.0, 1.0, 0.0)             # on goal_pose
        res = _result(probe, first, 2.0)
        assert res.status == GoalStatus.STATUS_ABORTED
        assert res.result.error_code == ERR['preempted'] and 'goal_pose' in res.result.error_msg
        second = _send(probe, client, _goal(0.5, 0.5, 1.0))
        res2 = _result(probe, second, 8.0)
        assert res2.status == GoalStatus.STATUS_SUCCEEDED, res2.result.error_msg
        # a goal preempted by an action goal after one succeeded (the agent's log line
        # then changes severity: rclpy's logger refused that, and the newer goal was lost)
        third = _send(probe, client, _goal(2.5, 0.5, 0.0))
        assert probe.wait_for(lambda: _speed(probe) > 0.5, 5.0)
        fourth = _send(probe, client, _goal(0.0, 0.0, 0.0))
        res3 = _result(probe, third, 2.0)
        assert res3.status == GoalStatus.STATUS_ABORTED
        assert res3.result.error_code == ERR['preempted']
        assert 'navigate_to_pose' in res3.result.error_msg
        res4 = _result(probe, fourth, 8.0)
        assert res4.status == GoalStatus.STATUS_SUCCEEDED, res4.result.error_msg
    finally:
        probe.close()


def test_an_unknown_frame_and_the_emergency_stop_abort(graphs, tmp_path, domain_id):
    probe, client = _graph(graphs, tmp_path, domain_id)
    try:
        res = _result(probe, _send(probe, client, _goal(1.0, 0.0, 0.0, frame='nowhere')), 2.0)
        assert res.status == GoalStatus.STATUS_ABORTED
        assert res.result.error_code == ERR['tf_error'] and 'nowhere' in res.result.error_msg
        handle = _send(probe, client, _goal(3.0, 0.0, 0.0))
        assert probe.wait_for(lambda: _speed(probe) > 0.5, 5.0)
        stop = msg_defs.EMERGENCY_STOP.type()
        stop.data = True
        probe.publish(msg_defs.EMERGENCY_STOP, stop)
        res = _result(probe, handle, 2.0)
        assert res.status == GoalStatus.STATUS_ABORTED
        assert res.result.error_code == ERR['emergency_stop']
        refused = _result(probe, _send(probe, client, _goal(0.0, 0.0, 0.0)), 2.0)
        assert refused.result.error_code == ERR['emergency_stop']
    finally:
        probe.close()


def _twist(topic, vx, vy, w=0.0):
    msg = topic.type()
    msg.linear.x, msg.linear.y, msg.angular.z = float(vx), float(vy), float(w)
    return msg


def test_teleop_takes_over_and_the_agent_goes_on_to_its_goal(graphs, tmp_path, domain_id):
    """During a goal, cmd_vel_teleop drives (the agent's commands wait, its goal kept);
    0.5 s after teleop's last twist the agent drives to its goal from where teleop left
    the robot. Arrived, the agent is quiet: a twist on cmd_vel itself then drives."""
    probe, client = _graph(graphs, tmp_path, domain_id)
    try:
        handle = _send(probe, client, _goal(3.0, 0.0, 0.0))
        assert probe.wait_for(lambda: _speed(probe) > 0.5, 5.0)
        for _ in range(15):                           # 1.5 s of teleop: 0.5 m/s to the left
            probe.publish(msg_defs.CMD_VEL_TELEOP, _twist(msg_defs.CMD_VEL_TELEOP, 0.0, 0.5))
            probe.sleep(0.1)
        assert probe.diagnostic('hwcomm', 'teleop_active') == 'True'
        _, y, _ = pose_of(probe.last(msg_defs.GROUND_TRUTH))
        assert y > 0.3                                 # teleop drove it off the line
        res = _result(probe, handle, 10.0)
        assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.error_msg
        x, y, _ = pose_of(probe.last(msg_defs.GROUND_TRUTH))
        assert math.hypot(x - 3.0, y) < 0.02
        for _ in range(10):                            # 1 s at 0.5 m/s on cmd_vel
            probe.publish(msg_defs.CMD_VEL, _twist(msg_defs.CMD_VEL, 0.5, 0.0))
            probe.sleep(0.1)
        assert pose_of(probe.last(msg_defs.GROUND_TRUTH))[0] > x + 0.25
    finally:
        probe.close()
