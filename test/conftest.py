"""Shared fixtures. Every ROS process of the tests keeps DDS on this machine and in a
ROS_DOMAIN_ID of the test session's own."""
import os
import random

# The network rule, before anything imports rclpy: discovery on localhost only.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
_BASE_DOMAIN = random.Random(os.getpid()).randrange(20, 80)
os.environ['ROS_DOMAIN_ID'] = str(_BASE_DOMAIN)

import pytest  # noqa: E402

_counter = iter(range(1000))


@pytest.fixture
def domain_id():
    """A fresh domain per node test (within 0..101, the range valid on Linux)."""
    return _BASE_DOMAIN + next(_counter) % 20
