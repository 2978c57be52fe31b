"""fake_odometry: its ground truth through a pause of its process. Node-level tests: the real
executables of the colcon install, as processes, with the config YAML, over real topics
(scripts/test.sh builds and sources them)."""
import signal
import time


import msg_defs
from msg_defs.conversions import to_sec
from cambada_motion.tools.harness.probe import Probe
from graph_support import (STARTUP, start)


def test_ground_truth_stays_complete_when_the_simulator_pauses(graphs, tmp_path, domain_id):
    """fake_odometry stopped for 0.5 s (SIGSTOP, as a process blocked inside the
    middleware): once it runs again it publishes the ground_truth samples it missed, at
    their own times, so the record has no hole (the drills measure stops on it) and it
    says so in its log."""
    g = start(graphs, tmp_path, domain_id, fake_odometry={}, only=True)
    probe = Probe(domain_id=domain_id, topics=(msg_defs.GROUND_TRUTH,))
    try:
        assert probe.wait_for(lambda: len(probe.get(msg_defs.GROUND_TRUTH)) > 20, STARTUP)
        proc = g.process('fake_odometry').proc
        t_stop = time.time()
        proc.send_signal(signal.SIGSTOP)
        probe.wait_for(lambda: time.time() > t_stop + 0.5, 1.0)   # a pause, not a wait
        proc.send_signal(signal.SIGCONT)
        assert probe.wait_for(lambda: any(to_sec(m.header.stamp) > t_stop + 1.0
                                          for m in probe.get(msg_defs.GROUND_TRUTH)), 5.0)
        stamps = [to_sec(m.header.stamp) for m in probe.get(msg_defs.GROUND_TRUTH)]
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        assert max(gaps) < 0.05, max(gaps)      # 100 Hz: nothing of the 0.5 s is missing
        assert all(g_ > 0.0 for g_ in gaps)     # in order
    finally:
        probe.close()
    assert 'simulation paused for' in g.process('fake_odometry').log()
