"""The benchmark's parts work (no timing is asserted: the numbers come from running
``benchmark``, never from a test)."""
import json
import math

from cambada_motion.core.cycle_monitor import LatencyWindow
from cambada_motion.tools.benchmark import report, stages, team


def test_latency_window_by_hand():
    w = LatencyWindow(capacity=5)
    for v in (0.003, 0.001, 0.002, 0.010, 0.004, 0.5):     # the sixth is over capacity
        w.add(v)
    out = w.window()
    assert out['count'] == 5 and out['median_ms'] == 3.0 and out['p99_ms'] == 10.0
    assert w.window()['count'] == 0


def test_core_costs_cover_every_stage():
    costs = stages.core_costs(repeat=1, calls=100)
    for stage in ('chord-arc compensation', 'classic limiter', 'direction-priority limiter',
                  'saturation scaling', 'inverse kinematics', 'forward kinematics',
                  'predictor (0.165 s of 100 Hz commands)', 'PID controller',
                  'time-optimal controller (plan_output cmd_vel)',
                  'time-optimal plan, 3 m with a 170 deg turn, world frame',
                  'time-optimal plan, the same, body frame, one fraction of a_max',
                  'plan optimiser (IPOPT, N = 40): the same move, from the plan above',
                  'plan optimiser (IPOPT, N = 40): 3 m sideways, from its plan',
                  'whole hwcomm cycle', 'whole agent cycle'):
        assert math.isfinite(costs[stage]) and costs[stage] > 0.0, stage




def test_report_renders_every_figure():
    hop = {'median_ms': 0.6, 'p99_ms': 1.0}
    ex = {'raw_ping': {'median_ms': 0.5, 'p99_ms': 0.9, 'count': 10},
          'hops': {'cmd_vel (agent -> hwcomm)': hop}, 'hop_ratio': 1.2,
          'graph_hop_median_ms': 0.6,
          'odom_to_can': {'median_ms': 20.0, 'p99_ms': 30.0, 'max_ms': 31.0, 'count': 5},
          'odom_to_can_fixed_rate': {'median_ms': 20.0, 'p99_ms': 30.0, 'max_ms': 31.0,
                                     'count': 5},
          'jitter': {h: {'rate_hz': 100.0, 'jitter_std_ms': 0.1, 'jitter_p99_ms': 0.2,
                         'jitter_max_ms': 0.3} for h in ('25 Hz', '50 Hz', '100 Hz')},
          'nodes': {n: {'cpu_percent': 5.0, 'rss_mib': 70.0}
                    for n in ('agent', 'hwcomm', 'fake_odometry')}}
    res = {'core_us': {'x': 1.0}, 'executors': {'single': ex, 'events': ex},
           'best_executor': 'single', 'hop_ratio': 1.2,
           'rates': {'hwcomm': {'sweep': [{'period_s': 0.01, 'rate_hz': 100.0, 'overruns': 0,
                                           'sustained': True}], 'highest_sustained_hz': 100.0}}}
    text = report.report(res)
    assert '**1.20**' in text and 'highest sustained 100 Hz' in text
    json.dumps(res)




def test_team_report_counts_the_runs_that_meet_the_goal():
    """--repeat: per N, how many runs had no hwcomm overrun and a p99 within the goal,
    and how many of the others had a machine stall."""
    def row(run, over, p99, stalls):
        return {'robots': 5, 'run': run, 'nodes': 15, 'cpu_percent': 100.0, 'rss_mib': 1.0,
                'hwcomm_overruns': over, 'agent_overruns': 0, 'all_alive': True,
                'odom_to_can': {'count': 9, 'median_ms': 1.0, 'p99_ms': p99, 'max_ms': p99},
                'machine_stalls': {'stalls': stalls, 'longest_ms': 5.0 * stalls}}
    rows = [row(1, 0, 8.0, 0), row(2, 2, 8.0, 1), row(3, 0, 15.0, 0), row(4, 0, 15.1, 0)]
    text = team.report_team({'executor': 'events', 'seconds': 8.0, 'repeat': 4,
                                  'team': rows, 'idle_stalls': [
                                      {'stalls': 2, 'longest_ms': 6.5},
                                      {'stalls': 0, 'longest_ms': 0.0}]})
    assert '4 runs of each size' in text
    assert 'for 8 s before each round of runs: machine stalls > 4 ms 2, 0 (longest 6.5 ms)' \
        in text, text
    assert ('- 5 robots: no hwcomm overrun and odometry to CAN p99 ≤ 15 ms in **2 of 4** '
            'runs; of the 2 that missed, 1 had a machine stall.') in text, text
    assert text.index('| 5 | 1 |') < text.index('| 5 | 4 |')
