"""An in-process rclpy node that talks to the graph over real topics (tests, runner)."""
from __future__ import annotations

import collections
import threading
import time
from typing import Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

import msg_defs
from msg_defs.conversions import header_stamp, to_stamp, yaw_to_quaternion

from ...process import set_middleware_priority


class Probe:
    """Subscribes to topics, keeps every message with its receive time, sends goals.

    Spins in a background thread; :meth:`wait_for` polls a condition with a timeout.
    """

    def __init__(self, name: str = 'probe', namespace: str = '', domain_id: int | None = None,
                 topics=(msg_defs.ODOM, msg_defs.GROUND_TRUTH, msg_defs.CMD_VEL_EXECUTED, msg_defs.WHEEL_SETPOINTS,
                         msg_defs.CMD_VEL, msg_defs.PREDICTED_POSE, msg_defs.DIAGNOSTICS),
                 keep: int | None = None, depth: int | None = None, parent: 'Probe | None' = None,
                 stamps_only: bool = False, autostart: bool = True, lockstep: bool = False,
                 publishes=(msg_defs.GOAL_POSE, msg_defs.CMD_VEL)):
        """``keep``: the newest messages kept per topic (None = all; long runs bound it).
        ``depth``: this probe's reader queue per topic (None = the topic's QoS); a deeper one
        loses nothing when this process is held up longer than the topic's depth lasts.
        ``parent``: another probe whose context (one DDS participant) and spinning thread
        this one shares, e.g. one node per robot namespace in one measuring participant;
        ``domain_id`` and ``stamps_only`` are then the parent's. Close it before its parent.
        ``stamps_only``: keep only each message's header stamp (seconds), taken from the
        serialized message (no conversion to Python objects), and spin rclpy's
        EventsExecutor: a measuring process that costs a fraction of a typed one. Its
        children must then be made before :meth:`start` (``autostart=False``).
        ``lockstep``: the node is a lockstep observer (its messages counted) for a
        :class:`~cambada_motion.tools.harness.clock.LockstepDriver`; once one is attached
        (:attr:`driver`), receive times, :meth:`wait_for` and :meth:`sleep` are in
        simulated time.
        ``publishes``: the topics advertised at once (:meth:`send_goal`, :meth:`send_twist`);
        others are advertised on first use. A lockstep clock starts only once every
        publisher matches every reader of its topic: leave out one whose readers take
        another type (``cmd_vel`` of a robot on TwistStamped)."""
        self._parent = parent
        if parent is None:
            self.context = rclpy.Context()
            kwargs = {'domain_id': domain_id} if domain_id is not None else {}
            rclpy.init(context=self.context, **kwargs)
        else:
            self.context = parent.context
        self.driver = None
        if lockstep:
            from ...nodes.lockstep import LockstepNode
            self.node = LockstepNode(name, namespace=namespace or '', context=self.context)
            self.node.setup_lockstep(True, observer=True)
        else:
            self.node = Node(name, namespace=namespace or '', context=self.context)
        self.messages: dict[str, collections.deque] = {
            t.name: collections.deque(maxlen=keep) for t in topics}
        self._lock = threading.Lock()
        self._stamps_only = stamps_only if parent is None else parent._stamps_only
        for t in topics:
            if self._stamps_only and t.frame:       # a message with a header
                t.subscription(self.node, self._stamp_keeper(t.name), depth=depth, raw=True)
            else:
                t.subscription(self.node, self._keeper(t.name), depth=depth)
        self._pubs: dict = {t.name: t.publisher(self.node) for t in publishes}
        if parent is not None:
            self.executor = parent.executor
            self.executor.add_node(self.node)
            return
        self._events = self._stamps_only or lockstep
        if self._events:     # a measuring or lockstep process: rclpy's cheaper executor
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=self.context)
        else:
            self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # The measuring process must not hold up what it measures: its middleware
        # threads as the nodes' (middleware_priority 1) where this user may, else as they
        # are (cambada_motion.process.set_middleware_priority)
        set_middleware_priority(1)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        if autostart:
            self.start()

    def start(self) -> None:
        """Starts spinning (done at construction unless ``autostart=False``)."""
        self._thread.start()

    def _spin(self) -> None:
        try:
            if self._events:    # spin_once lets the other threads run between events
                while not self._stop.is_set():
                    self.executor.spin_once(timeout_sec=0.05)
            else:
                self.executor.spin()
        except Exception:   # context shut down
            pass

    def _stamp_keeper(self, name: str) -> Callable:
        def keep(data: bytes):
            with self._lock:
                self.messages[name].append((self.now(), header_stamp(data)))
        return keep

    def _keeper(self, name: str) -> Callable:
        def keep(msg):
            with self._lock:
                self.messages[name].append((self.now(), msg))
        return keep

    def received(self, topic) -> list:
        """(receive time, message) of every kept message of ``topic``, oldest first."""
        with self._lock:
            return list(self.messages[topic.name])

    def get(self, topic) -> list:
        with self._lock:
            return [m for _, m in self.messages[topic.name]]

    def last(self, topic):
        msgs = self.get(topic)
        return msgs[-1] if msgs else None

    def now(self) -> float:
        """The probe's time: simulated with a driver, else time.monotonic()."""
        return time.monotonic() if self.driver is None else self.driver.now()

    def sleep(self, duration: float) -> None:
        if self.driver is None:
            time.sleep(duration)
        else:
            self.driver.sleep(duration)

    def wait_for(self, condition: Callable[[], bool], timeout: float, period: float = 0.02) -> bool:
        """True once ``condition()``; False after ``timeout`` s (simulated with a driver,
        which checks it between instants; else polled every ``period``)."""
        if self.driver is not None:
            return self.driver.run_until(condition, timeout)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            time.sleep(period)
        return condition()

    def send_goal(self, x: float, y: float, yaw: float, frame: str | None = None,
                  confirm: bool = True, timeout: float = 5.0) -> bool:
        """Publishes a goal (in ``frame``; default: the odom frame of the robot in this
        probe's namespace, e.g. ``robot2/odom``); with ``confirm``, re-sends it every 0.5 s
        until the agent answers on ``predicted_pose`` (it only predicts once it has a goal).

        A volatile message published before the agent's reader has matched this writer is
        lost, even when this side already counts the subscription; hence the check.
        """
        msg = msg_defs.GOAL_POSE.type()
        msg.header.frame_id = frame if frame is not None else msg_defs.Frames(
            msg_defs.frame_prefix('', self.node.get_namespace())).odom
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation = yaw_to_quaternion(yaw)
        deadline = self.now() + timeout
        while True:
            sent = self.now()
            msg.header.stamp = to_stamp(sent if self.driver is not None
                                        else self.node.get_clock().now().nanoseconds * 1e-9)
            self.publish(msg_defs.GOAL_POSE, msg)
            if not confirm:
                return True
            if self.wait_for(lambda: self._received_since(msg_defs.PREDICTED_POSE, sent), 0.5):
                return True
            if self.now() > deadline:
                return False

    def _received_since(self, topic, t: float) -> bool:
        with self._lock:
            msgs = self.messages.get(topic.name, [])
            return bool(msgs) and msgs[-1][0] >= t

    def send_twist(self, vx: float, vy: float, w: float) -> None:
        """Drive hwcomm directly on cmd_vel, as teleop or Nav2 would."""
        msg = msg_defs.CMD_VEL.type()
        msg.linear.x, msg.linear.y, msg.angular.z = float(vx), float(vy), float(w)
        self.publish(msg_defs.CMD_VEL, msg)

    def advertise(self, topic):
        """This probe's publisher of ``topic`` (a TopicDef), made on first use. Make it
        well before publishing: a message sent before the readers matched is lost."""
        pub = self._pubs.get(topic.name)
        if pub is None:
            pub = self._pubs[topic.name] = topic.publisher(self.node)
        return pub

    def publish(self, topic, msg) -> None:
        self.advertise(topic).publish(msg)

    def subscribers(self, topic) -> int:
        return self.advertise(topic).get_subscription_count()

    def relay(self, src, dst) -> Callable[[bool], None]:
        """Republishes every message of ``src`` on ``dst`` while enabled; returns the switch."""
        state = {'on': True}
        pub = self.advertise(dst)

        def forward(msg):
            if state['on']:
                pub.publish(msg)
        src.subscription(self.node, forward)
        return lambda on: state.update(on=bool(on))

    def diagnostics(self, node_name: str, since: float = -float('inf')) -> list:
        """(receive time, status) of every diagnostic status of ``node_name`` in this
        probe's namespace received after ``since`` (time.monotonic), oldest first."""
        want = f"{self.node.get_namespace().rstrip('/')}/{node_name}"
        with self._lock:
            arrays = list(self.messages.get(msg_defs.DIAGNOSTICS.name, []))
        return [(t, st) for t, arr in arrays if t >= since for st in arr.status
                if st.name == want]

    def diagnostic(self, node_name: str, key: str | None = None):
        """The newest diagnostic status of ``node_name``: the status, or with ``key`` the
        value of that key (None if none yet)."""
        for _, st in reversed(self.diagnostics(node_name)):
            if key is None:
                return st
            for kv in st.values:
                if kv.key == key:
                    return kv.value
        return None

    def goal_readers(self) -> int:
        """How many readers the goal writer matches (a killed node's stays counted until
        its DDS lease runs out)."""
        return self.advertise(msg_defs.GOAL_POSE).get_subscription_count()

    def goal_subscribed(self) -> bool:
        return self.goal_readers() > 0

    def close(self) -> None:
        if self._parent is not None:
            if not self._stamps_only:    # the parent's EventsExecutor goes with it
                self.executor.remove_node(self.node)
                self.node.destroy_node()
            return
        self._stop.set()
        if self._events and self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)
