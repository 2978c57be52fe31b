"""The lockstep clock: the driver's bookkeeping (pure) and a lockstep node's round order."""
import pytest

from cambada_motion.tools.harness.clock import behind, needs_round, unmatched


def _report(node, sub=None, pub=None, next_due=None, matched=None):
    r = {'node': node, 'round': 1, 't': 0, 'next': next_due, 'busy': False,
         'sub': sub or {}, 'pub': pub or {}}
    if matched is not None:
        r['matched'] = matched
    return r


def test_a_reader_is_behind_until_it_has_taken_every_message():
    reader = _report('/probe', sub={'/odom': [3, 2]})      # two subscriptions of /odom
    assert behind(reader, {'/odom': 2}) is None
    assert 'has taken 2 of the 3' in behind(reader, {'/odom': 3})
    assert behind(reader, {'/cmd_vel': 5}) is None          # a topic it does not read


def test_a_publisher_must_match_every_reader_before_the_clock_starts():
    pub = _report('/hwcomm', pub={'/wheel_setpoints': 0}, matched={'/wheel_setpoints': 1})
    readers = [_report('/fake_odometry', sub={'/wheel_setpoints': [0]}),
               _report('/probe', sub={'/wheel_setpoints': [0]})]
    assert 'matches 1 of 2' in unmatched([pub] + readers)
    pub['matched']['/wheel_setpoints'] = 2
    assert unmatched([pub] + readers) is None


def test_a_node_runs_for_a_due_timer_or_new_messages_only():
    r = _report('/agent', sub={'/odom': [4]}, next_due=2_000)
    assert needs_round(r, 2_000, {'/odom': 4}, {'/odom': 4})        # its timer is due
    assert not needs_round(r, 1_999, {'/odom': 4}, {'/odom': 4})    # nothing to do
    assert needs_round(r, 1_999, {'/odom': 5}, {'/odom': 4})        # a new frame
    assert not needs_round(r, 1_999, {'/cmd_vel': 9}, {})           # not its topic


