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


_AGENT, _HWCOMM, _CAMERA = 0, 1, 2    # event kinds, in the order they run at one instant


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
    ``sensing_delay`` later, stamped with the capture time. An agent command is taken by
    the next HWcomm cycle (the same instant when the two coincide: agent events sort first).
    """
    def ticks(period, kind):
        return [(i * period, kind) for i in range(int(duration / period + 1e-9))]
    events = sorted(ticks(agent_period, _AGENT) + ticks(hwcomm.config.cycle_period, _HWCOMM)
                    + ticks(camera_period, _CAMERA))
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
        if kind == _CAMERA:
            captures.append((t, pose_now))
            trace.t.append(t)
            trace.true_pose.append(pose_now)
        elif kind == _AGENT:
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
