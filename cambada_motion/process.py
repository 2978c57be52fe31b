"""How a node process runs: the executor and a clean main."""
from __future__ import annotations

import faulthandler
import gc
import os
import sys
import signal
import threading
import traceback
from typing import Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .throttle import ThrottledLog


#: Environment variable choosing every node's executor: ``events``
#: (rclpy.experimental.EventsExecutor) or ``single`` (SingleThreadedExecutor); unset, each
#: node's own (:func:`main_for`'s ``executor_kind``). ``benchmark`` compares the two:
#: EventsExecutor took about half the CPU, with smaller hop latencies and timer jitter, in
#: two of three runs here (docs/tools.md, "benchmark").
EXECUTOR_ENV = 'CAMBADA_MOTION_EXECUTOR'


def make_executor(default: str = 'events'):
    kind = os.environ.get(EXECUTOR_ENV, default)
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind != 'single':
        raise SystemExit(f'{EXECUTOR_ENV}={kind!r}: expected single or events')
    return SingleThreadedExecutor()


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """In a child process: ``sig`` when the process that started it dies (Linux prctl
    PR_SET_PDEATHSIG); nothing where prctl is missing."""
    import ctypes
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, sig)
    except (OSError, AttributeError):
        pass


#: Set by a tool that starts a node (the launcher): the pid of the process the node must
#: not outlive. The node itself asks for the signal at its start (:func:`main_for`), so
#: nothing runs between fork and exec in a process with DDS threads (no ``preexec_fn``).
PARENT_ENV = 'CAMBADA_MOTION_DIE_WITH'


def die_with_parent_from_env(sig: int = signal.SIGTERM) -> None:
    """With :data:`PARENT_ENV` set: ``sig`` when that process dies, and an exit at once if
    it has died already (before the prctl took)."""
    parent = os.environ.get(PARENT_ENV)
    if not parent:
        return
    die_with_parent(sig)
    if str(os.getppid()) != parent:
        os._exit(0)


def _threads() -> list[int]:
    """The thread ids of this process (0, this thread, where /proc is missing)."""
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return [0]


def run_in_background(nice: int = 10) -> str:
    """In a worker process whose work can wait (the delay estimation): SCHED_IDLE, so it
    runs only on CPU time that no node wants; a node that wakes preempts it at once. Any
    process may lower its own policy so; where it is refused, ``nice`` instead, with which
    a waking node may still wait for the worker's time slice. Returns what it got."""
    try:
        for tid in _threads():      # every thread (a BLAS pool too); later ones inherit it
            try:
                os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))
            except ProcessLookupError:
                continue
        return 'SCHED_IDLE'
    except (OSError, AttributeError):
        try:
            os.nice(nice)
        except OSError:
            pass
        return f'nice {os.nice(0)}'


def set_thread_priority(priority: int) -> str | None:
    """Runs every thread of this process (the executor's, the middleware's, the CAN
    writer's, and those started later, which inherit it) under SCHED_FIFO at ``priority``
    (1-99), as ros2_control's controller_manager does with its ``thread_priority``; 0 =
    the normal scheduler. Returns why it could not, or None. It needs root, CAP_SYS_NICE
    or an rtprio limit (``/etc/security/limits.conf``); the kernel's RT throttling
    (``sched_rt_runtime_us``) keeps 5 % of each second for everything else."""
    tids = _threads()
    main = threading.get_native_id()
    for tid in tids:
        if priority <= 0:
            policy, prio = os.SCHED_OTHER, 0
        else:   # the executor's thread (the control cycle) above the middleware's, so
            # that it also preempts their work in other such processes
            policy, prio = os.SCHED_FIFO, priority if tid == main else max(1, priority - 1)
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(prio))
        except ProcessLookupError:   # a thread that ended meanwhile
            continue
        except OSError as exc:
            return f'{exc.strerror or exc}'
    return None


def middleware_threads() -> list[int]:
    """The thread ids of this process's middleware threads (Fast DDS names them
    ``dds.*``: shared-memory and UDP receivers, the event thread, the sender)."""
    out = []
    for tid in _threads():
        try:
            with open(f'/proc/self/task/{tid}/comm') as f:
                if f.read().startswith('dds.'):
                    out.append(tid)
        except OSError:   # a thread that ended meanwhile
            continue
    return out


def set_executor_priority(priority: int) -> str | None:
    """Runs the calling thread (a node's executor: its callbacks, the control cycle) under
    SCHED_FIFO at ``priority`` (1-99; 0 = the normal scheduler) with SCHED_RESET_ON_FORK:
    the threads and processes it starts later (the agent's optimiser and delay workers)
    run with the normal scheduler, not above the work they must leave the CPU to. The
    other threads of the process keep theirs. Returns why it could not, or None."""
    if priority <= 0:
        policy, param = os.SCHED_OTHER, os.sched_param(0)
    else:
        policy, param = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority)
    try:
        os.sched_setscheduler(0, policy, param)
    except OSError as exc:
        return f'{exc.strerror or exc}'
    return None


