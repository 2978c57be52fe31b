"""The agent's ``delay_estimation: adapt``: the delay and the motors' lag it learned while
driving (core/online_delay.py) put in use. The lag goes to hwcomm as its
``motor_time_constant`` parameter, set through its parameter service (relative, so a
namespace keeps it per robot); hwcomm leads its setpoints by it (core/hwcomm_cycle.py)."""
from __future__ import annotations

from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import msg_defs

from ..core.online_delay import split_applied
from .agent_params import DELAY_RANGES, LAG_RANGE
from .params import robot_from

#: s: a change of the lag in use smaller than this is not sent
RESOLUTION = 5e-4


class HwcommLag:
    def __init__(self, node, initial: float):
        self._node = node
        self._client = AsyncParameterClient(node, msg_defs.HWCOMM_NODE)
        self.sent = initial        # the lag hwcomm leads by, as far as the agent knows
        self._pending = None

    def update(self, lag: float) -> None:
        """Sends ``lag`` (s) when it differs from the one sent; one request at a time."""
        if self._pending is not None and not self._pending.done():
            return
        if abs(lag - self.sent) < RESOLUTION:
            return
        if not self._client.services_are_ready():
            return
        self._pending = self._client.set_parameters(
            [Parameter('motor_time_constant', Parameter.Type.DOUBLE, float(lag))])
        self._pending.add_done_callback(lambda f, v=float(lag): self._done(f, v))

    def _done(self, future, value: float) -> None:
        try:
            results = future.result().results
        except Exception as exc:       # hwcomm gone meanwhile: tried again next second
            self._node.log.warning('hwcomm_lag', f'motor lag not given to hwcomm: {exc}', 10.0)
            return
        if results and results[0].successful:
            self.sent = value
        else:
            reason = results[0].reason if results else 'no result'
            self._node.log.warning('hwcomm_lag', f'hwcomm refused the motor lag: {reason}', 10.0)


#: s: the plans' limits follow the lag in use in steps of this (each a new optimiser)
PLAN_LAG_STEP = 0.01


def adapt(agent, dt: float) -> None:
    """``delay_estimation: adapt``, once a second: the motor lag in use (given to hwcomm)
    and the delay in use (to the predictor) moved toward their estimates
    (core/online_delay.py); the plans' limits follow the lag."""
    p = agent.params
    agent.hwcomm_lag.update(agent.delay.step_lag(dt, *LAG_RANGE))
    if abs(agent.hwcomm_lag.sent - agent.plan_lag) > PLAN_LAG_STEP:
        agent._configure(set())        # the controller made again with it
    applied = agent.delay.step_applied(dt, *DELAY_RANGES.whole)
    which, value = split_applied(applied, p['use_odom_stamps'], agent.delay.sensing,
                                 p['sensing_delay'], robot_from(p.values).actuation_delay,
                                 DELAY_RANGES)
    if which == 'sensing':
        agent.sensing_in_use = value
    elif abs(value - agent.core.actuation_delay) > 1e-6:
        agent.core.set_actuation_delay(value)
