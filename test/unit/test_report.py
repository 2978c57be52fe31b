"""The experiment report's moves figures, on records with hand-computed answers
(cambada_motion/tools/experiment/tables.py)."""
import math

from cambada_motion.tools.experiment.tables import (moves_repeats_table, moves_summary,
                                                   robustness_misses, robustness_table)


def _run(strategy, t, line=2.0, rest=2.1):
    return {'experiment': 'moves', 'variant': '2 m, 0 deg', 'strategy': strategy,
            'time_to_goal_s': t, 'line_optimum_s': line, 'rest_optimum_s': rest,
            'max_line_deviation_m': 0.002, 'overshoot_m': 0.001}


RECORDS = [_run('time_optimal', t) for t in (2.10, 2.15, 2.20)] + \
    [_run('pid', t) for t in (2.30, 2.40, 2.50)]


def test_the_repeats_table_leads_with_the_rest_optimum():
    """time_optimal: 2.15 s median, 2.20 worst; / 2.1 (the rest optimum) = 1.024, 1.048
    (all three within 1.05); / 2.0 (the line optimum) = 1.075, 1.100."""
    rows = moves_repeats_table(RECORDS)
    assert rows[0].count('|') == rows[1].count('|')
    assert rows[0].index('rest optimum') < rows[0].index('line optimum')
    to = next(r for r in rows if '| time_optimal |' in r)
    assert ('| 2 m, 0 deg | time_optimal | 3 | 2.15 / 2.20 | 1.024 / 1.048 | 3 | '
            '1.075 / 1.100 | 0.2 | 0.10 | yes |') == to, to
    pid = next(r for r in rows if '| pid |' in r)
    # 2.40 / 2.1 = 1.143, 2.50 / 2.1 = 1.190: none within 1.05
    assert '| 1.143 / 1.190 | 0 |' in pid and pid.endswith('|  |'), pid


def test_the_summary_counts_the_runs_against_the_rest_optimum():
    line = moves_summary(RECORDS)[0]
    assert line == ('time_optimal: 3/3 runs within 1.05× the rest optimum (1.000–1.048× it), '
                    '1.05–1.10× the line optimum, 3/3 within 1 cm of the line, 3/3 with '
                    'overshoot under 5 mm'), line


def _robust(strategy, t, rest=2.0, dev=0.005, over=0.002, err=0.003, yaw=0.0, **kw):
    return dict({'experiment': 'robustness', 'variant': 'noise: 2 m, 0 deg',
                 'strategy': strategy, 'run': f'{strategy}_{t}', 'time_to_goal_s': t,
                 'rest_optimum_s': rest, 'line_optimum_s': rest - 0.1,
                 'max_line_deviation_m': dev, 'overshoot_m': over, 'final_error_m': err,
                 'final_error_rad': yaw}, **kw)


def test_a_robustness_run_is_held_to_its_strategys_goals():
    """time_optimal: 1.10x the reference, 2 cm of line, 1 cm overshoot, 1 cm / 1 deg;
    pid: no time goal, 3 cm of line. On a slippery floor the reference is the larger
    condition bound (2.0 s rest optimum, 2.3 s with a_max = the traction)."""
    assert robustness_misses(_robust('time_optimal', 2.2)) == []            # 1.100
    assert robustness_misses(_robust('time_optimal', 2.3)) == ['time 1.150x']
    assert robustness_misses(_robust('time_optimal', 2.3, condition_rest_optimum_s=2.3)) == []
    assert robustness_misses(_robust('time_optimal', 2.0, dev=0.025,
                                     yaw=math.radians(1.5))) == ['line 2.5 cm', 'final 1.50 deg']
    assert robustness_misses(_robust('time_optimal', None)) == ['did not arrive']
    assert robustness_misses(_robust('pid', 3.0, dev=0.025, yaw=0.1)) == []
    assert robustness_misses(_robust('pid', 3.0, dev=0.031, over=0.012)) == \
        ['line 3.1 cm', 'overshoot 1.2 cm']
    rows = robustness_table([_robust('time_optimal', t) for t in (2.0, 2.1, 2.4)])
    assert rows[2] == ('| noise | time_optimal | 3 | 3 | 1.050 / 1.200 | 0.5 | 0.2 | '
                       '3.0 / 0.00 | 2/3 |'), rows[2]


def test_a_run_saves_its_settings_and_report_only_reads_them_back(tmp_path):
    """experiment --report-only regenerates a section with the run's own settings (a
    repeats run's table is the repeats table), not with today's command line."""
    from cambada_motion.tools.experiment.spec import parse_settings, save_settings, saved_settings
    assert saved_settings(str(tmp_path)) is None        # a run from before: none saved
    cfg, _ = parse_settings(['moves_repeats=10', 'moves_strategies=pid,time_optimal'], None)
    cfg['params_file'] = ''
    save_settings(str(tmp_path), cfg)
    back = saved_settings(str(tmp_path))
    assert back == cfg and back['moves_repeats'] == 10


def test_the_speed_section_says_where_a_runs_wall_time_goes():
    """Medians over the runs: 10 s of wall time with 2 s start and 1 s stop and 1000
    rounds over 500 instants is 7 ms per round and 2 rounds per instant."""
    from cambada_motion.tools.experiment.tables import speed_section
    recs = [{'run': f'r{k}', 'sim_speed': 1.0, 'sim_seconds': 5.0, 'sim_instants': 500,
             'sim_rounds': 1000, 'wall_s': 10.0, 'wall_startup_s': 2.0, 'wall_stop_s': 1.0}
            for k in range(3)]
    text = '\n'.join(speed_section(recs))
    assert ('a run 10.0 s of wall time, of which 2.0 s its start (processes, discovery, the '
            "optimiser's warm-up) and 1.0 s its stop; 2.0 rounds per instant, 7.0 ms of wall "
            'time per round.') in text, text
    assert speed_section([{'run': 'wall', 'sim_speed': None}]) == []
