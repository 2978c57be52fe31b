"""ThrottledLog: one line per key and period, decided before the logger is called."""
import os
import re

from cambada_motion.throttle import ThrottledLog


class FakeLogger:
    def __init__(self):
        self.lines = []

    def __getattr__(self, level):
        return lambda msg: self.lines.append((level, msg))


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_one_line_per_key_and_period():
    logger, clock = FakeLogger(), FakeClock()
    log = ThrottledLog(logger, clock)
    assert log.warning('a', 'first')
    assert not log.warning('a', 'held back')
    assert log.error('b', 'another key is not held back by a')
    clock.t += 0.999
    assert not log.warning('a', 'still within the second')
    clock.t += 0.001
    assert log.warning('a', 'a second later')
    clock.t += 2.0
    assert not log.info('a', 'a longer period', period=5.0)
    assert logger.lines == [('warning', 'first'), ('error', 'another key is not held back by a'),
                            ('warning', 'a second later')]


def test_a_held_back_line_is_not_even_formatted():
    logger, clock = FakeLogger(), FakeClock()
    log = ThrottledLog(logger, clock)
    made = []

    def message():
        made.append(1)
        return 'expensive'

    assert log.warning('k', message)
    assert not log.warning('k', message)
    assert made == [1] and logger.lines == [('warning', 'expensive')]


def test_the_nodes_do_not_use_rclpy_throttling():
    """rclpy's throttle_duration_sec costs about 0.5 ms a call even when it holds the
    line back (cambada_motion.throttle); the nodes and main_for use ThrottledLog."""
    root = os.path.join(os.path.dirname(__file__), '..', '..', 'cambada_motion')
    hits = []
    for sub in ('nodes', ''):
        d = os.path.join(root, sub)
        for name in os.listdir(d):
            if name.endswith('.py'):
                with open(os.path.join(d, name)) as f:
                    for i, line in enumerate(f, 1):
                        if re.search(r'throttle_duration_sec\s*=', line):
                            hits.append(f'{sub}/{name}:{i}')
    assert not hits, hits


def test_levels_can_be_mixed_on_an_rclpy_logger():
    """rclpy raises when one calling line logs at two severities: each level of
    ThrottledLog must call the logger from a line of its own (a chaos drill's
    fake_odometry died of it: an error line, then a warning)."""
    import rclpy.logging
    log = ThrottledLog(rclpy.logging.get_logger('test_throttle'))
    assert log.error('a', 'an error')
    assert log.warning('b', 'then a warning')
    assert log.info('c', 'then an info')
    assert log.error('d', 'and an error again')
