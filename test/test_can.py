"""The CAN frame of the wheel setpoints: DBC layout, clamping, bus wrapper."""
import os

import can
import cantools
import pytest

from cambada_motion.can import WheelBus, WheelFrameCodec

DBC = os.path.join(os.path.dirname(__file__), '..', 'config', 'cambada_wheels.dbc')


def test_round_trip_with_the_dbc_resolution():
    codec = WheelFrameCodec(DBC)
    data, clamped = codec.encode((12.3449, -3.21, 0.0), 7)
    assert not clamped and len(data) == 8
    assert codec.wheels(data) == pytest.approx((12.34, -3.21, 0.0), abs=1e-9)   # 0.01 rad/s per bit
    # independent decode with cantools straight from the file
    msg = cantools.database.load_file(DBC).get_message_by_frame_id(codec.frame_id)
    assert msg.decode(data)['Counter'] == 7 and msg.decode(data)['Enable'] == 1


def test_out_of_range_is_clamped_not_raised():
    codec = WheelFrameCodec(DBC)
    data, clamped = codec.encode((1e6, -1e6, 1.0), 300)
    assert clamped
    assert codec.wheels(data) == pytest.approx((327.67, -327.68, 1.0))
    assert codec.decode(data)['Counter'] == 300 % 256


def test_bus_sends_logs_and_turns_motors_off(tmp_path):
    log = str(tmp_path / 'frames.log')
    bus = WheelBus(WheelFrameCodec(DBC), 'virtual', 'test_can_bus', 500000, log)
    listener = can.Bus(interface='virtual', channel='test_can_bus')
    bus.submit((1.0, 2.0, 3.0), 10.0)
    rx = listener.recv(timeout=1.0)
    assert rx.arbitration_id == 0x100 and bus.codec.wheels(rx.data) == pytest.approx((1, 2, 3))
    bus.close(11.0)
    listener.shutdown()
    frames = list(can.LogReader(log))
    assert [f.timestamp for f in frames] == [10.0, 11.0]
    assert bus.codec.decode(frames[-1].data)['Enable'] == 0
