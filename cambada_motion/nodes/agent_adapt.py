"""The agent's ``delay_estimation: adapt``: the delay, the motors' lag and the floor's
traction it learned while driving (core/online_delay.py) put in use. The lag goes to
hwcomm as its ``motor_time_constant`` parameter and the traction as its
``max_linear_accel``, each set through its parameter service (relative, so a namespace
keeps it per robot); hwcomm leads its setpoints by the lag and limits the acceleration to
the traction (core/hwcomm_cycle.py), and the agent's plans keep within both."""
from __future__ import annotations

from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import msg_defs

from ..core.online_delay import split_applied
from .agent_params import DELAY_RANGES, LAG_RANGE
from .params import robot_from


class _Queued:
    """A request waiting for its round (LockstepNode.apart_from): not done."""

    @staticmethod
    def done() -> bool:
        return False


class HwcommParameter:
    """One of hwcomm's parameters, set by the agent: ``sent`` is its value as far as the
    agent knows."""

    def __init__(self, node, name: str, what: str, initial: float, resolution: float):
        self._node, self.name, self.what = node, name, what
        self._client = AsyncParameterClient(node, msg_defs.HWCOMM_NODE)
        self.sent, self.resolution = initial, resolution
        self._pending = None

    def update(self, value: float) -> None:
        """Sends ``value`` when it differs from the one sent by at least the resolution;
        one request at a time. In lockstep the request goes in a round that does not run
        hwcomm, so that hwcomm's cycles take it at the same instant in every run."""
        if self._pending is not None and not self._pending.done():
            return
        if abs(value - self.sent) < self.resolution:
            return
        if not self._client.services_are_ready():
            return
        self._pending = _Queued()
        self._node.apart_from(msg_defs.HWCOMM_NODE, lambda: self._send(float(value)))

    def _send(self, value: float) -> None:
        self._pending = self._client.set_parameters(
            [Parameter(self.name, Parameter.Type.DOUBLE, value)])
        self._pending.add_done_callback(lambda f: self._done(f, value))
        self._node.hold(self._pending)     # lockstep: hwcomm has it before the clock moves

    def _done(self, future, value: float) -> None:
        key = f'hwcomm_{self.name}'
        try:
            results = future.result().results
        except Exception as exc:       # hwcomm gone meanwhile: tried again next second
            self._node.log.warning(key, f'{self.what} not given to hwcomm: {exc}', 10.0)
            return
        if results and results[0].successful:
            self.sent = value
        else:
            reason = results[0].reason if results else 'no result'
            self._node.log.warning(key, f'hwcomm refused the {self.what}: {reason}', 10.0)


def hwcomm_lag(node, initial: float) -> HwcommParameter:
    """The lag hwcomm leads its setpoints by (s; changes under 0.5 ms are not sent)."""
    return HwcommParameter(node, 'motor_time_constant', 'motor lag', initial, 5e-4)


def hwcomm_accel(node, initial: float) -> HwcommParameter:
    """The acceleration hwcomm's limiter allows (m/s^2; changes under 0.02 are not sent)."""
    return HwcommParameter(node, 'max_linear_accel', 'acceleration limit', initial, 0.02)


#: s: the plans' limits follow the lag in use in steps of this (each a new optimiser)
PLAN_LAG_STEP = 0.01
#: m/s^2: ... and the acceleration in use in steps of this
PLAN_ACCEL_STEP = 0.05


def adapt(agent, dt: float) -> None:
    """``delay_estimation: adapt``, once a second: the motor lag and the acceleration
    limit in use (given to hwcomm) and the delay in use (to the predictor) moved toward
    their estimates (core/online_delay.py); the plans' limits follow the lag and the
    acceleration hwcomm has taken."""
    p = agent.params
    agent.hwcomm_lag.update(agent.delay.step_lag(dt, *LAG_RANGE))
    accel = agent.delay.step_traction(dt, agent.core.camera_noise[0])
    if accel is not None:
        agent.hwcomm_accel.update(accel)
    if abs(agent.hwcomm_lag.sent - agent.plan_lag) > PLAN_LAG_STEP or \
            abs(agent.hwcomm_accel.sent - agent.plan_accel) > PLAN_ACCEL_STEP:
        agent._configure(set())        # the controller made again with them
    applied = agent.delay.step_applied(dt, *DELAY_RANGES.whole)
    motion = robot_from(p.values).actuation_delay
    which, value = split_applied(applied, p['use_odom_stamps'], agent.delay.sensing,
                                 p['sensing_delay'], motion, DELAY_RANGES)
    if which == 'sensing':
        agent.sensing_in_use = value
    else:
        motion = value
    if abs(motion - agent.core.actuation_delay) > 1e-6:
        agent.core.set_actuation_delay(motion)
    # the floor makes hwcomm's steps late below its traction too: the translation's
    agent.core.set_slip_lag(agent.delay.slip_lag(agent.hwcomm_accel.sent))
