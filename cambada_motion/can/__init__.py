"""CAN output of the wheel setpoints: a DBC-backed frame codec and a python-can bus wrapper."""
from .codec import WheelFrameCodec
from .bus import WheelBus

__all__ = ['WheelFrameCodec', 'WheelBus']
