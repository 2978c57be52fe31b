"""BackgroundPublisher: the caller queues, a thread of its own writes, in order; a write
that waits holds up neither the caller nor the messages' order."""
import threading

import rclpy
from geometry_msgs.msg import TwistStamped
from rclpy.executors import SingleThreadedExecutor

from cambada_motion.nodes.background_publisher import BackgroundPublisher


def _node(domain_id, name):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    return ctx, rclpy.create_node(name, context=ctx)


def _wait_until(condition, timeout=10.0):
    """Polls ``condition`` every 10 ms until it holds or ``timeout`` s have passed."""
    pause = threading.Event()
    for _ in range(int(timeout / 0.01)):
        if condition():
            return True
        pause.wait(0.01)
    return condition()


def _twist(x):
    m = TwistStamped()
    m.twist.linear.x = float(x)
    return m


def test_messages_go_out_through_rcl_in_order(domain_id):
    ctx, node = _node(domain_id, 'bg_pub')
    got = []
    node.create_subscription(TwistStamped, 'bg', lambda m: got.append(m.twist.linear.x), 50)
    pub = BackgroundPublisher(node.create_publisher(TwistStamped, 'bg', 50))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        assert pub.in_background          # librcl found: the rcl write, not the fallback
        for _ in range(100):              # until the subscription has matched
            pub.publish(_twist(-1))
            ex.spin_once(timeout_sec=0.05)
            if got:
                break
        assert got, 'nothing arrived'
        start = len(got)
        for i in range(20):
            pub.publish(_twist(i))
        for _ in range(200):
            ex.spin_once(timeout_sec=0.05)
            if len([x for x in got[start:] if x >= 0]) == 20:
                break
        assert [x for x in got[start:] if x >= 0] == [float(i) for i in range(20)]
        st = pub.stats()
        assert st['dropped'] == 0 and st['failed'] == 0
    finally:
        pub.close()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_the_bytes_on_the_wire_are_those_of_a_plain_publish(domain_id):
    """rosbags (the recorder) refuses trailing bytes: a background write must put the
    same CDR on the wire as rclpy's publish (serialize_message's buffer would not)."""
    from sensor_msgs.msg import JointState
    ctx, node = _node(domain_id, 'bg_bytes')
    raw = []
    node.create_subscription(JointState, 'bgj', raw.append, 50, raw=True)
    plain = node.create_publisher(JointState, 'bgj', 50)
    pub = BackgroundPublisher(node.create_publisher(JointState, 'bgj', 50))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    js = JointState(name=['wheel_1', 'wheel_2', 'wheel_3'], velocity=[1.0, 2.0, 3.0])
    js.header.frame_id = 'robot1/base_link'
    try:
        for _ in range(100):
            plain.publish(js)
            ex.spin_once(timeout_sec=0.05)
            if raw:
                break
        assert raw
        n = len(raw)
        for _ in range(100):              # until the background writer has matched too
            pub.publish(js)
            ex.spin_once(timeout_sec=0.05)
            if len(raw) > n:
                break
        assert len(raw) > n and raw[-1] == raw[0]
    finally:
        pub.close()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


class _FakePublisher:
    topic_name = '/fake'

    def publish(self, msg):
        raise AssertionError('the background path must not publish in the caller')


def test_a_write_that_waits_holds_up_neither_the_caller_nor_the_order():
    release, entered = threading.Event(), threading.Event()
    written = []

    def write(msg):
        entered.set()
        release.wait(10.0)            # the middleware's 333 ms, as long as the test likes
        written.append(msg.twist.linear.x)
        return True
    freed = []

    pub = BackgroundPublisher(_FakePublisher(), capacity=5,
                              writer=(lambda m: m, write, freed.append))
    try:
        pub.publish(_twist(0))
        assert entered.wait(10.0)     # the thread is inside its (blocked) write
        for i in range(1, 8):         # the caller goes on; the queue holds 5 at most
            pub.publish(_twist(i))
        st = pub.stats()
        assert st['max_queued'] == 5 and st['dropped'] == 2
        release.set()
        assert _wait_until(lambda: len(written) == 6), written
        assert written == [0.0, 3.0, 4.0, 5.0, 6.0, 7.0]   # the oldest queued were dropped
        assert [m.twist.linear.x for m in freed] == [1.0, 2.0]  # and freed
    finally:
        release.set()
        pub.close()


def test_a_failed_write_is_counted():
    pub = BackgroundPublisher(_FakePublisher(), writer=(lambda m: m, lambda m: False, None))
    try:
        pub.publish(_twist(1))
        assert _wait_until(lambda: pub.failed == 1)
    finally:
        pub.close()


def test_publishers_sharing_a_thread_go_out_in_publish_order():
    from cambada_motion.nodes.background_publisher import PublishingThread
    written = []

    def writer(tag):
        def write(msg):
            written.append((tag, msg.twist.linear.x))
            return True
        return (lambda m: m, write, None)

    thread = PublishingThread('test_publishing')
    a = BackgroundPublisher(_FakePublisher(), thread, writer=writer('a'))
    b = BackgroundPublisher(_FakePublisher(), thread, writer=writer('b'))
    try:
        a.publish(_twist(1))
        b.publish(_twist(1))
        a.publish(_twist(2))
        assert _wait_until(lambda: len(written) == 3), written
        assert written == [('a', 1.0), ('b', 1.0), ('a', 2.0)]
    finally:
        thread.close()
