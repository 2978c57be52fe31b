"""The wheel setpoint frame, as documented in ``config/cambada_wheels.dbc``.

The DBC file is the single description of the frame layout; this codec reads it with
cantools. Values outside a signal's range are clamped to it (and reported), never
raised on: a bad setpoint must not stop the bus.
"""
from __future__ import annotations

from typing import Sequence

import cantools

MESSAGE = 'WheelSetpoints'
WHEEL_SIGNALS = ('Wheel0Speed', 'Wheel1Speed', 'Wheel2Speed')


class WheelFrameCodec:
    def __init__(self, dbc_path: str, message: str = MESSAGE):
        db = cantools.database.load_file(dbc_path)
        self.message = db.get_message_by_name(message)
        self.frame_id = self.message.frame_id
        self._limits = {s.name: (s.minimum, s.maximum) for s in self.message.signals}
        missing = [s for s in (*WHEEL_SIGNALS, 'Counter', 'Enable') if s not in self._limits]
        if missing:
            raise ValueError(f'{dbc_path}: message {message} lacks signals {missing}')

    def _clamp(self, name: str, value: float) -> tuple[float, bool]:
        lo, hi = self._limits[name]
        v = min(max(value, lo), hi)
        return v, v != value

    def encode(self, wheels: Sequence[float], counter: int, enable: bool = True) -> tuple[bytes, bool]:
        """Frame data for the three wheel speeds (rad/s); True if any value was clamped."""
        values = {}
        clamped = False
        for name, v in zip(WHEEL_SIGNALS, wheels):
            values[name], c = self._clamp(name, float(v))
            clamped |= c
        values['Counter'] = counter % 256
        values['Enable'] = 1 if enable else 0
        return bytes(self.message.encode(values)), clamped

    def decode(self, data: bytes) -> dict:
        return self.message.decode(data)

    def wheels(self, data: bytes) -> tuple[float, float, float]:
        d = self.decode(data)
        return tuple(float(d[n]) for n in WHEEL_SIGNALS)
