"""The experiment report's moves figures, on records with hand-computed answers
(cambada_motion/sim/report.py)."""
from cambada_motion.sim.report import moves_repeats_table, moves_summary


def _run(strategy, t, line=2.0, rest=2.1):
    return {'experiment': 'moves', 'variant': '2 m, 0 deg', 'strategy': strategy,
            'time_to_goal_s': t, 'line_optimum_s': line, 'rest_optimum_s': rest,
            'max_line_deviation_m': 0.002, 'overshoot_m': 0.001}


RECORDS = [_run('time_optimal', t) for t in (2.10, 2.15, 2.20)] + \
    [_run('pid', t) for t in (2.30, 2.40, 2.50)]


def test_the_repeats_table_gives_time_against_the_line_and_the_rest_optimum():
    """time_optimal: 2.15 s median, 2.20 worst; / 2.0 = 1.075, 1.100 (only 2.10 s, 1.050,
    within 1.05); / 2.1 = 1.024, 1.048 (all three within 1.05); floor 2.1 / 2.0 = 1.050."""
    rows = moves_repeats_table(RECORDS)
    assert rows[0].count('|') == rows[1].count('|')
    to = next(r for r in rows if '| time_optimal |' in r)
    assert ('| 2 m, 0 deg | time_optimal | 3 | 2.15 / 2.20 | 1.075 / 1.100 | 1.050 | 1 | '
            '1.024 / 1.048 | 3 | 0.2 | 0.10 | yes |') == to, to
    pid = next(r for r in rows if '| pid |' in r)
    assert '| 1.143 / 1.190 | 0 |' in pid and pid.endswith('|  |'), pid


def test_the_summary_counts_the_runs_against_the_rest_optimum():
    line = moves_summary(RECORDS)[0]
    assert line.startswith('time_optimal: 1/3 runs within 1.05× the line optimum '
                           '(1.05–1.10× it)'), line
    assert line.endswith('against the rest optimum (the least a robot that stops on the '
                         'goal needs): 3/3 within 1.05× (1.000–1.048× it)'), line


def test_a_run_saves_its_settings_and_report_only_reads_them_back(tmp_path):
    """experiment --report-only regenerates a section with the run's own settings (a
    repeats run's table is the repeats table), not with today's command line."""
    from cambada_motion.sim.experiment import parse_settings, save_settings, saved_settings
    assert saved_settings(str(tmp_path)) is None        # a run from before: none saved
    cfg, _ = parse_settings(['moves_repeats=10', 'moves_strategies=pid,time_optimal'], None)
    cfg['params_file'] = ''
    save_settings(str(tmp_path), cfg)
    back = saved_settings(str(tmp_path))
    assert back == cfg and back['moves_repeats'] == 10
