"""A run's ROS domain is held across processes: a second run takes the next free one."""
import multiprocessing

from cambada_motion.tools.harness import domains


def _hold(wanted, started, release, got):
    with domains.held_domain(wanted) as d:
        got.put(d)
        started.set()
        release.wait(10.0)


def test_a_domain_held_by_another_process_is_not_given_again(tmp_path, monkeypatch):
    monkeypatch.setattr(domains, 'lock_dir', lambda: str(tmp_path))
    ctx = multiprocessing.get_context('fork')
    started, release, got = ctx.Event(), ctx.Event(), ctx.Queue()
    other = ctx.Process(target=_hold, args=(100, started, release, got))
    other.start()
    try:
        assert started.wait(10.0) and got.get(timeout=10.0) == 100
        with domains.held_domain(100) as d:
            assert d == 1                      # 100 is held: the next, round to 1
        with domains.held_domain(7) as d:
            assert d == 7
    finally:
        release.set()
        other.join(10.0)
    with domains.held_domain(100) as d:        # released with its process
        assert d == 100
