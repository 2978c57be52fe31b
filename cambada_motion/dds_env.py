"""The DDS environment of every ROS process this package's tools and tests start.

No ROS import here: the test session and the command-line tools apply it before rclpy
is initialised (it is read when a context is created).

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is the network rule: discovery never leaves
  the machine. It is forced, never a default.
- ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` (a default the user may override), meant to leave
  Fast DDS's shared-memory transport out: a node killed with SIGKILL can stall the
  publishing of the nodes it talked to for about a second. But the Fast DDS 2.14.5 of the
  PyPI wheels still maps its shared-memory ports with it (``/dev/shm/fastrtps_port*`` in
  ``/proc/<pid>/maps``), so the stall stays possible (``fault_drill --chaos`` has seen
  hwcomm blocked in a publish after its agent was killed).
  hwcomm stays safe through it by starting again from rest after a pause of its cycle of
  ``motor_timeout`` or longer (README, "Fast DDS transports, and a node that dies").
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
