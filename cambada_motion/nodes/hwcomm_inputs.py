"""hwcomm's motion plans read from their messages and checked (the agent's time_optimal,
on ``motion_plan``): the reader returns the plan, or why it is refused (a str)."""
from __future__ import annotations

import msg_defs
from msg_defs.conversions import trajectory_to_plan

from ..core.plan import MotionPlan


def read_plan(msg, odom_frame: str, max_linear: float, max_angular: float):
    """The MotionPlan of a motion_plan message (a MultiDOFJointTrajectory in odom)."""
    topic = msg_defs.MOTION_PLAN.name
    frame = msg.header.frame_id
    if frame and frame != odom_frame:
        return f'{topic}: frame {frame!r} is not {odom_frame!r}'
    try:
        f = trajectory_to_plan(msg)
    except ValueError as exc:
        return f'{topic}: {exc}'
    fast = max((abs(complex(a, b)) for a, b in zip(f['vx'], f['vy'])), default=0.0)
    turn = max((abs(v) for v in f['w']), default=0.0)
    if fast > max_linear or turn > max_angular:
        return (f'{topic}: a velocity beyond max_cmd_linear_speed / max_cmd_angular_speed '
                f'({fast:.3g} m/s, {turn:.3g} rad/s)')
    return MotionPlan(f['t0'], tuple(f['times']), tuple(f['vx']), tuple(f['vy']),
                      tuple(f['w']), tuple(f['theta']), tuple(f['x']), tuple(f['y']))
