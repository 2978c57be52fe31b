"""How node processes and their workers are scheduled (cambada_motion/process.py)."""
import json
import os
import subprocess
import sys
import textwrap

import pytest


BLAS_VARS = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def _run(code: str) -> str:
    # without the BLAS variables: this test process may have them from an import of the
    # nodes, and a child that inherited them would pass without the package setting them
    env = {k: v for k, v in os.environ.items() if k not in BLAS_VARS}
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=60, check=True, env=env).stdout.strip()


def test_run_in_background_puts_every_thread_of_the_process_on_idle_time():
    """A thread started before the call (as a BLAS pool at numpy's import) and one started
    after it both end up SCHED_IDLE."""
    out = _run('''
        import os, threading
        from cambada_motion.process import run_in_background
        ev = threading.Event()
        before = threading.Thread(target=ev.wait); before.start()
        got = run_in_background()
        after = threading.Thread(target=ev.wait); after.start()
        tids = os.listdir('/proc/self/task')
        policies = {os.sched_getscheduler(int(t)) for t in tids}
        ev.set()
        print(got, policies == {os.SCHED_IDLE}, len(tids))
    ''')
    got, all_idle, threads = out.split()[0], out.split()[1], int(out.split()[-1])
    assert got == 'SCHED_IDLE' and all_idle == 'True' and threads >= 3, out


def test_importing_the_nodes_gives_numpy_one_blas_thread():
    out = _run('''
        import os
        before = os.environ.get('OPENBLAS_NUM_THREADS')
        import cambada_motion.nodes
        import numpy
        print(before, os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))
    ''')
    assert out == 'None 1 1', out


def test_set_middleware_priority_raises_the_dds_threads_and_nothing_else():
    """After rclpy.init: every Fast DDS thread (named dds.*) under SCHED_FIFO at the
    priority, the process's own threads (the main one, rclpy's) as they were; 0 puts them
    back on the normal scheduler. Without the right to SCHED_FIFO: the reason, nothing
    changed."""
    out = _run('''
        import json, os, rclpy
        from cambada_motion.process import middleware_threads, set_middleware_priority
        rclpy.init()
        node = rclpy.create_node('prio_probe')
        dds = set(middleware_threads())
        err = set_middleware_priority(1)
        def policy(t):
            return (os.sched_getscheduler(t), os.sched_getparam(t).sched_priority)
        others = {policy(int(t)) for t in os.listdir('/proc/self/task') if int(t) not in dds}
        raised = {policy(t) for t in dds}
        set_middleware_priority(0)
        back = {policy(t) for t in dds}
        node.destroy_node(); rclpy.shutdown()
        print(json.dumps([err, len(dds), sorted(raised), sorted(others), sorted(back)]))
    ''')
    err, n, raised, others, back = json.loads(out.splitlines()[-1])
    raised, others, back = ([tuple(p) for p in x] for x in (raised, others, back))
    assert n >= 3, out                               # receive, event and sender threads
    assert others == [(os.SCHED_OTHER, 0)] and back == [(os.SCHED_OTHER, 0)], out
    if os.geteuid() == 0:
        assert err is None and raised == [(os.SCHED_FIFO, 1)], out
    else:
        assert err and raised == [(os.SCHED_OTHER, 0)], out


def test_each_node_has_its_executor_unless_the_environment_names_one(monkeypatch):
    """The agent (an action server) spins on the SingleThreadedExecutor, the others on the
    EventsExecutor; CAMBADA_MOTION_EXECUTOR chooses one for every node."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from cambada_motion.nodes import agent
    from cambada_motion.process import EXECUTOR_ENV, make_executor
    assert agent.EXECUTOR == 'single'
    rclpy.init()
    try:
        monkeypatch.delenv(EXECUTOR_ENV, raising=False)
        assert isinstance(make_executor('single'), SingleThreadedExecutor)
        assert not isinstance(make_executor('events'), SingleThreadedExecutor)
        monkeypatch.setenv(EXECUTOR_ENV, 'events')
        assert not isinstance(make_executor('single'), SingleThreadedExecutor)
        monkeypatch.setenv(EXECUTOR_ENV, 'typo')
        with pytest.raises(SystemExit):
            make_executor('single')
    finally:
        rclpy.shutdown()
