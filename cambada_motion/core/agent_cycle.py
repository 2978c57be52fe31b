"""One agent cycle: sensed pose + executed commands -> predicted pose -> desired twist.

**The timing model** (the one statement of it; docs/timing.md says
the same). Each delay is counted once, from stamps:

* *sensing* d_s: a pose true at t is received later; with ``use_odom_stamps`` its
  stamp says t (the agent never needs d_s itself).
* *bus to wheel* d_a (``actuation_delay``, shared with the simulated robot): setpoints
  put on the CAN bus at s move the wheels from s + d_a. ``cmd_vel_executed`` is stamped
  with s, so the predictor applies each executed command from its stamp + d_a until
  the next one takes over (:func:`~cambada_motion.core.predictor.predict_pose`).
* *HWcomm's wait* (from the command to the cycle that puts it on the bus: up to one
  ``cycle_period`` with a free-running cycle, the middleware's hop when HWcomm runs a
  cycle on each fresh command): the agent computes a command ``now`` for the pose it
  predicts at ``now + d_a`` — where the robot will be when setpoints put on the bus
  now take effect — and HWcomm turns the command back by the rotation executed between
  the command's stamp (or arrival) and its cycle
  (:class:`~cambada_motion.core.hwcomm_cycle.HwcommCycle`). So the agent needs d_a
  alone, and nothing of HWcomm's cycle.
* *the floor's slip lag* (``slip_lag``, learned with ``delay_estimation: adapt``): on a
  floor whose traction is near the acceleration limit the base follows the wheels'
  translation that much late, their rotation not. The agent then predicts and plans the
  wheels' pose, and takes a camera's position as where the wheels had the base slip_lag
  before its frame.

Without trustworthy stamps (``use_odom_stamps: false``) the node takes the pose as true
at its receipt - d_s (``sensing_delay``): it then predicts over d_s + d_a, the paper's
single delay D.

With the predictor on, the controller acts on the pose predicted for ``now + d_a`` from
the executed commands (:mod:`cambada_motion.core.predictor`); with it off, on the
sensed pose, as without the paper's §3.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from statistics import median
from typing import Callable

from .controller import PoseController
from .geometry import Pose2D, rotate, wrap_angle
from .plan import MotionPlan, body_command
from .optimal_plan import PlanRefiner
from .pose_filter import PoseFilterConfig, blend, jumped, kalman_step
from .predictor import CommandHistory, ExecutedCommand, predict_pose, sensed_pose


#: A cycle on each camera frame: without a frame for this many control periods after the
#: last cycle (a camera dropout), the agent runs a cycle on its prediction alone, which
#: knows every command executed since the last frame. (Later than one period, so that a
#: frame that is a little late is not preempted.)
FALLBACK_DELAY = 1.1


@dataclass(frozen=True)
class AgentOutput:
    command: tuple[float, float, float]   # body twist for cmd_vel
    #: the pose predicted for t_target (the base's: on a slippery floor the command is
    #: computed for the wheels', where the base will be slip_lag later)
    predicted: Pose2D
    t_target: float                       # when that pose is expected: now + d_a (s)
    #: time_optimal's plan (from t_target), for HWcomm to evaluate; ``command`` is then
    #: its velocity at t_target, in base_link
    plan: MotionPlan | None = None


class AgentCycle:
    #: s of executed commands kept for the predictor (far more than any delay).
    HISTORY_HORIZON = 2.0

    def __init__(self, controller: PoseController, actuation_delay: float,
                 use_predictor: bool = True, history_horizon: float = HISTORY_HORIZON,
                 feedback_timeout: float = 0.5, refiner: PlanRefiner | None = None,
                 clock: Callable[[], float] | None = None,
                 pose_filter: PoseFilterConfig = PoseFilterConfig(),
                 bus_delay: float | None = None):
        #: the clock of ``now`` (the node's), read after planning: a plan from rest starts
        #: when it can be on the bus, instead of losing its beginning (see _new_plan)
        self.clock = clock
        #: time_optimal: the optimiser that refines each new plan while the robot drives it
        #: (:mod:`cambada_motion.core.optimal_plan`); None = the plans of plan_motion alone
        self.refiner = refiner
        self._new_goal = False
        self.history = CommandHistory(history_horizon)
        self.goal: Pose2D | None = None
        self.sensed: Pose2D | None = None
        self.t_sensed = -math.inf
        self.pose_noise = (0.0, 0.0)    # m, rad: the sensed pose's, after the filter
        #: the filtered pose's variances (m^2 per axis, rad^2); inf = none yet
        self._pose_var = (math.inf, math.inf)
        self._frame_gaps: deque[float] = deque(maxlen=8)   # s between the last frames
        self.camera_noise = (0.0, 0.0)  # m, rad: the camera's (the last pose's covariance)
        self.resets = 0
        #: time_optimal: plans made (a kept plan is not counted)
        self.replans = 0
        self.emergency_stop = False
        self._plan: MotionPlan | None = None
        #: the plan last sent to HWcomm, which it follows until the next one arrives (kept
        #: over a new goal or new settings, so that the next plan takes over from it)
        self._sent: MotionPlan | None = None
        self.reconfigure(controller, actuation_delay, use_predictor, feedback_timeout,
                         pose_filter, bus_delay, refiner)

    def reconfigure(self, controller: PoseController, actuation_delay: float,
                    use_predictor: bool = True, feedback_timeout: float = 0.5,
                    pose_filter: PoseFilterConfig = PoseFilterConfig(),
                    bus_delay: float | None = None,
                    refiner: PlanRefiner | None = None) -> None:
        """New settings; what was learned (the executed commands, the sensed pose, the
        goal) is kept, and the new controller starts on the goal from a clean state."""
        self.controller = controller
        self.refiner = refiner
        #: d_a in use, s: from setpoints put on the bus (the executed commands' stamps) to
        #: the motion they ask for (the robot's d_a, plus its motors' lag, or as measured
        #: while driving). Nothing else: HWcomm accounts for its own wait.
        self.actuation_delay = actuation_delay
        #: the robot's d_a, with which HWcomm samples a plan (None: the one in use). A plan
        #: goes out shifted by their difference, so that HWcomm puts each point on the bus
        #: actuation_delay before it is due.
        self.bus_delay = actuation_delay if bus_delay is None else bus_delay
        self.use_predictor = use_predictor
        #: Executed commands older than this (s) mean HWcomm stopped: the motor boards
        #: have stopped the wheels, so the buffer is cleared and the robot predicted still.
        self.feedback_timeout = feedback_timeout
        #: how each camera pose is fused with the prediction (core/pose_filter.py)
        self.pose_filter = pose_filter
        self.controller.reset()
        self._drop_plan()

    def set_actuation_delay(self, actuation_delay: float) -> None:
        """A new d_a in use (the delay measured while driving); nothing else changes."""
        self.actuation_delay = actuation_delay

    #: s the floor moves the base later than the wheels turn (slip below its traction,
    #: core/traction_estimation.py): the translation only, never the rotation. The
    #: predictor then gives the wheels' pose, where the base will be that much later;
    #: plans and control are made for it, and the base follows them that much late.
    slip_lag = 0.0

    def set_slip_lag(self, slip_lag: float) -> None:
        self.slip_lag = slip_lag

    def _predict(self, t: float) -> Pose2D:
        return predict_pose(self.sensed, self.t_sensed, t, self.history, self.actuation_delay,
                            self.slip_lag)

    def _base(self, t: float, pose: Pose2D) -> Pose2D:
        """The base's pose at ``t`` where ``pose`` is the wheels' (the same without slip)."""
        if self.slip_lag <= 0.0 or not self.use_predictor:
            return pose
        return sensed_pose(self.sensed, self.t_sensed, t, self.history, self.actuation_delay,
                           self.slip_lag)

    def _for_hwcomm(self, plan: MotionPlan) -> MotionPlan:
        """``plan`` as HWcomm is to sample it: HWcomm takes a point due at t to the bus at
        t - bus_delay, the agent wants it there at t - actuation_delay."""
        shift = self.actuation_delay - self.bus_delay
        return plan if abs(shift) < 1e-12 else replace(plan, t0=plan.t0 - shift)

    def _drop_plan(self) -> None:
        """time_optimal: the plan and any answer the optimiser owes for it are void."""
        self._plan = None
        if self.refiner is not None:
            self.refiner.reset()

    def set_goal(self, goal: Pose2D) -> bool:
        """A new goal; refused (False) while the emergency stop is engaged."""
        if self.emergency_stop:
            return False
        self.goal = goal
        self.controller.reset()
        self._drop_plan()
        self._new_goal = True
        return True

    def set_emergency_stop(self, active: bool) -> Pose2D | None:
        """Engaged: the goal is dropped (returned, None if there was none) and new goals
        are refused until the release. Released: the agent stays idle until a new goal,
        so the robot never resumes an old one on its own."""
        dropped = None
        if active:
            dropped, self.goal = self.goal, None
            self.controller.reset()
            self._drop_plan()
            self._sent = None
        self.emergency_stop = active
        return dropped

    def on_pose(self, pose: Pose2D, t_sensed: float, std_xy: float = 0.0,
                std_yaw: float = 0.0) -> bool:
        """A sensed pose; one not newer than the last (out of order, duplicated) is refused.
        ``std_xy``, ``std_yaw``: the camera's noise (the message's covariance); with noise
        the pose is fused with the last one carried to ``t_sensed`` through the executed
        commands (:mod:`cambada_motion.core.pose_filter`), unless the last pose is older
        than ``feedback_timeout`` (then the filter starts again from this one)."""
        if t_sensed <= self.t_sensed:
            return False
        f = self.pose_filter
        prior = None
        noisy = (std_xy > 0.0 and f.model_error_xy > 0.0) or \
            (std_yaw > 0.0 and f.model_error_yaw > 0.0)
        if noisy and self.sensed is not None and \
                t_sensed - self.t_sensed <= self.feedback_timeout:
            prior = sensed_pose(self.sensed, self.t_sensed, t_sensed, self.history,
                                self.actuation_delay, self.slip_lag)
        frames = 1.0
        if prior is None or jumped(prior, pose, f):
            var = (math.inf, math.inf)    # the camera's pose as it is
        else:
            var = self._pose_var
            # the camera's periods the prior was carried over: more than one after lost
            # frames (the period: the median of the last intervals)
            gap = t_sensed - self.t_sensed
            if self._frame_gaps:
                frames = max(1.0, float(round(gap / median(self._frame_gaps))))
            self._frame_gaps.append(gap)
        k_xy, var_xy = kalman_step(var[0], f.model_error_xy, std_xy, frames)
        k_yaw, var_yaw = kalman_step(var[1], f.model_error_yaw, std_yaw, frames)
        if k_xy < 1.0 or k_yaw < 1.0:     # the gate was judged above (var: inf)
            pose = blend(prior, pose, k_xy, k_yaw)
        self.sensed = pose
        self.t_sensed = t_sensed
        self._pose_var = (var_xy, var_yaw)
        self.pose_noise = (math.sqrt(var_xy), math.sqrt(var_yaw))
        self.camera_noise = (std_xy, std_yaw)
        return True

    def on_executed(self, cmd: ExecutedCommand) -> bool:
        """An executed command; after a gap longer than ``feedback_timeout`` (HWcomm
        restarted) the buffer starts clean. Out-of-order and duplicated ones are refused."""
        newest = self.history.newest_stamp
        if newest is not None and cmd.stamp - newest > self.feedback_timeout:
            self.reset_history()
        return self.history.add(cmd)

    #: The newest executed command matches the last plan within this (m/s, rad/s): HWcomm
    #: is following it. (It samples each cycle's hold at its middle, a_max dt / 2 apart.)
    PLAN_FOLLOWED = (0.05, 0.1)

    def _followed(self, pose: Pose2D) -> MotionPlan | None:
        """The plan last sent, if HWcomm follows it: the newest executed command is the
        plan's velocity of its hold (within PLAN_FOLLOWED); else None."""
        newest, plan = self.history.newest, self._sent
        if newest is None or plan is None:
            return None
        then = plan.sample(newest.stamp + self.actuation_delay)
        if then is None:
            return None
        vx, vy = rotate(newest.vx, newest.vy, pose.theta)
        tol_v, tol_w = self.PLAN_FOLLOWED
        return plan if math.hypot(then[0] - vx, then[1] - vy) <= tol_v and \
            abs(then[2] - newest.w) <= tol_w else None

    def _plan_start_velocity(self, pose: Pose2D, t0: float) -> tuple[float, float, float]:
        """The velocity over the floor in effect at ``t0``, where the new plan starts.
        While HWcomm follows the last plan it is that plan's velocity at t0: the newest
        executed command is up to a cycle older, and starting from it would lose that
        cycle's acceleration at every replan. Otherwise the newest executed command."""
        newest = self.history.newest
        if newest is None:
            return 0.0, 0.0, 0.0
        plan = self._followed(pose)
        ours = plan.sample(t0) if plan is not None else None
        if ours is not None:
            return ours
        vx, vy = rotate(newest.vx, newest.vy, pose.theta)
        return vx, vy, newest.w

    #: While the pose predicted for t_target is within this (m, rad) of where the plan
    #: made before says the robot is then, that plan is kept and sent on (from t_target);
    #: beyond it, or at the plan's end, a new plan is made from the predicted pose.
    PLAN_KEPT = (0.003, 0.005)
    #: With the optimiser: up to this far off (m, rad), the plan is kept and corrected.
    PLAN_CORRECTED = (0.015, 0.03)
    #: A deviation below this many standard deviations of the sensed pose's noise (the
    #: camera's, after the pose filter) keeps the plan: noise is not a deviation.
    PLAN_NOISE = 2.0

    def _deviation(self, plan: MotionPlan, pose: Pose2D,
                   t: float) -> tuple[float, float, float] | None:
        """How far the robot is off ``plan`` (dx, dy, dtheta), judged where the executed
        commands end (their newest stamp + d_a, at most t): beyond, the predictor holds
        the newest command while the plan goes on accelerating, which is no deviation.
        Zero before HWcomm has executed any of the plan; None if it cannot be told."""
        newest = self.history.newest
        if newest is None or not plan.x:
            return None
        t_known = min(t, newest.stamp + self.actuation_delay)
        if t_known <= plan.t0:
            return 0.0, 0.0, 0.0
        s = plan.state(t_known)
        if s is None:
            return None
        known = self._predict(t_known) if self.use_predictor else pose
        return known.x - s[0], known.y - s[1], wrap_angle(known.theta - s[2])

    def _kept_plan(self, pose: Pose2D, t: float, now: float) -> MotionPlan | None:
        """The plan made before, from ``t``, if the robot follows it (see PLAN_KEPT).

        A replan from scratch on every frame is not the same plan: its choices (the cruise
        heading, the speed cap, when the turn begins) are made anew each time from a pose
        a cycle later and slip a little each time, and a turn planned to begin as late as
        the wheels allow then begins too late. Keeping the plan while the robot follows
        it makes the robot drive the plan that was made.

        With the optimiser, a deviation beyond PLAN_KEPT but within PLAN_CORRECTED (the
        robot drifts off a plan by a few mm/s: HWcomm's cycles come a little late on
        average, and a staircase that holds each velocity longer falls behind) keeps the
        plan too, and asks the optimiser for it corrected by the deviation, spliced in
        ``lead`` later; a replan from scratch would give up the optimum's path. Further
        off, it may go on shifted (:meth:`_shifted_plan`)."""
        plan = self._plan
        if plan is None or t >= plan.end:
            return None
        dev = self._deviation(plan, pose, t)
        if dev is None:
            return None
        off_xy, off_th = math.hypot(dev[0], dev[1]), abs(dev[2])
        # a deviation the pose's own noise explains is none (PLAN_NOISE of its std)
        tol_xy, tol_th = (max(t, self.PLAN_NOISE * n) for t, n in zip(self.PLAN_KEPT,
                                                                     self.pose_noise))
        if off_xy <= tol_xy and off_th <= tol_th:
            return plan.since(t)
        big_xy, big_th = self.PLAN_CORRECTED
        if self.refiner is not None and off_xy <= big_xy and off_th <= big_th and (
                self.refiner.correct(plan, dev, t, now)
                or plan.end - t < self.refiner.min_duration):
            # corrected, or too close to its end to be: finish it, then a new plan from
            # rest corrects what is left (replanning the last few tenths of a second from
            # poses that carry the camera's noise overshoots)
            return plan.since(t)
        return self._shifted_plan(plan, dev, pose, t, now)

    def _shifted_plan(self, plan: MotionPlan, dev: tuple[float, float, float],
                      pose: Pose2D, t: float, now: float) -> MotionPlan | None:
        """With the optimiser, a robot ``dev`` off ``plan``, too far to keep it, at a
        velocity the agent's own planner cannot start from (:meth:`PoseController.can_start`:
        it turns at the wheels' limit, as the optimum drives), goes on with the plan
        shifted by ``dev``, and the optimiser is asked for the plan from there. A plan of
        the agent's own would start slower than the robot, scaled into the wheels without
        its rotation (about 2 % later to the goal in the test of this).
        None where that does not apply (then a new plan is made)."""
        refiner = self.refiner
        if refiner is None or t >= plan.end - refiner.min_duration or \
                self.controller.can_start(pose, self._plan_start_velocity(pose, t)):
            return None
        self._plan = plan.since(t, *dev)
        refiner.planned(self._plan, self.goal, now)
        return self._plan

    #: s from a plan made to HWcomm's cycle that puts it on the bus (the hop, the cycle)
    PLAN_SEND = 0.002

    def _new_plan(self, pose: Pose2D, t: float) -> MotionPlan:
        """A new plan from the pose predicted for ``t``.

        From rest, the plan starts when it can be on the bus: planning takes time (up to
        tens of ms), and HWcomm samples a plan at its own clock, so a plan that began at t
        would lose its beginning and the robot would lag it from the start. With the
        ``clock`` read after planning, it starts then (+ PLAN_SEND); the robot stands
        meanwhile, so nothing else changes. Moving, HWcomm follows the plan last sent
        until the new one arrives, so the new one takes over from it PLAN_SWITCH later
        (:meth:`_plan_after`)."""
        followed = self._followed(pose)
        if followed is not None and followed.x and followed.end > t + self.PLAN_SWITCH \
                and any(followed.sample(t) or ()):
            return self._plan_after(followed, pose, t)
        velocity = self._plan_start_velocity(pose, t)
        plan = self.controller.plan(pose, self.goal, t, velocity,
                                    refined=self.refiner is not None and self.refiner.in_time())
        if self.clock is not None and not any(velocity):
            late = self.clock() + self.PLAN_SEND - (t - self.actuation_delay)
            if late > 0.0:
                rest = MotionPlan(t, (0.0, late), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0),
                                  (pose.theta,) * 2, (pose.x,) * 2, (pose.y,) * 2)
                plan = rest.spliced(replace(plan, t0=t + late))
        return plan

    #: s: a new plan made while HWcomm follows the last one (moving) takes over this long
    #: after t_target; until then it is the last one. HWcomm samples a plan at the middle
    #: of the hold its next cycle starts, up to 1.5 of its 10 ms periods after t_target,
    #: and the plan arrives PLAN_SEND after it is made: a plan that began at t_target
    #: would have its first samples replaced by the last plan's, and where it then
    #: accelerates at the limit the robot would stay that much behind it to its end.
    PLAN_SWITCH = 0.02

    def _plan_after(self, followed: MotionPlan, pose: Pose2D, t: float) -> MotionPlan:
        """A new plan from where ``followed``, the plan HWcomm follows, is PLAN_SWITCH
        after ``t`` (moved to the pose predicted for t, its velocity turned with the
        heading: MotionPlan.moved), that plan until then."""
        s = followed.state(t)
        head = followed.moved(pose.x - s[0], pose.y - s[1], wrap_angle(pose.theta - s[2]),
                              about=(s[0], s[1])).since(t)
        t_s = t + self.PLAN_SWITCH
        x, y, th, vx, vy, w = head.state(t_s)
        plan = self.controller.plan(Pose2D(x, y, th), self.goal, t_s, (vx, vy, w),
                                    refined=self.refiner is not None and self.refiner.in_time())
        return head.spliced(plan)

    def reset_history(self) -> None:
        self._sent = None             # HWcomm is gone: it follows nothing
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
            pose = self._predict(t_target)
        else:
            pose = self.sensed
        newest = self.history.newest
        velocity = (newest.vx, newest.vy, newest.w) if newest is not None else (0.0, 0.0, 0.0)
        if self.controller.plans:
            refiner = self.refiner
            if refiner is not None:
                if self._new_goal:
                    refiner.new_goal(pose, self.goal)
                    self._new_goal = False
                if self._plan is not None:
                    better = refiner.refined(self._plan, t_target, now)
                    if better is not None:
                        self._plan = better
            plan = self._kept_plan(pose, t_target, now)
            if plan is None:
                plan = self._plan = self._new_plan(pose, t_target)
                self.replans += 1
                if refiner is not None:
                    refiner.planned(plan, self.goal, now)
            self._sent = plan
            return AgentOutput(body_command(plan, t_target, pose.theta),
                               self._base(t_target, pose), t_target, self._for_hwcomm(plan))
        self._sent = None
        cmd = self.controller.compute(pose, self.goal, dt, velocity)
        return AgentOutput(cmd, self._base(t_target, pose), t_target)
