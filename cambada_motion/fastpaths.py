"""The fast paths, fenced: each relies on something rclpy, rosidl or Linux does not promise,
so each checks at start-up that it is there and otherwise falls back to plain rclpy (or the
normal scheduler) with one WARN.

=============  ===========================================  ==================================
fast path      what it relies on                            fallback
=============  ===========================================  ==================================
rcl_publish    librcl in /proc/self/maps, rosidl's message  ``Publisher.publish`` in the
               capsules, ``rcl_publish`` through ctypes     caller (hwcomm's topics)
               (:mod:`cambada_motion.nodes.background_publisher`)
raw_cdr        the CDR layout of TwistStamped and           ``rclpy.serialization``
               JointState (:mod:`msg_defs.cdr`)              ``deserialize_message``
scheduling     SCHED_FIFO, SCHED_IDLE and thread names      the normal scheduler
               through ``os`` and /proc
               (:mod:`cambada_motion.process`)
=============  ===========================================  ==================================

``CAMBADA_MOTION_FAST_PATHS=off`` switches every one off (``=rcl_publish,raw_cdr`` keeps
only those): ``test/integration/test_fast_paths_off.py`` runs the node tests' core cases
so. ``benchmark`` measures what each saves (its core stages' rows "... fast path" and
"... plain rclpy"). No ROS import here.
"""
from __future__ import annotations

import os

ENV = 'CAMBADA_MOTION_FAST_PATHS'
NAMES = ('rcl_publish', 'raw_cdr', 'scheduling')
#: What each does instead.
FALLBACK = {'rcl_publish': 'Publisher.publish in the caller',
            'raw_cdr': 'rclpy.serialization.deserialize_message',
            'scheduling': 'the normal scheduler'}
_warned: set[str] = set()


def enabled(name: str) -> bool:
    """Whether the fast path ``name`` may be used in this process (the environment's
    choice; whether it works is each one's own check)."""
    value = os.environ.get(ENV, '').strip()
    if not value or value == 'on':
        return True
    if value == 'off':
        return False
    return name in {v.strip() for v in value.split(',')}


def fall_back(name: str, why: str) -> None:
    """One WARN per process and fast path: ``name`` is not used, and why."""
    if name in _warned:
        return
    _warned.add(name)
    import logging
    try:
        import rclpy.logging
        rclpy.logging.get_logger('cambada_motion').warning(
            f'fast path {name} off ({why}): {FALLBACK[name]} instead')
    except Exception:     # no rclpy logging in this process
        logging.getLogger('cambada_motion').warning('fast path %s off (%s): %s instead',
                                                    name, why, FALLBACK[name])


def apply() -> None:
    """At a node's start (:func:`cambada_motion.process.main_for`): the switches that are
    not checked where they are used."""
    if not enabled('raw_cdr'):
        from msg_defs import cdr
        cdr.set_raw(False)
        fall_back('raw_cdr', ENV)
