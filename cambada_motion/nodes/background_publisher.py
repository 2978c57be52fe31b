"""A publisher whose writes never hold up the caller: a control cycle hands its message
over and goes on, as realtime_tools' RealtimePublisher lets a ros2_control loop do.

Why: under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` Jazzy's rmw_fastrtps always adds
Fast DDS's shared-memory transport. Its port health check sleeps
``healthy_check_timeout_ms / 3`` = 333 ms when a port is opened while another process
checked it less than that ago (seen here: ``clock_nanosleep`` of exactly 333000000 ns in
hwcomm's ``dds.ev`` thread, and hwcomm's publish blocked 328-333 ms meanwhile, in every
node of a five-robot team at once). rclpy's ``Publisher.publish`` keeps the GIL while the
middleware writes, so a publish that waits stops every Python thread of the process: a
thread of our own that called ``publish`` would not help.

So: the caller converts the message to its C struct (rosidl's own conversion, the one
``publish`` uses; microseconds) and queues it; a thread of its own writes it with
``rcl_publish``, called through ctypes, which releases the GIL for the length of the call.
A write that waits then delays only the later messages of these topics, never the
caller's cycle (for hwcomm: the CAN frames). The bytes on the wire are those of a plain
``publish`` (``serialize_message`` + ``rcl_publish_serialized_message`` would not do: its
buffer carries the estimated size, trailing zeros that rosbags refuses). Messages go out
in order, none is dropped unless ``capacity`` are queued. Where the fast path is off or
its internals are missing (:mod:`cambada_motion.fastpaths`), it publishes in the caller,
as a plain publisher.
"""
from __future__ import annotations

import collections
import ctypes
import threading
import time
from typing import Callable



def _loaded_library(name: str) -> str | None:
    """The path of a shared library this process has loaded (rclpy loads librcl)."""
    try:
        with open('/proc/self/maps') as f:
            for line in f:
                path = line.rstrip().rsplit(' ', 1)[-1]
                if path.endswith('/' + name):
                    return path
    except OSError:
        pass
    return None


def _capsule_pointer(capsule) -> int:
    get = ctypes.pythonapi.PyCapsule_GetPointer
    get.restype, get.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    name = ctypes.pythonapi.PyCapsule_GetName
    name.restype, name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    return get(capsule, name(capsule))


def rcl_writer(publisher):
    """(prepare, write, free) for ``publisher``: ``prepare(msg)`` makes the message's C
    struct (needs the GIL), ``write(struct)`` publishes it with ``rcl_publish`` and frees
    it (the GIL released meanwhile; False on an error), ``free(struct)`` frees one not
    written. None (and one WARN, :mod:`cambada_motion.fastpaths`) where the fast path is
    switched off or what it relies on is missing: the caller then publishes as usual."""
    from .. import fastpaths
    if not fastpaths.enabled('rcl_publish'):
        fastpaths.fall_back('rcl_publish', f'{fastpaths.ENV}')
        return None
    path = _loaded_library('librcl.so')
    if path is None:
        fastpaths.fall_back('rcl_publish', 'librcl.so is not in /proc/self/maps')
        return None
    msg_type = publisher.msg_type
    try:
        type(msg_type).__import_type_support__()
        create = ctypes.CFUNCTYPE(ctypes.c_void_p)(
            _capsule_pointer(msg_type._CREATE_ROS_MESSAGE))
        convert = ctypes.PYFUNCTYPE(ctypes.c_bool, ctypes.py_object, ctypes.c_void_p)(
            _capsule_pointer(msg_type._CONVERT_FROM_PY))
        destroy = ctypes.CFUNCTYPE(None, ctypes.c_void_p)(
            _capsule_pointer(msg_type._DESTROY_ROS_MESSAGE))
        publish = ctypes.CDLL(path).rcl_publish
        publish.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        publish.restype = ctypes.c_int
        reset = ctypes.CDLL(_loaded_library('librcutils.so')
                            or 'librcutils.so').rcutils_reset_error
        pointer = publisher.handle.pointer
    except (AttributeError, OSError, TypeError, ValueError) as exc:   # a renamed internal
        fastpaths.fall_back('rcl_publish', f'{type(exc).__name__}: {exc}')
        return None

    def prepare(msg):
        struct = create()
        if not struct:
            raise MemoryError(f'no {msg_type.__name__} struct')
        if not convert(msg, struct):
            destroy(struct)
            raise TypeError(f'{msg_type.__name__}: message does not convert')
        return struct

    def write(struct) -> bool:
        try:
            if publish(pointer, struct, None) != 0:
                reset()          # rcl's error state is per thread: clear it for the next
                return False
            return True
        finally:
            destroy(struct)
    return prepare, write, destroy