def set_middleware_priority(priority: int) -> str | None:
    """Runs this process's middleware threads (:func:`middleware_threads`, after
    ``rclpy.init``) under SCHED_FIFO at ``priority`` (1-99; 0 = the normal scheduler),
    the rest of the process as it was. On the normal scheduler, with five robots on two
    cores, the nodes' publishes (hwcomm's, in its 100 Hz cycle, among them) now and then
    took tens of ms and the agents' cycles came late; with these threads raised, much less
    often (docs/middleware.md, "Real-time scheduling").
    These threads only hand messages on, so the lowest real-time priority is enough.
    Returns why it could not, or None."""
    policy = os.SCHED_FIFO if priority > 0 else os.SCHED_OTHER
    for tid in middleware_threads():
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(max(priority, 0)))
        except ProcessLookupError:
            continue
        except OSError as exc:
            return f'{exc.strerror or exc}'
    return None


class StartupError(Exception):
    """Raised by a node's constructor when it must not run (a parameter given at
    start-up that it cannot accept): :func:`main_for` logs it (as ``node``'s, when given)
    and exits with status 2."""

    def __init__(self, message: str, node: str | None = None):
        super().__init__(message)
        self.node = node


def _bad_command_line(argv, exc: Exception) -> int:
    """rclpy refused the command line: ``--ros-args --help`` prints the ROS arguments'
    usage (exit 0); anything else one FATAL line with rcl's reason (exit 2), no traceback."""
    name = os.path.basename(argv[0]) if argv else 'node'
    if '--help' in argv or '-h' in argv:
        print(f'usage: {name} [--ros-args [--params-file FILE] [-p NAME:=VALUE] '
              f'[-r FROM:=TO] [-r __ns:=/NAMESPACE] [--log-level LEVEL]]\n'
              f'The parameters, topics and their meaning: the package\'s docs/reference.md.')
        return 0
    reason = str(exc).split(', at ')[0]
    print(f'[FATAL] [{name}]: not started: {reason}', file=sys.stderr)
    return 2


def main_for(node_factory: Callable[[], Node], args=None, executor_kind: str = 'events') -> int:
    """Runs a node until Ctrl-C / SIGTERM, then closes it and exits 0. ``executor_kind``:
    the node's executor (:func:`make_executor`) unless :data:`EXECUTOR_ENV` chooses one.

    The signals only set a flag, checked between callbacks (within 0.1 s): a shutdown
    never interrupts a callback or rclpy's C++ code half-way (rclpy's own handlers can, and
    then a message take or publish fails with an unrelated error and exit code 1).
    A :class:`StartupError` from the constructor ends the process with status 2 and
    its reason (logged FATAL). ``node.close()`` is called if present. An exception escaping a callback is logged
    and the node goes on. SIGUSR1 dumps every thread's stack to stderr
    (the launcher sends it to a node that does not exit in time, before killing it).
    """
    die_with_parent_from_env()   # before any thread starts: a killed runner leaves no node
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    argv = sys.argv if args is None else args
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:   # the command line: a mistyped params file, --help, ...
        return _bad_command_line(argv, exc)
    from . import fastpaths
    fastpaths.apply()
    node = None
    executor = make_executor(executor_kind)
    try:
        try:
            node = node_factory()
        except StartupError as exc:
            # A value nobody chose must not drive the robot: say why and exit non-zero.
            rclpy.logging.get_logger(exc.node or 'cambada_motion').fatal(f'not started: {exc}')
            return 2
        executor.add_node(node)
        # Everything built at start-up (modules, messages' classes, the node) never dies:
        # out of the collector's generations, a full collection in a cycle stays short.
        gc.freeze()
        log = ThrottledLog(node.get_logger())
        while not stop.is_set() and rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:   # a bug in one callback must not take the node down:
                # log it and go on; the watchdogs keep the robot safe meanwhile
                log.error('callback', 'callback failed, node goes on:\n' + traceback.format_exc())
    finally:
        # A C-level watchdog: rarely (docs/limits.md) rcl's node teardown
        # spins inside the middleware holding the GIL; then dump the stacks to the log and
        # exit (status 1) after 3 s instead of hanging until someone kills the process.
        faulthandler.dump_traceback_later(3.0, exit=True)
        # The executor first: a node it still holds is "in use", and destroy_node then
        # waits for it for ever.
        executor.shutdown(timeout_sec=2.0)
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
