"""The DDS environment of every ROS process this package's tools and tests start.

No ROS import here: the test session and the command-line tools apply it before rclpy
is initialised (it is read when a context is created).

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is the network rule: discovery never leaves
  the machine. It is forced, never a default.
- Nothing about transports: under LOCALHOST, Jazzy's rmw_fastrtps (8.4) turns Fast DDS's
  builtin transports off and installs its own shared-memory and UDPv4 transports, so
  ``FASTDDS_BUILTIN_TRANSPORTS`` and an XML profile's transports have no effect (checked
  here: ``FASTDDS_BUILTIN_TRANSPORTS=NONE`` still makes a working participant with
  ``/dev/shm/fastrtps_port*`` files). Setting ``UDPv4`` does not leave
  shared memory out. Shared memory's consequences, a node killed with
  SIGKILL stalling its peers' publishing and the port health check's 333 ms sleeps, are
  met in the nodes instead (docs/middleware.md;
  ``cambada_motion.nodes.background_publisher``).
"""
from __future__ import annotations

import os
from typing import MutableMapping

FORCED = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
DEFAULTS = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}


def apply(env: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Sets the forced values and the defaults not already set in ``env`` (default: this
    process's environment) and returns it."""
    env = os.environ if env is None else env
    env.update(FORCED)
    for k, v in DEFAULTS.items():
        env.setdefault(k, v)
    return env
