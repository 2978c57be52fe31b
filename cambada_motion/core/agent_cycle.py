"""One agent cycle: sensed pose + executed commands -> predicted pose -> desired twist.

Time model (see README, "Where the delay lives"): a pose sensed (true) at ``t_sensed``
is received later; a command computed ``now`` takes effect on the wheels at
``now + actuation_delay`` (which includes the wait for HWcomm's next cycle). With the
predictor on, the controller acts on the pose predicted for that instant from the
executed commands (:mod:`cambada_motion.core.predictor`); with it off, on the sensed
pose, as without the paper's §3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .controller import PoseController
from .geometry import Pose2D
from .predictor import CommandHistory, ExecutedCommand, predict_pose


@dataclass(frozen=True)
class AgentOutput:
    command: tuple[float, float, float]   # body twist for cmd_vel
    predicted: Pose2D                     # pose the command was computed for
    t_target: float                       # when that pose is expected (s)


class AgentCycle:
    def __init__(self, controller: PoseController, actuation_delay: float,
                 use_predictor: bool = True, history_horizon: float = 2.0,
                 feedback_timeout: float = 0.5):
        self.controller = controller
        self.actuation_delay = actuation_delay
        self.use_predictor = use_predictor
        self.history = CommandHistory(history_horizon)
        self.goal: Pose2D | None = None
        self.sensed: Pose2D | None = None
        self.t_sensed = -math.inf
        #: Executed commands older than this (s) mean HWcomm stopped: the motor boards
        #: have stopped the wheels, so the buffer is cleared and the robot predicted still.
        self.feedback_timeout = feedback_timeout
        self.resets = 0

    def set_goal(self, goal: Pose2D) -> None:
        self.goal = goal
        self.controller.reset()

    def on_pose(self, pose: Pose2D, t_sensed: float) -> bool:
        """A sensed pose; one not newer than the last (out of order, duplicated) is refused."""
        if t_sensed <= self.t_sensed:
            return False
        self.sensed = pose
        self.t_sensed = t_sensed
        return True

    def on_executed(self, cmd: ExecutedCommand) -> bool:
        """An executed command; after a gap longer than ``feedback_timeout`` (HWcomm
        restarted) the buffer starts clean. Out-of-order and duplicated ones are refused."""
        newest = self.history.newest_stamp
        if newest is not None and cmd.stamp - newest > self.feedback_timeout:
            self.reset_history()
        return self.history.add(cmd)

    def reset_history(self) -> None:
        if len(self.history):
            self.resets += 1
        self.history.clear()

    def feedback_stale(self, now: float) -> bool:
        newest = self.history.newest_stamp
        return newest is None or now - newest > self.feedback_timeout

    def step(self, now: float, dt: float) -> AgentOutput | None:
        """None until a pose and a goal are known."""
        if self.sensed is None or self.goal is None:
            return None
        t_target = now + self.actuation_delay
        if self.feedback_stale(now):
            self.reset_history()     # no HWcomm: nothing moves the robot any more
        if self.use_predictor:
            pose = predict_pose(self.sensed, self.t_sensed, t_target, self.history,
                                self.actuation_delay)
        else:
            pose = self.sensed
        newest = self.history.newest
        velocity = (newest.vx, newest.vy, newest.w) if newest is not None else (0.0, 0.0, 0.0)
        cmd = self.controller.compute(pose, self.goal, dt, velocity)
        return AgentOutput(cmd, pose, t_target)
