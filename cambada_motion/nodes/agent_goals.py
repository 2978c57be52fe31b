"""The agent's goals: ``goal_pose`` (a topic) and ``navigate_to_pose`` (Nav2's
NavigateToPose action), one goal at a time, the newest winning.

A goal from either is read and checked the same way (frame through TF, distance, the
emergency stop). An action goal then gets feedback on each control cycle (the pose, the
time so far, a lower bound of the time remaining and the distance remaining:
core/navigation.py) and ends

- succeeded when the robot stands on the goal (core/navigation.py: ``arrived``);
- aborted with ``msg_defs.NAVIGATE_ERRORS`` and a message: the frame unknown, the goal
  refused, the emergency stop engaged, the odometry stale, the move's timeout passed, or
  a newer goal (action or topic) taking over;
- cancelled on a client's cancel: the goal is dropped and the robot brakes to rest
  through hwcomm's limiter (the agent commands zero).

On arrival the agent goes quiet (one zero twist, then nothing on ``cmd_vel``) so that a
teleop or another controller can drive, unless ``hold_goal`` keeps it holding the pose.
"""
from __future__ import annotations

import math

from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

import msg_defs
from msg_defs.conversions import pose_stamped

from ..core import navigation
from ..core.validation import check_goal_distance
from .agent_inputs import read_goal
from .params import robot_from

ERR = msg_defs.NAVIGATE_ERRORS
NavigateToPose = msg_defs.NAVIGATE_TO_POSE.type


class _ActionGoal:
    def __init__(self, handle, now: float):
        self.handle = handle
        self.goal = None          # in odom, once taken
        self.start = now
        self.deadline = now + navigation.timeout(0.0)   # until the move's bound is known
        self.result = None        # set once, when it ends


