"""A python-can bus whose faults a test switches from outside the process.

``can_interface: fault_injection`` with ``can_channel: <path of a control file>``. The
file holds one word, read (when its modification time changes) at every send and open:

=========  ==================================================================
``ok``     frames are accepted (kept for :attr:`sent`)
``error``  every send raises :class:`can.CanOperationError` (a bus error)
``full``   every send waits for its timeout, then raises (transmit buffer full)
``gone``   sends raise, and opening fails with OSError (the interface vanished)
=========  ==================================================================

A missing file means ``ok``. It is a test double, like python-can's ``virtual`` bus, and
is not for robots.
"""
from __future__ import annotations

import os
import time

import can

MODES = ('ok', 'error', 'full', 'gone')


def _mode(path: str, cache: dict) -> str:
    try:
        mtime = os.stat(path).st_mtime_ns
    except FileNotFoundError:
        return 'ok'
    if cache.get('mtime') != mtime:
        with open(path) as f:
            word = f.read().strip() or 'ok'
        cache.update(mtime=mtime, mode=word if word in MODES else 'error')
    return cache['mode']


class FaultInjectionBus(can.BusABC):
    def __init__(self, channel: str, **kwargs):
        self._path = channel
        self._cache: dict = {}
        if _mode(self._path, self._cache) == 'gone':
            raise OSError(f'fault injection: interface {channel} is gone')
        self.sent = 0
        super().__init__(channel=channel, **kwargs)
        self.channel_info = f'fault injection ({channel})'

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        mode = _mode(self._path, self._cache)
        if mode == 'full':
            time.sleep(timeout or 0.0)
            raise can.CanOperationError('fault injection: transmit buffer full')
        if mode == 'error':
            raise can.CanOperationError('fault injection: bus error')
        if mode == 'gone':
            raise can.CanOperationError('fault injection: interface gone')
        self.sent += 1

    def _recv_internal(self, timeout):
        return None, False
