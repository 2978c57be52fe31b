"""The CAN frame of the wheel setpoints: DBC layout, clamping, bus wrapper."""
import os
import time

import can
import cantools
import pytest

from cambada_motion.can import WheelBus, WheelFrameCodec

DBC = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'cambada_wheels.dbc')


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


class _BlockingBus(can.BusABC):
    """A bus whose send blocks until released: a stuck driver."""

    def __init__(self, release, entered, **kw):
        self.release, self.entered, self.sent = release, entered, []
        super().__init__(channel='blocking', **kw)

    def send(self, msg, timeout=None):
        self.entered.set()
        self.release.wait()
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        return None, False


def test_submit_never_blocks_and_keeps_only_the_newest_frame():
    import threading
    release, entered = threading.Event(), threading.Event()
    inner = _BlockingBus(release, entered)
    bus = WheelBus(WheelFrameCodec(DBC), 'x', 'x', 500000, opener=lambda: inner)
    bus.submit((0.0, 0.0, 0.0), 0.0)
    assert entered.wait(2.0)           # the writer is stuck in the first send
    for k in range(1, 5):              # these return at once
        bus.submit((float(k), 0.0, 0.0), float(k))
    assert bus.frames_dropped == 3     # frames 1..3 replaced by the newer ones
    release.set()
    assert bus.flush(2.0)
    assert [bus.codec.wheels(m.data)[0] for m in inner.sent] == [0.0, 4.0]
    bus.close(9.0)
    assert bus.codec.decode(inner.sent[-1].data)['Enable'] == 0


def test_fault_injection_bus_errors_reopen_and_recovery(tmp_path):
    control = tmp_path / 'control'
    log = str(tmp_path / 'frames.log')
    bus = WheelBus(WheelFrameCodec(DBC), 'fault_injection', str(control), 500000, log,
                   reopen_after=3, reopen_period=0.0)
    assert bus.is_open and bus.delivering()
    bus.submit((1.0, 1.0, 1.0), 1.0)
    assert bus.flush(1.0) and bus.frames_sent == 1
    control.write_text('error')
    for k in range(3):
        bus.submit((1.0, 1.0, 1.0), 2.0 + k)
        assert bus.flush(1.0)
    assert bus.send_errors == 3 and not bus.delivering() and not bus.is_open
    assert 'bus error' in bus.last_error
    control.write_text('gone')
    bus.submit((1.0, 1.0, 1.0), 6.0)
    assert bus.flush(1.0) and not bus.is_open and 'gone' in bus.last_error
    control.write_text('ok')
    bus.submit((2.0, 2.0, 2.0), 7.0)
    assert bus.flush(1.0) and bus.is_open and bus.healthy and bus.reopens == 1
    bus.close(8.0)
    frames = list(can.LogReader(log))
    assert [f.timestamp for f in frames] == [1.0, 7.0, 8.0]


def test_a_full_buffer_costs_the_writer_its_timeout_not_the_caller(tmp_path):
    control = tmp_path / 'control'
    control.write_text('full')
    bus = WheelBus(WheelFrameCodec(DBC), 'fault_injection', str(control), 500000,
                   send_timeout=0.2, reopen_after=100)
    bus.submit((1.0, 0.0, 0.0), 1.0)
    deadline = time.monotonic() + 2.0
    while not bus._busy and time.monotonic() < deadline:      # the writer took it
        time.sleep(0.001)
    bus.submit((2.0, 0.0, 0.0), 1.01)            # returns while the writer waits
    assert not bus.flush(0.05)                   # the writer is still in its 0.2 s send
    assert bus.flush(2.0) and bus.send_errors == 2
    bus.close(2.0, timeout=1.0)


def test_the_fault_injection_bus_is_a_python_can_interface(tmp_path):
    """Registered through the package's ``can.interface`` entry point: python-can opens it
    by name, as any other interface, and hwcomm's open_bus has no case of its own."""
    from cambada_motion.can.faultbus import FaultInjectionBus
    control = tmp_path / 'control'
    control.write_text('ok')
    bus = can.Bus(interface='fault_injection', channel=str(control), bitrate=500000)
    try:
        assert isinstance(bus, FaultInjectionBus)
        bus.send(can.Message(arbitration_id=1, data=b'\x00'))
        control.write_text('error')
        with pytest.raises(can.CanOperationError):
            bus.send(can.Message(arbitration_id=1, data=b'\x00'))
    finally:
        bus.shutdown()
