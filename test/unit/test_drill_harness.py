"""The fault drills' judgement of a timing tail against the CPU the host withheld."""
from cambada_motion.tools.drills import harness
from cambada_motion.tools.drills.harness import DrillResult, cpu_stolen


def test_a_tail_is_judged_when_the_host_gave_the_cpu():
    r = DrillResult('load', 'flood')
    r.judge_tail('tail', False, 0.05)
    r.judge_tail('tail_unknown_host', True, None)     # no steal count: judged
    assert r.checks == {'tail': False, 'tail_unknown_host': True} and not r.ok
    assert r.unjudged == {}


def test_a_tail_is_reported_not_judged_when_the_host_withheld_the_cpu():
    r = DrillResult('load', 'flood', checks={'rate': True})
    r.judge_tail('tail', False, harness.STOLEN_LIMIT + 0.35)
    assert 'tail' not in r.checks and r.ok
    assert r.unjudged == {'tail': 'the host withheld 45 % of the CPU'}
    assert 'tail not judged (the host withheld 45 % of the CPU)' in harness.drill_table([r])


def test_the_share_withheld_is_steal_over_all_ticks(monkeypatch):
    monkeypatch.setattr(harness, 'cpu_ticks', lambda: (150, 1100))
    assert cpu_stolen((100, 1000)) == 0.5         # 50 of the 100 ticks since the mark
    assert cpu_stolen(None) is None and cpu_stolen((150, 1100)) is None
