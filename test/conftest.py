"""Shared fixtures. Every ROS process of the tests keeps DDS on this machine and in a
ROS_DOMAIN_ID of the test session's own."""
import os
import random

# The network rule, before anything imports rclpy: discovery on localhost only.
from cambada_motion import dds_env  # noqa: E402  (imports no ROS)

dds_env.apply()
#: Domains of this session: node tests take BASE .. BASE+19, the experiment runner's runs
#: BASE+21 ... (see test_experiment), so no test sees another's (departed) participants.
_BASE_DOMAIN = random.Random(os.getpid()).randrange(10, 70)
os.environ['ROS_DOMAIN_ID'] = str(_BASE_DOMAIN)
EXPERIMENT_DOMAIN = _BASE_DOMAIN + 20

import pytest  # noqa: E402

_counter = iter(range(1000))


@pytest.fixture
def domain_id():
    """A fresh domain per node test (within 0..101, the range valid on Linux)."""
    return _BASE_DOMAIN + next(_counter) % 20
