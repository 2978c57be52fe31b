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
- Discovery timing from :data:`PROFILE` (``fastdds_discovery.xml`` beside this module) unless
  the user names a Fast DDS profile file of their own: a participant announces itself every
  50 ms for its first 2 s, so that processes started together find each other at once
  (``benchmark --startup 5`` measures the graph's start with and without it).
"""
from __future__ import annotations

import os
from typing import MutableMapping

FORCED = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
DEFAULTS = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
#: The participant profile (discovery timing only); Fast DDS 2.x reads the first variable.
PROFILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'fastdds_discovery.xml')
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def apply(env: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Sets the forced values and the defaults not already set in ``env`` (default: this
    process's environment) and returns it."""
    env = os.environ if env is None else env
    env.update(FORCED)
    for k, v in DEFAULTS.items():
        env.setdefault(k, v)
    if not any(env.get(k) for k in PROFILE_VARIABLES) and os.path.isfile(PROFILE):
        env[PROFILE_VARIABLES[0]] = PROFILE
    return env
