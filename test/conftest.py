"""Shared fixtures. Every ROS process of the tests keeps DDS on this machine and in a
ROS_DOMAIN_ID of the test session's own. The tests in ``unit/`` start no ROS graph and are
marked ``unit``; those in ``integration/`` start the real executables as processes and are
marked ``integration`` (``scripts/test.sh --unit`` runs the first folder alone)."""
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


def pytest_configure(config):
    config.addinivalue_line('markers', 'unit: no ROS graph (test/unit)')
    config.addinivalue_line('markers', 'integration: the real executables as processes '
                            '(test/integration)')


def pytest_collection_modifyitems(items):
    for item in items:
        folder = os.path.basename(os.path.dirname(str(item.fspath)))
        if folder in ('unit', 'integration'):
            item.add_marker(folder)


@pytest.fixture
def graphs():
    """The graphs a test starts; stopped after it. Every node must exit 0 and none may
    have logged an exception in a callback (process.main_for's 'callback failed')."""
    started = []
    yield started
    for g in started:
        codes = g.stop()
        assert all(c == 0 for c in codes.values()), codes
    for g in started:
        for name in sorted(os.listdir(g.log_dir)):
            if name.endswith('.log'):
                with open(os.path.join(g.log_dir, name), errors='replace') as f:
                    text = f.read()
                assert 'callback failed' not in text, f'{name}:\n{text[-3000:]}'
