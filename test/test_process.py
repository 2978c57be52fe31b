"""How node processes and their workers are scheduled (cambada_motion/process.py)."""
import os
import subprocess
import sys
import textwrap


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
