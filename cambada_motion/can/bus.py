"""python-can output of the wheel setpoint frames, never blocking the control cycle.

``interface``/``channel``/``bitrate`` go straight to :class:`can.Bus`: ``socketcan`` /
``can0`` on a robot, ``virtual`` here (python-can's in-process bus), or
``fault_injection`` (:mod:`cambada_motion.can.faultbus`, for tests). Every frame sent
can also be written to a log file (candump ``.log``, ``.asc``, ``.blf`` or ``.csv``, by
the extension) that :class:`can.LogReader` reads back.

**Timing.** :meth:`WheelBus.submit` only puts the frame in a one-frame mailbox and
returns; a writer thread sends it (``send_timeout`` at most per attempt). A frame still
waiting when the next cycle's arrives is replaced — the newest setpoints are the only
ones worth sending — and counted as ``frames_dropped``. A full transmit buffer, a bus
error or a vanished interface can therefore never stall the control cycle.

**Faults.** Each failed send is counted (``send_errors``) and its reason kept
(``last_error``); the next cycle's frame is the retry. After ``reopen_after``
consecutive failures the bus is shut down and reopened, at most once per
``reopen_period`` seconds, until it works again (``reopens``). Nothing here raises after
construction.
"""
from __future__ import annotations

import threading
import time
from typing import Callable, Sequence

import can

from .codec import WheelFrameCodec


def open_bus(interface: str, channel: str, bitrate: int) -> can.BusABC:
    """python-can's bus of ``interface`` (``fault_injection`` is registered with python-can
    through this package's ``can.interface`` entry point, setup.py)."""
    return can.Bus(interface=interface, channel=channel, bitrate=bitrate)


class WheelBus:
    def __init__(self, codec: WheelFrameCodec, interface: str, channel: str,
                 bitrate: int, log_file: str = '', *, send_timeout: float = 0.005,
                 reopen_after: int = 10, reopen_period: float = 1.0,
                 opener: Callable[[], can.BusABC] | None = None):
        self.codec = codec
        self.describe = f'{interface}/{channel}'
        self._open = opener or (lambda: open_bus(interface, channel, bitrate))
        self.send_timeout = send_timeout
        self.reopen_after = reopen_after
        self.reopen_period = reopen_period
        self.logger = can.Logger(log_file) if log_file else None
        self.counter = 0
        self.frames_sent = 0
        self.frames_dropped = 0
        self.send_errors = 0
        self.consecutive_errors = 0
        self.reopens = 0
        self.clamped = 0
        self.last_error = ''
        self._bus: can.BusABC | None = None
        self._last_open_try = -float('inf')
        self._cond = threading.Condition()
        self._pending: can.Message | None = None
        self._busy = False
        self._stopping = False
        self._try_open()
        self._thread = threading.Thread(target=self._run, name='can_writer', daemon=True)
        self._thread.start()

    # --- the control cycle's side -------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._bus is not None

    @property
    def healthy(self) -> bool:
        return self._bus is not None and self.consecutive_errors == 0

    def delivering(self, tolerated: int = 3) -> bool:
        """False once ``tolerated`` sends in a row failed, or the bus is not open: the
        motor boards are not getting setpoints (and will stop on their own)."""
        return self._bus is not None and self.consecutive_errors < tolerated

    def submit(self, wheels: Sequence[float], stamp: float, enable: bool = True) -> None:
        """Queues one frame for the writer thread and returns at once."""
        data, clamped = self.codec.encode(wheels, self.counter, enable)
        self.clamped += clamped
        msg = can.Message(arbitration_id=self.codec.frame_id, data=data,
                          is_extended_id=False, timestamp=stamp)
        self.counter = (self.counter + 1) % 256
        with self._cond:
            if self._pending is not None:
                self.frames_dropped += 1
            self._pending = msg
            self._cond.notify()

    def flush(self, timeout: float = 0.5) -> bool:
        """Waits until the mailbox is empty and no send is under way (tests, close)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._pending is not None or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    def close(self, stamp: float, timeout: float = 0.5) -> None:
        """Motors off (zero setpoints, Enable = 0), sent within ``timeout``; then release."""
        self.submit((0.0, 0.0, 0.0), stamp, enable=False)
        self.flush(timeout)
        with self._cond:
            self._stopping = True
            self._cond.notify()
        self._thread.join(timeout)
        if self.logger is not None:
            self.logger.stop()
        self._shutdown_bus()

    # --- the writer thread --------------------------------------------------------------
    def _try_open(self) -> None:
        self._last_open_try = time.monotonic()
        try:
            self._bus = self._open()
        except Exception as exc:    # python-can raises many kinds (OSError, CanError, ...)
            self._bus = None
            self.last_error = f'CAN bus {self.describe} unavailable: {exc}'
            return
        self.consecutive_errors = 0
        self.last_error = ''

    def _shutdown_bus(self) -> None:
        bus, self._bus = self._bus, None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception:
                pass

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stopping:
                    self._cond.wait()
                if self._pending is None:    # stopping, nothing left to send
                    return
                msg, self._pending = self._pending, None
                self._busy = True
            try:
                self._send(msg)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _send(self, msg: can.Message) -> None:
        if self._bus is None:
            if time.monotonic() - self._last_open_try < self.reopen_period:
                self.frames_dropped += 1
                return
            self._try_open()
            if self._bus is None:
                self.frames_dropped += 1
                return
            self.reopens += 1
        try:
            self._bus.send(msg, timeout=self.send_timeout)
        except Exception as exc:    # CanError, OSError (interface gone), ...
            self.send_errors += 1
            self.consecutive_errors += 1
            self.last_error = f'CAN send on {self.describe} failed: {exc}'
            if self.consecutive_errors >= self.reopen_after:
                self._shutdown_bus()
                self._last_open_try = time.monotonic()
            return
        self.consecutive_errors = 0
        self.last_error = ''
        self.frames_sent += 1
        if self.logger is not None:
            self.logger.on_message_received(msg)
