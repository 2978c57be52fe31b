"""The DDS environment of every ROS process this package's tools and tests start.

No ROS import here: the test session and the command-line tools apply it before rclpy
is initialised (it is read when a context is created).

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is the network rule: discovery never leaves
  the machine. It is forced, never a default.
- ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (a default the user may override): with Fast DDS's
  default transports (shared memory + UDP), a node killed with SIGKILL can stall the
  publishing of the nodes it talked to for a second. Measured with
  ``fault_drill --only dead_hwcomm`` run repeatedly: with shared memory the simulated
  robot published no ground truth for 1.0 s after hwcomm was killed in 2 of 8 runs; with
  UDPv4 on loopback, 0 of 10 (stops in 0.24-0.25 s). On a robot, a crashed hwcomm or agent
  would stall the other node in the same way: the README recommends the same setting.
"""
from __future__ import annotations

import os
from typing import MutableMapping

FORCED = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
DEFAULTS = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def apply(env: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Sets the forced values and the defaults not already set in ``env`` (default: this
    process's environment) and returns it."""
    env = os.environ if env is None else env
    env.update(FORCED)
    for k, v in DEFAULTS.items():
        env.setdefault(k, v)
    return env
