"""The benchmark's graph parts run (no timing is asserted: the numbers come from running
``benchmark``, never from a test): the raw ping between two processes, a team of two."""
from cambada_motion.tools.benchmark import hops, team


def test_raw_ping_between_two_processes(domain_id):
    stats = hops.raw_ping('single', domain_id, 1.0)
    assert stats['count'] > 50 and 0.0 < stats['median_ms'] <= stats['p99_ms']


def test_team_of_two_namespaced_robots(tmp_path, domain_id):
    """benchmark --robots: two robots drive side by side; the figures are there (no
    timing asserted: that is the benchmark's job)."""
    r = team.team('events', domain_id, str(tmp_path), 2, 2.0)
    assert r['robots'] == 2 and r['nodes'] == 6 and r['all_alive']
    assert r['odom_to_can']['count'] > 20 and r['odom_to_can']['median_ms'] > 0.0
    assert r['hwcomm_overruns'] is not None and r['agent_overruns'] is not None
    assert r['probe_missed_frames'] >= 0 and r['probe_cpu_percent'] > 0.0
    text = team.report_team({'executor': 'events', 'seconds': 2.0, 'team': [r],
                                  'tf': 'namespaced'})
    assert 'namespaced TF' in text
    assert '| 2 | 1 | 6 |' in text and '- 2 robots: no hwcomm overrun' in text