@pytest.fixture
def lockstep_node():
    import rclpy
    from rclpy.parameter import Parameter

    from cambada_motion.nodes.lockstep import LockstepNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = LockstepNode('lockstep_test', context=ctx,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
    node.setup_lockstep(True)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def test_a_round_runs_due_timers_in_order_then_messages_by_topic(lockstep_node):
    from std_msgs.msg import String
    node, log = lockstep_node, []
    node.create_timer(0.02, lambda: log.append(('slow', node._now_ns())))
    node.create_timer(0.01, lambda: log.append(('fast', node._now_ns())))
    node.create_subscription(String, 'b_topic', lambda m: log.append(('b', m.data)), 10)
    node.create_subscription(String, 'a_topic', lambda m: log.append(('a', m.data)), 10)
    node._round(1, 5_000_000)                  # nothing due at 5 ms
    assert log == []
    # messages as they arrive (b before a), handled at the next round sorted by topic
    for name, data in (('/b_topic', 'b1'), ('/a_topic', 'a1'), ('/b_topic', 'b2')):
        sub = next(s for s in node.subscriptions if s.topic_name == name)
        sub.callback(String(data=data))
    node._round(2, 20_000_000)                 # both due: the 10 ms timer first (due at 10)
    assert log == [('fast', 20_000_000), ('slow', 20_000_000),
                   ('a', 'a1'), ('b', 'b1'), ('b', 'b2')]
    c = node.counts()
    assert c['round'] == 2 and c['next'] == 30_000_000      # fast again at 30 ms
    assert c['sub'] == {'/a_topic': [1], '/b_topic': [2]}


def test_a_virtual_timer_resets_and_cancels_on_the_simulated_clock(lockstep_node):
    node, fired = lockstep_node, []
    timer = node.create_timer(0.044, lambda: fired.append(node._now_ns()))
    node._round(1, 40_000_000)
    timer.reset()                              # a cycle at 40 ms restarts it: due at 84
    assert timer.time_until_next_call() == 44_000_000
    node._round(2, 80_000_000)
    assert fired == []
    node._round(3, 84_000_000)
    assert fired == [84_000_000]
    timer.cancel()
    node._round(4, 200_000_000)
    assert fired == [84_000_000] and node.counts()['next'] is None
    node.destroy_timer(timer)
    assert node.counts()['next'] is None


def test_a_timer_of_no_period_fires_once_in_the_instant_it_is_due(lockstep_node):
    """hwcomm's start-of-plan timer can be made with a wait that rounds to 0 ns: it fires
    in the round of the instant it is due, once, and the round ends."""
    node, fired = lockstep_node, []
    node._round(1, 40_000_000)
    timer = node.create_timer(1e-10, lambda: fired.append(node._now_ns()))
    node._round(2, 40_000_000)
    assert fired == [40_000_000]
    node.destroy_timer(timer)
    node._round(3, 50_000_000)
    assert fired == [40_000_000]


def test_a_held_future_keeps_the_node_busy_and_its_end_is_reported(lockstep_node):
    """A parameter set on hwcomm (or a worker's warm-up) holds the clock: the node reports
    busy until the future is done, then reports again, and the driver's round waits."""
    from concurrent.futures import Future

    from cambada_motion.tools.harness.clock import LockstepDriver
    node, reports = lockstep_node, []
    node._report = lambda matched=False: reports.append(node.counts())
    node._round(1, 40_000_000)
    future = Future()
    node.hold(future)
    assert node.counts()['busy']
    driver = LockstepDriver.__new__(LockstepDriver)      # its bookkeeping only
    driver.round_id, driver.observers, driver.expected = 1, [], [node._name]
    driver.reports = {node._name: node.counts()}
    assert driver._done([node._name]) == f'{node._name} is busy'
    future.set_result(None)
    assert reports and not reports[-1]['busy'] and reports[-1]['round'] == 1
    driver.reports = {node._name: reports[-1]}
    assert driver._done([node._name]) is None
    node.hold(future)                          # already done: nothing held
    assert not node.counts()['busy']


def test_a_request_to_another_node_waits_for_a_round_that_does_not_run_it(lockstep_node):
    """A service is served as it comes: a parameter set on hwcomm sent while hwcomm runs
    the same round would take effect before or after its cycle by chance. It goes at the
    end of the first round that does not run hwcomm."""
    node, sent = lockstep_node, []
    node.create_timer(0.01, lambda: node.apart_from('hwcomm', lambda: sent.append(
        node._now_ns())))
    node._running = ['/hwcomm', node._name]
    node._round(1, 10_000_000)                 # asked for in a round hwcomm runs: waits
    assert sent == []
    node._round(2, 10_000_000)                 # hwcomm again (its extra cycle): waits
    assert sent == []
    node._running = [node._name]
    node._round(3, 10_000_000)                 # the agent alone: sent, at the same instant
    assert sent == [10_000_000]
    node._running = ['/fake_odometry', node._name]
    node._round(4, 20_000_000)                 # the timer again; hwcomm not in it: at once
    assert sent == [10_000_000, 20_000_000]


def test_lockstep_refuses_a_node_without_sim_time():
    import rclpy

    from cambada_motion.nodes.lockstep import LockstepNode
    from cambada_motion.process import StartupError
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = LockstepNode('lockstep_wall', context=ctx)
    try:
        with pytest.raises(StartupError, match='use_sim_time'):
            node.setup_lockstep(True)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_a_message_beyond_the_rounds_count_waits_for_the_next_round(lockstep_node):
    """A frame published by a node running beside this one in the same round (the camera's,
    while the agent runs its timers) is not the round's: it is handled in the next."""
    from std_msgs.msg import String
    node, log = lockstep_node, []
    node.create_subscription(String, 'odom', lambda m: log.append(m.data), 10)
    sub = next(s for s in node.subscriptions if s.topic_name == '/odom')
    sub.callback(String(data='frame 1'))
    sub.callback(String(data='frame 2'))       # arrived while the round was starting
    node._round(1, 10_000_000, {'/odom': 1})
    assert log == ['frame 1']
    node._round(2, 10_000_000, {'/odom': 2})
    assert log == ['frame 1', 'frame 2']


def test_the_clock_topic_goes_out_only_when_another_program_reads_it():
    """The lockstep nodes take the time from the rounds: /clock is published for other
    readers (RViz, a bag recorder) only, looked up once a wall second."""
    from types import SimpleNamespace as NS

    from cambada_motion.tools.harness.clock import LockstepDriver
    readers = [NS(node_namespace='/', node_name='agent'),
               NS(node_namespace='/robot1', node_name='hwcomm')]
    d = LockstepDriver.__new__(LockstepDriver)
    d.expected = ['/agent', '/robot1/hwcomm']
    d.node = NS(get_subscriptions_info_by_topic=lambda topic: list(readers))
    d._clock_pub = NS(topic_name='/clock')
    d._clock_checked, d._clock_readers = -float('inf'), True
    assert not d._others_on_clock()
    readers.append(NS(node_namespace='/', node_name='rviz2'))
    assert not d._others_on_clock()          # within the second: the last look stands
    d._clock_checked = -float('inf')
    assert d._others_on_clock()


def test_a_timer_made_again_and_again_leaves_nothing_behind():
    """hwcomm makes a new timer on each fresh cmd_vel: rclpy's callback group would keep
    a dead weak reference to each, for ever."""
    import rclpy

    from cambada_motion.nodes.lockstep import LockstepNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = LockstepNode('timer_churn', context=ctx)
    try:
        group = node.default_callback_group
        before = len(group.entities)
        for _ in range(200):
            node.destroy_timer(node.create_timer(0.01, lambda: None))
        assert len(group.entities) == before
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)

