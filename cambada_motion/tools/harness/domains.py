"""ROS domains held for the length of a run, across processes.

Two experiments (or a test and an experiment) on one machine pick their runs' domains
each from its own ROS_DOMAIN_ID; where the two ranges overlap, a run's graph hears the
other's (its odometry, its goals, its clock) and the run is spoiled or stalls. A run
therefore holds an exclusive lock on its domain's file (``flock``: released when the
process ends, however it ends) and takes the next free domain where another run holds
the one it was given.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile

#: the domains a run may take (0 and 101 left to the user)
FIRST, LAST = 1, 100


def lock_dir() -> str:
    path = os.path.join(tempfile.gettempdir(), f'cambada_motion-domains-{os.getuid()}')
    os.makedirs(path, exist_ok=True)
    return path


def _next(domain: int) -> int:
    return FIRST if domain >= LAST else domain + 1


@contextlib.contextmanager
def held_domain(wanted: int):
    """The domain ``wanted``, or the next one no other run holds, held until the block
    ends. Raises RuntimeError when every domain is held."""
    domain = min(max(wanted, FIRST), LAST)
    for _ in range(LAST - FIRST + 1):
        fd = os.open(os.path.join(lock_dir(), f'{domain}.lock'), os.O_CREAT | os.O_RDWR, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            domain = _next(domain)
            continue
        try:
            yield domain
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        return
    raise RuntimeError(f'every ROS domain {FIRST}..{LAST} is held by another run')
