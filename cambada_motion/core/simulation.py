"""The whole loop in virtual time, without ROS: agent, HWcomm and the plant.

For unit tests of how the parts compose and for quick parameter sweeps. The ROS graph
runs the same core objects in separate processes; the experiments of the README go
through that graph, not through this module.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .agent_cycle import AgentCycle
from .geometry import Pose2D
from .hwcomm_cycle import HwcommCycle
from .plant import OmniPlant
from .predictor import ExecutedCommand


@dataclass
class SimTrace:
    t: list[float] = field(default_factory=list)
    true_pose: list[Pose2D] = field(default_factory=list)
    # (t_target, predicted pose, true pose at t_target) for every agent cycle
    predictions: list[tuple[float, Pose2D, Pose2D]] = field(default_factory=list)


def simulate(agent: AgentCycle, hwcomm: HwcommCycle, plant: OmniPlant, *,
             agent_period: float, camera_period: float, sensing_delay: float,
             duration: float, goal: Pose2D) -> SimTrace:
    """Runs ``duration`` seconds; agent and HWcomm cycles on a common tick grid.

    The camera takes the true pose every ``camera_period`` and delivers it
    ``sensing_delay`` later, stamped with the capture time. Agent commands are taken by
    the next HWcomm cycle.
    """
    hw_dt = hwcomm.config.cycle_period
    events = []   # (time, kind)
    n_hw = int(duration / hw_dt + 1e-9)
    events += [(i * hw_dt, 1) for i in range(n_hw)]
    events += [(i * agent_period, 0) for i in range(int(duration / agent_period + 1e-9))]
    events += [(i * camera_period, 2) for i in range(int(duration / camera_period + 1e-9))]
    events.sort()
    agent.set_goal(goal)
    captures: list[tuple[float, Pose2D]] = []   # (capture time, pose), delivered later
    trace = SimTrace()
    pending_checks: list[tuple[float, Pose2D]] = []
    for t, kind in events:
        while captures and captures[0][0] + sensing_delay <= t + 1e-12:
            tc, pc = captures.pop(0)
            agent.on_pose(pc, tc)
        while pending_checks and pending_checks[0][0] <= t:
            tt, pp = pending_checks.pop(0)
            trace.predictions.append((tt, pp, plant.advance_to(tt)))
        pose_now = plant.advance_to(t)
        if kind == 2:
            captures.append((t, pose_now))
            trace.t.append(t)
            trace.true_pose.append(pose_now)
        elif kind == 0:
            out = agent.step(t, agent_period)
            if out is not None:
                hwcomm.set_command(*out.command, t)
                pending_checks.append((out.t_target, out.predicted))
                pending_checks.sort(key=lambda x: x[0])
        else:
            res = hwcomm.step(t)
            plant.command(t, res.setpoints)
            agent.on_executed(ExecutedCommand(t, *res.executed))
    return trace
