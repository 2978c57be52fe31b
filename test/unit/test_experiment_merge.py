"""experiment --merge: the runs of a batch split over several runs of the command."""
import json
import os

import pytest

from cambada_motion.tools.experiment.merge import merge
from cambada_motion.tools.experiment.spec import DEFAULTS


def _folder(root, name, runs, **settings):
    """A finished --out folder: settings.json, metrics.json and a bag and logs per run."""
    d = root / name
    cfg = dict(DEFAULTS, clock='sim', params_file='', **settings)
    os.makedirs(d / 'bags')
    (d / 'settings.json').write_text(json.dumps(cfg))
    records = []
    for run, seed, line in runs:
        os.makedirs(d / 'bags' / run)
        (d / 'bags' / run / f'{run}.mcap').write_text(run)
        os.makedirs(d / 'logs' / run)
        records.append({'experiment': 'robustness', 'strategy': 'pid', 'run': run,
                        'seed': seed, 'bag': f'bags/{run}', 'max_line_deviation_m': line,
                        'wall_s': 10.0 + seed})
    (d / 'metrics.json').write_text(json.dumps(records))
    return str(d)


def test_a_batch_split_by_seed_merges_into_the_names_and_settings_of_one_run(tmp_path):
    first = _folder(tmp_path, 'a', [('robustness_noise_1m_90deg_pid', 0, 0.01)],
                    robustness_repeats=1)
    rest = _folder(tmp_path, 'b', [('robustness_noise_1m_90deg_pid_r1', 1, 0.02),
                                   ('robustness_noise_1m_90deg_pid_r2', 2, 0.03)],
                   robustness_repeats=2, robustness_first_seed=1)
    records, cfg = merge(str(tmp_path / 'out'), [first, rest])
    names = [r['run'] for r in records]
    assert names == [f'robustness_noise_1m_90deg_pid_r{k}' for k in range(3)]
    assert cfg['robustness_repeats'] == 3 and cfg['robustness_first_seed'] == 0
    # the bag of the seed run alone is under its new name, its file unchanged
    assert (tmp_path / 'out' / 'bags' / names[0] / 'robustness_noise_1m_90deg_pid.mcap').exists()
    assert (tmp_path / 'out' / 'logs' / names[0]).is_dir()
    assert json.loads((tmp_path / 'out' / 'settings.json').read_text())['merged_from']


def test_a_run_held_twice_must_give_the_same_figures(tmp_path, capsys):
    a = _folder(tmp_path, 'a', [('robustness_noise_1m_90deg_pid_r1', 1, 0.02)],
                robustness_first_seed=1, robustness_repeats=1)
    same = _folder(tmp_path, 'b', [('robustness_noise_1m_90deg_pid_r1', 1, 0.02)],
                   robustness_first_seed=1, robustness_repeats=1)
    records, _ = merge(str(tmp_path / 'out'), [a, same])     # wall time may differ
    assert len(records) == 1
    assert '1 runs held by two folders gave the same figures' in capsys.readouterr().out
    other = _folder(tmp_path, 'c', [('robustness_noise_1m_90deg_pid_r1', 1, 0.025)],
                    robustness_first_seed=1, robustness_repeats=1)
    with pytest.raises(SystemExit, match='max_line_deviation_m'):
        merge(str(tmp_path / 'out2'), [a, other])


def test_folders_of_other_settings_or_the_wall_clock_do_not_merge(tmp_path):
    a = _folder(tmp_path, 'a', [('robustness_noise_1m_90deg_pid', 0, 0.01)])
    lag = _folder(tmp_path, 'b', [('robustness_noise_1m_90deg_pid_r1', 1, 0.01)],
                  robustness_first_seed=1, a_max=4.0)
    with pytest.raises(SystemExit, match='a_max'):
        merge(str(tmp_path / 'out'), [a, lag])
    wall = _folder(tmp_path, 'c', [('robustness_noise_1m_90deg_pid', 0, 0.01)])
    cfg = json.loads((tmp_path / 'c' / 'settings.json').read_text())
    (tmp_path / 'c' / 'settings.json').write_text(json.dumps(dict(cfg, clock='wall')))
    with pytest.raises(SystemExit, match='wall'):
        merge(str(tmp_path / 'out3'), [wall])
