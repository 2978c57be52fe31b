"""The whole loop in virtual time, without ROS: agent, HWcomm and the plant.

For unit tests of how the parts compose and for quick parameter sweeps. The ROS graph
runs the same core objects in separate processes; the experiments of the README go
through that graph, not through this module.

It models what the graph does, in exact virtual time: the camera captures every
``camera_period`` and delivers ``sensing_delay`` later (stamped with the capture time);
every message between the nodes (odom, cmd_vel, cmd_vel_executed) takes ``hop``; HWcomm's
regular cycle runs every ``cycle_period`` from ``hwcomm_offset``; the agent runs on its own
timer (``agent_trigger='timer'``, every ``agent_period``) or on each odom message
(``'odom'``); HWcomm also runs a cycle when a fresh command arrives (``hwcomm_on_cmd``)
and restarts its period there, at most once per period, as the nodes do (a plan that
starts within the period: at its start; a plan sent again unchanged: none).
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import Callable

from .agent_cycle import FALLBACK_DELAY, AgentCycle
from .geometry import Pose2D
from .hwcomm_cycle import HwcommCycle
from .plant import OmniPlant
from .predictor import ExecutedCommand

# Event kinds; at one instant they run in this order.
_ODOM, _EXECUTED, _AGENT, _FALLBACK, _CMD, _HWCOMM, _CAMERA = range(7)
AGENT_TRIGGERS = ('timer', 'odom')


@dataclass
class SimTrace:
    #: the true pose at every HWcomm cycle (t, pose)
    t: list[float] = field(default_factory=list)
    true_pose: list[Pose2D] = field(default_factory=list)
    # (t_target, predicted pose, true pose at t_target) for every agent cycle
    predictions: list[tuple[float, Pose2D, Pose2D]] = field(default_factory=list)
    #: (agent time, HWcomm cycle that first put it on the bus) per command
    command_to_bus: list[tuple[float, float]] = field(default_factory=list)


def simulate(agent: AgentCycle, hwcomm: HwcommCycle, plant: OmniPlant, *,
             agent_period: float, camera_period: float, sensing_delay: float,
             duration: float, goal: Pose2D, hop: float = 0.0, hwcomm_offset: float = 0.0,
             agent_trigger: str = 'timer', hwcomm_on_cmd: bool = False,
             single_delay: float | None = None,
             camera: Callable[[float, Pose2D], Pose2D | None] | None = None,
             camera_std: tuple[float, float] = (0.0, 0.0)) -> SimTrace:
    """Runs ``duration`` seconds of the loop (see the module doc) towards ``goal``.

    ``single_delay``: odom without trustworthy stamps (the agent's ``use_odom_stamps:
    false``): the pose is taken as true at its receipt - (single_delay - actuation_delay),
    i.e. receipt - sensing_delay, as the agent node does. ``camera(t, true pose)``: the
    pose the camera sees at ``t`` (noise), or None for a lost frame (a dropout);
    ``camera_std``: the noise (m, rad) the odometry's covariance reports to the agent."""
    if agent_trigger not in AGENT_TRIGGERS:
        raise ValueError(f'agent_trigger must be one of {AGENT_TRIGGERS}')
    period = hwcomm.config.cycle_period
    queue: list[tuple[float, int, int, object]] = []
    seq = 0

    def push(t, kind, payload=None):
        nonlocal seq
        if t <= duration + 1e-12:
            heapq.heappush(queue, (t, kind, seq, payload))
            seq += 1

    for i in range(int(duration / camera_period + 1e-9) + 1):
        push(i * camera_period, _CAMERA)
    generation = 0                # HWcomm's regular cycle: restarted by an extra one
    push(hwcomm_offset, _HWCOMM, (generation, False))
    # 'timer': a cycle every agent_period; 'odom': one on each frame, and the agent node's
    # fallback: a cycle on the prediction FALLBACK_DELAY periods after the last cycle
    # while no frame has come (a dropout)
    if agent_trigger == 'timer':
        for i in range(int(duration / agent_period + 1e-9) + 1):
            push(i * agent_period, _AGENT)
    cycles = 0                                    # agent cycles so far: a fallback's tag

    agent.set_goal(goal)
    trace = SimTrace()
    pending: list[tuple[float, Pose2D]] = []      # predictions to check at their t_target
    last_agent: float | None = None
    extra_since_regular = False
    waiting: list[float] = []                     # agent times of commands not yet on the bus

    def check_predictions(t):
        while pending and pending[0][0] <= t:
            tt, pp = heapq.heappop(pending)
            trace.predictions.append((tt, pp, plant.advance_to(tt)))

    while queue:
        t, kind, _, payload = heapq.heappop(queue)
        check_predictions(t)
        if kind == _CAMERA:
            seen = plant.advance_to(t)
            if camera is not None:
                seen = camera(t, seen)
            if seen is not None:
                push(t + sensing_delay + hop, _ODOM, (t, seen))
        elif kind == _ODOM:
            tc, pose = payload
            if single_delay is not None:
                tc = t - (single_delay - agent.actuation_delay)
            if agent.on_pose(pose, tc, *camera_std) and agent_trigger == 'odom':
                push(t, _AGENT)
        elif kind == _EXECUTED:
            agent.on_executed(payload)
        elif kind == _FALLBACK:
            if payload == cycles:                 # no cycle since: the frame is late
                push(t, _AGENT)
        elif kind == _AGENT:
            dt = agent_period if last_agent is None else max(t - last_agent, 1e-6)
            last_agent = t
            cycles += 1
            if agent_trigger == 'odom':
                push(t + FALLBACK_DELAY * agent_period, _FALLBACK, cycles)
            out = agent.step(t, dt)
            if out is not None:
                push(t + hop, _CMD, (out.command, t, out.plan))
                heapq.heappush(pending, (out.t_target, out.predicted))
        elif kind == _CMD:
            cmd, t_agent, plan = payload
            wait = 0.0
            if plan is not None:
                err = hwcomm.set_plan(plan, t)
                if err:
                    raise RuntimeError(f'plan refused: {err}')
                fresh = hwcomm.plan_changed       # not the plan in effect sent again
                wait = plan.t0 - hwcomm.config.actuation_delay - t
            else:
                hwcomm.set_command(*cmd, t, stamp=t_agent)
                fresh = True
            waiting.append(t_agent)
            if hwcomm_on_cmd and fresh and 0.0 < wait < period:
                extra_since_regular = True        # a plan's first cycle when it starts
                generation += 1
                push(t + wait, _HWCOMM, (generation, True))
            elif hwcomm_on_cmd and fresh and not extra_since_regular:
                extra_since_regular = True
                generation += 1                   # the period restarts here
                push(t, _HWCOMM, (generation, True))
        else:   # _HWCOMM
            gen, extra = payload
            if gen != generation:
                continue                          # a regular cycle that was restarted
            if not extra:
                extra_since_regular = False
            push(t + period, _HWCOMM, (generation, False))
            res = hwcomm.step(t)
            plant.command(t, res.setpoints)
            push(t + hop, _EXECUTED, ExecutedCommand(t, *res.executed))
            trace.t.append(t)
            trace.true_pose.append(plant.advance_to(t))
            for ta in waiting:
                trace.command_to_bus.append((ta, t))
            waiting.clear()
    check_predictions(duration)
    return trace