class GoalIntake:
    def __init__(self, agent):
        self.agent = agent
        self.active: _ActionGoal | None = None
        self.server = None
        self._settle = navigation.Settle()
        if NavigateToPose is None:
            agent.get_logger().error(
                f'{msg_defs.NAVIGATE_TO_POSE.type_name} is not installed: no '
                f'{msg_defs.NAVIGATE_TO_POSE.name} action, goals on '
                f'{msg_defs.GOAL_POSE.name} only')
        else:
            self.server = ActionServer(agent, NavigateToPose, msg_defs.NAVIGATE_TO_POSE.name,
                                       execute_callback=lambda _h: NavigateToPose.Result(),
                                       goal_callback=lambda _req: GoalResponse.ACCEPT,
                                       handle_accepted_callback=self._accepted,
                                       cancel_callback=lambda _h: CancelResponse.ACCEPT)
        msg_defs.GOAL_POSE.subscription(agent, lambda msg: self.take(msg, None))

    # --- goals from either ----------------------------------------------------------------
    def take(self, msg: PoseStamped, action: _ActionGoal | None) -> tuple[int, str] | None:
        """Reads, checks and sets the goal ``msg``; ``action``: the action goal it comes
        from (None: goal_pose). (error code, reason) if it is refused."""
        a, p = self.agent, self.agent.params
        source = msg_defs.NAVIGATE_TO_POSE.name if action else msg_defs.GOAL_POSE.name
        goal, err, code = read_goal(msg, p['max_coordinate']), None, ERR['refused']
        if isinstance(goal, str):
            goal, err = None, goal
        else:
            goal, err = a.tf.in_odom(goal, msg.header.frame_id, a._now(), p['tf_max_age'])
            code = ERR['tf_error'] if err else code
        sensed = a.core.sensed
        if not err:
            err = check_goal_distance(f'{source}.pose.position', goal.x, goal.y,
                                      (sensed.x, sensed.y) if sensed else None,
                                      p['max_goal_distance'])
        if not err and a.core.emergency_stop:
            err, code = ('emergency stop engaged: goal refused (send it again after the '
                         'release)'), ERR['emergency_stop']
        if err:
            a._reject(source, err + (' (the current goal is kept)' if a.core.goal else ''))
            return code, err
        self.end(ERR['preempted'], f'preempted by a newer goal on {source}')
        a.core.set_goal(goal)
        self._settle.reset()
        a.counts_seen['goal'] += 1
        if action is not None:
            action.goal = goal
            self.active = action
        where = '' if msg.header.frame_id in ('', a.frames.odom) else \
            f' (given in {msg.header.frame_id})'
        a.get_logger().info(f'new goal x={goal.x:.3f} y={goal.y:.3f} yaw={goal.theta:.3f} in '
                            f'{a.frames.odom}{where}, on {source}')
        if a._odom_received_at is None:
            a.get_logger().warning(
                f'a goal, but no {msg_defs.ODOM.name} has come yet: the robot does not move '
                'until it comes (is the pose source running, in this namespace?)', once=True)
        if p['control_trigger'] == 'odom' and a.odom_fresh(a._now()):
            a._cycle()   # act now, not at the next camera frame (up to a period later)
        return None

    # --- the action -----------------------------------------------------------------------
    def _accepted(self, handle) -> None:
        """A goal accepted: executing at once, and driven by the control cycles. (rclpy's
        way, an execute coroutine awaiting the goal's end, is re-run by its executor on
        every spin: 85 % of a core measured. So the goal enters EXECUTING here, and the
        server's execute path runs only at the end, to deliver the result.)"""
        handle._update_state(_rclpy.GoalEvent.EXECUTE)
        a = self.agent
        start = a.core.sensed
        action = _ActionGoal(handle, a._now())
        refused = self.take(handle.request.pose, action)
        if refused is not None:
            self._finish(action, 'aborted', *refused)
        elif start is not None:     # without a pose yet the odometry's timeout applies
            action.deadline = action.start + navigation.timeout(self._bound(start, action.goal))

    def _finish(self, act: _ActionGoal, outcome: str, code: int, message: str) -> None:
        handle = act.handle
        if handle.is_active:
            {'succeeded': handle.succeed, 'canceled': handle.canceled}.get(
                outcome, handle.abort)()
        act.result = NavigateToPose.Result(error_code=code, error_msg=message)
        self.server.notify_execute(handle, lambda _h: act.result)

    def end(self, code: int, message: str, outcome: str = 'aborted') -> None:
        """Ends the running action goal (if any) so."""
        act, self.active = self.active, None
        if act is not None and act.result is None:
            self._finish(act, outcome, code, message)
            text = f'{msg_defs.NAVIGATE_TO_POSE.name}: {outcome}' + (
                f' ({code}): {message}' if code else f': {message}')
            # one call site per severity: rclpy's logger raises ValueError when a line
            # that logged at one severity logs at another
            if outcome == 'succeeded':
                self.agent.get_logger().info(text)
            else:
                self.agent.get_logger().warning(text)

    def on_cycle(self, now: float, out) -> bool:
        """After a control cycle with output ``out`` (None: no pose or goal yet): feedback,
        and how the goal stands. True = the goal is over (arrived, cancelled, timed out):
        the agent drops it, commands zero once and goes quiet."""
        a, p = self.agent, self.agent.params
        act, goal = self.active, a.core.goal
        if act is not None and act.handle.is_cancel_requested:
            self.end(ERR['none'], 'cancelled: braking to rest', 'canceled')
            return True
        if out is None or goal is None:
            return False
        newest = a.core.history.newest
        velocity = (newest.vx, newest.vy, newest.w) if newest is not None else (0.0,) * 3
        at_goal = self._settle.update(now, navigation.arrived(
            a.core.sensed, out.predicted, goal, velocity, p['goal_tolerance_xy'],
            p['goal_tolerance_yaw']))
        if act is not None:
            if at_goal:
                self.end(ERR['none'], 'arrived', 'succeeded')
            elif now > act.deadline:
                self.end(ERR['timeout'], f'not arrived within {act.deadline - act.start:.1f} s '
                         '(the move\'s timeout): braking to rest')
                return True
            else:
                self._feedback(act, now, out.predicted)
        return at_goal and not p['hold_goal']

    def _bound(self, pose, goal) -> float:
        r = robot_from(self.agent.params.values)
        return navigation.time_remaining(pose, goal, r.rim_speed, r.max_linear_accel,
                                         r.max_angular_speed, r.max_angular_accel)

    def _feedback(self, act: _ActionGoal, now: float, pose) -> None:
        fb = NavigateToPose.Feedback()
        fb.current_pose = pose_stamped(now, pose.x, pose.y, pose.theta,
                                       self.agent.frames.odom)
        fb.navigation_time = _duration(now - act.start)
        fb.estimated_time_remaining = _duration(self._bound(pose, act.goal))
        fb.distance_remaining = float(math.hypot(act.goal.x - pose.x, act.goal.y - pose.y))
        act.handle.publish_feedback(fb)

    def on_emergency_stop(self) -> None:
        self.end(ERR['emergency_stop'], 'emergency stop engaged: goal dropped')

    def on_odom_stale(self) -> bool:
        """The odometry is stale: an action goal ends (True: drop the goal); a topic goal
        is kept for when it returns."""
        if self.active is None:
            return False
        self.end(ERR['odom_stale'], f"no {msg_defs.ODOM.name} for "
                 f"{self.agent.params['odom_timeout']} s: goal dropped, robot stopped")
        return True

    def close(self) -> None:
        self.end(ERR['unknown'], 'the agent is shutting down')
        if self.server is not None:
            self.server.destroy()


def _duration(seconds: float):
    from builtin_interfaces.msg import Duration
    s = max(0.0, seconds)
    return Duration(sec=int(s), nanosec=int((s - int(s)) * 1e9))
