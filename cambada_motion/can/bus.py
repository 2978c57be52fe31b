"""python-can output of the wheel setpoint frames.

``interface``/``channel``/``bitrate`` go straight to :class:`can.Bus`: ``socketcan`` /
``can0`` on a robot, ``virtual`` here (python-can's in-process bus). Every frame sent can
also be written to a log file (candump ``.log``, ``.asc``, ``.blf`` or ``.csv``, by the
extension) that :class:`can.LogReader` reads back. Bus errors are returned, not raised.
"""
from __future__ import annotations

from typing import Sequence

import can

from .codec import WheelFrameCodec


class WheelBus:
    def __init__(self, codec: WheelFrameCodec, interface: str, channel: str,
                 bitrate: int, log_file: str = ''):
        self.codec = codec
        self.bus = can.Bus(interface=interface, channel=channel, bitrate=bitrate)
        self.logger = can.Logger(log_file) if log_file else None
        self.counter = 0
        self.frames_sent = 0
        self.clamped = 0

    def send(self, wheels: Sequence[float], stamp: float, enable: bool = True) -> str | None:
        """Sends one frame; returns None, or the error text if the bus refused it."""
        data, clamped = self.codec.encode(wheels, self.counter, enable)
        self.clamped += clamped
        msg = can.Message(arbitration_id=self.codec.frame_id, data=data,
                          is_extended_id=False, timestamp=stamp)
        self.counter = (self.counter + 1) % 256
        try:
            self.bus.send(msg, timeout=0.005)
        except can.CanError as exc:
            return str(exc)
        self.frames_sent += 1
        if self.logger is not None:
            self.logger.on_message_received(msg)
        return None

    def close(self, stamp: float) -> None:
        """Motors off (zero setpoints, Enable = 0), then release the bus."""
        try:
            self.send((0.0, 0.0, 0.0), stamp, enable=False)
        finally:
            if self.logger is not None:
                self.logger.stop()
            self.bus.shutdown()
