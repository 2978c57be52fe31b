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

So: the caller serialises the message (microseconds, C code) and queues the bytes; a
thread of its own writes them with ``rcl_publish_serialized_message`` called through
ctypes, which releases the GIL for the length of the call. A write that waits then
delays only the later messages of this topic, never the caller's cycle (for hwcomm: the
CAN frames). Messages go out in order, none is dropped unless ``capacity`` are queued.
Where librcl cannot be found, it publishes in the caller, as a plain publisher.
"""
from __future__ import annotations

import collections
import ctypes
import threading
import time
from typing import Callable

from rclpy.serialization import serialize_message


class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _SerializedMessage(ctypes.Structure):
    """rcl_serialized_message_t (rcutils_uint8_array_t): the buffer is ours, so the
    allocator stays empty and rcl never frees it."""
    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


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


def rcl_serialized_writer(publisher) -> Callable[[bytes], bool] | None:
    """A function that writes serialised bytes on ``publisher`` through rcl, releasing
    the GIL while it does (None where librcl is not found). Returns False on an error."""
    path = _loaded_library('librcl.so')
    if path is None:
        return None
    rcl = ctypes.CDLL(path)
    fn = rcl.rcl_publish_serialized_message
    fn.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
    fn.restype = ctypes.c_int
    reset = ctypes.CDLL(_loaded_library('librcutils.so') or 'librcutils.so').rcutils_reset_error
    pointer = publisher.handle.pointer

    def write(data: bytes) -> bool:
        buf = ctypes.create_string_buffer(data, len(data))
        msg = _SerializedMessage(ctypes.cast(buf, ctypes.c_void_p), len(data), len(data),
                                 _Allocator())
        if fn(pointer, ctypes.byref(msg), None) != 0:
            reset()              # rcl's error state is per thread: clear it for the next
            return False
        return True
    return write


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

    def put(self, pub: 'BackgroundPublisher', data: bytes) -> None:
        with self._cond:
            if pub.queued >= pub.capacity:
                for i, (p, _) in enumerate(self._queue):   # its oldest goes
                    if p is pub:
                        del self._queue[i]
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


class BackgroundPublisher:
    """Publishes ``publisher``'s messages from ``thread`` (a :class:`PublishingThread`;
    None: a thread of its own). See the module.

    ``write`` (tests) replaces the rcl write. :meth:`stats` gives, since the last call,
    the most messages queued at once and the longest write (ms), and in all the messages
    dropped (``capacity`` queued already: the oldest goes) and the failed writes.
    """

    def __init__(self, publisher, thread: PublishingThread | None = None, capacity: int = 100,
                 write: Callable[[bytes], bool] | None = None):
        self.publisher = publisher
        self.capacity = capacity
        self.write = write or rcl_serialized_writer(publisher)
        self.queued = self.max_queued = self.dropped = self.failed = 0
        self.max_write = 0.0
        self._own = None
        self._thread = None
        if self.write is not None:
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
            self._thread.put(self, serialize_message(msg))

    def stats(self) -> dict:
        if self._thread is None:
            return {'max_queued': 0, 'max_write_ms': 0.0, 'dropped': 0, 'failed': 0}
        return self._thread.stats(self)

    def close(self, timeout: float = 1.0) -> None:
        """Stops its own thread, if it has one (a shared one is closed by its owner)."""
        if self._own is not None:
            self._own.close(timeout)