class PublishingThread:
    """One thread that writes the messages of several :class:`BackgroundPublisher` s, in
    the order they were published (one wake-up per control cycle, not one per topic)."""

    def __init__(self, name: str = 'publishing', clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self._queue: collections.deque = collections.deque()
        self._cond = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, pub: 'BackgroundPublisher', data) -> None:
        with self._cond:
            if pub.queued >= pub.capacity:
                for i, (p, old) in enumerate(self._queue):   # its oldest goes
                    if p is pub:
                        del self._queue[i]
                        pub.free(old)
                        break
                pub.queued -= 1
                pub.dropped += 1
            self._queue.append((pub, data))
            pub.queued += 1
            pub.max_queued = max(pub.max_queued, pub.queued)
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                pub, data = self._queue.popleft()
                pub.queued -= 1
            start = self._clock()
            ok = pub.write(data)
            took = self._clock() - start
            with self._cond:
                pub.failed += not ok
                pub.max_write = max(pub.max_write, took)

    def stats(self, pub: 'BackgroundPublisher') -> dict:
        with self._cond:
            out = {'max_queued': pub.max_queued, 'max_write_ms': 1e3 * pub.max_write,
                   'dropped': pub.dropped, 'failed': pub.failed}
            pub.max_queued, pub.max_write = pub.queued, 0.0
        return out

    def close(self, timeout: float = 1.0) -> None:
        """Stops the thread (messages still queued are not sent); call it before the
        node is destroyed, as the thread writes through the node's publishers."""
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout)
        with self._cond:
            while self._queue:
                pub, old = self._queue.popleft()
                pub.free(old)


class BackgroundPublisher:
    """Publishes ``publisher``'s messages from ``thread`` (a :class:`PublishingThread`;
    None: a thread of its own). See the module.

    ``writer`` (tests) replaces :func:`rcl_writer`'s (prepare, write, free). :meth:`stats`
    gives, since the last call, the most messages queued at once and the longest write
    (ms), and in all the messages dropped (``capacity`` queued already: the oldest goes)
    and the failed writes.
    """

    def __init__(self, publisher, thread: PublishingThread | None = None, capacity: int = 100,
                 writer=None, inline: bool = False):
        self.publisher = publisher
        self.capacity = capacity
        # inline: publish in the caller (a lockstep node: simulated time waits for it)
        writer = None if inline else writer or rcl_writer(publisher)
        self.prepare, self.write, self.free = writer or (None, None, None)
        self.queued = self.max_queued = self.dropped = self.failed = 0
        self.max_write = 0.0
        self._own = None
        self._thread = None
        if writer is not None:
            if thread is None:
                thread = self._own = PublishingThread(f'pub{publisher.topic_name}')
            self._thread = thread

    @property
    def in_background(self) -> bool:
        return self._thread is not None

    def publish(self, msg) -> None:
        if self._thread is None:
            self.publisher.publish(msg)
        else:
            self._thread.put(self, self.prepare(msg))

    def stats(self) -> dict:
        if self._thread is None:
            return {'max_queued': 0, 'max_write_ms': 0.0, 'dropped': 0, 'failed': 0}
        return self._thread.stats(self)

    def close(self, timeout: float = 1.0) -> None:
        """Stops its own thread, if it has one (a shared one is closed by its owner)."""
        if self._own is not None:
            self._own.close(timeout)
