"""How node processes and their workers are scheduled (cambada_motion/process.py)."""
import subprocess
import sys
import textwrap


def _run(code: str) -> str:
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=60, check=True).stdout.strip()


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
        import cambada_motion.nodes
        import numpy
        print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))
    ''')
    assert out == '1 1', out
