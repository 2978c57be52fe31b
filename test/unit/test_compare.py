"""experiment --compare: the same runs on the two clocks, against the bounds."""
import json

from cambada_motion.tools.experiment.compare import differences, table, within


def _rec(run, t, dev, pred, experiment='moves'):
    return {'run': run, 'experiment': experiment, 'time_to_goal_s': t, 'bag': f'bags/{run}',
            'max_line_deviation_m': dev, 'prediction_error_m': pred}


def test_the_bounds_are_two_percent_three_millimetres_and_a_tenth_of_one():
    assert within(differences(_rec('a', 2.03, 0.040, 0.00010), _rec('a', 2.0, 0.038, 0.00005)))
    assert not within(differences(_rec('a', 2.05, 0.04, 0.0), _rec('a', 2.0, 0.04, 0.0)))
    assert not within(differences(_rec('a', 2.0, 0.044, 0.0), _rec('a', 2.0, 0.040, 0.0)))
    assert not within(differences(_rec('a', 2.0, 0.0, 0.0002), _rec('a', 2.0, 0.0, 0.0)))
    assert not within(differences(_rec('a', None, 0.0, 0.0), _rec('a', 2.0, 0.0, 0.0)))
    assert within(differences(_rec('a', None, 0.5, 0.0), _rec('a', None, 0.5, 0.0)))


def test_the_table_counts_the_runs_in_both_folders(tmp_path, monkeypatch):
    import cambada_motion.tools.experiment.compare as compare
    monkeypatch.setattr(compare, 'time_to_within',       # from the bags: 1.50 s and 1.51 s
                        lambda bag, d: 1.50 if '/sim/' in bag else 1.51)
    for name, recs in (('sim', [_rec('fig8_pid', 2.54, 0.039, 0.00005, 'fig8'),
                                _rec('only_sim', 1.0, 0.0, 0.0)]),
                       ('wall', [_rec('fig8_pid', 2.62, 0.041, 0.00002, 'fig8')])):
        (tmp_path / name).mkdir()
        (tmp_path / name / 'metrics.json').write_text(json.dumps(recs))
    text = table(str(tmp_path / 'sim'), str(tmp_path / 'wall'))
    assert text.startswith('0 of 1 runs within every bound')
    assert '1 of 1 within 2 % in the time to come within 5 cm' in text
    assert '| fig8_pid | 2.54 / 2.62 | -3.1 % | 1.50 / 1.51 | -0.7 % |' in text
    assert 'only_sim' not in text


def test_the_spread_of_two_wall_runs_and_the_simulated_run_within_it(tmp_path):
    from cambada_motion.tools.experiment.compare import spread
    runs = {'sim': [_rec('a', 2.10, 0.040, 0.0001), _rec('b', 3.0, 0.010, 0.0)],
            'w1': [_rec('a', 2.00, 0.030, 0.0), _rec('b', 3.0, 0.010, 0.0)],
            'w2': [_rec('a', 2.06, 0.036, 0.0), _rec('b', 3.0, 0.011, 0.0)]}
    for name, recs in runs.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / 'metrics.json').write_text(json.dumps(recs))
    text = spread(str(tmp_path / 'sim'), [str(tmp_path / 'w1'), str(tmp_path / 'w2')])
    # a: the walls differ by 3 % (outside); b: they agree
    assert '1 of 2 runs within every bound of the first' in text
    # a: 2.10 <= 2.06 * 1.02, 4.0 cm <= 3.6 + 0.3 cm? no (4.0 > 3.9); b: inside
    assert 'time to goal 2, line deviation 1, prediction error 2 of 2' in text
    assert '1 of 2 in every figure' in text
