"""The experiment runner end to end on two short experiments, through the real graph."""
import json
import math
import os
import subprocess

import pytest
import yaml
from rosbags.rosbag2 import Reader

from cambada_motion.analysis.bagio import read_run
from cambada_motion.analysis.metrics import run_metrics
from cambada_motion.tools.experiment.run import WALL_KEYS
from cambada_motion.tools.experiment.spec import build_runs, limits_of, parse_settings
from cambada_motion.tools.harness.launcher import executable
from conftest import EXPERIMENT_DOMAIN

KEYS = ('experiment', 'strategy', 'seed', 'a_max', 'delay_s', 'time_to_goal_s',
        'max_line_deviation_m', 'rms_line_deviation_m', 'overshoot_m', 'final_error_m',
        'final_error_rad', 'optimum_s', 'line_optimum_s', 'prediction_error_m')


def test_run_plan_and_settings():
    cfg, nodes = parse_settings(['delay=0.2', 'runs=3', 'hwcomm.cycle_period=0.02'])
    assert cfg['delay'] == 0.2 and nodes == {'hwcomm': {'cycle_period': 0.02}}
    runs = build_runs(cfg)
    assert {r.experiment for r in runs} == {'fig3', 'fig6', 'fig8', 'timing', 'fig9', 'ablation',
                                            'moves', 'identification'}
    moves = [r for r in runs if r.experiment == 'moves']
    assert len(moves) == 24 and {r.strategy for r in moves} == {'rotate_first', 'pid',
                                                                 'time_optimal'}
    assert all(r.overrides['hwcomm']['limiter_frame'] == 'world' for r in moves)
    side = [r for r in moves if r.variant == '3 m, 0 deg, from 90 deg']   # m:deg:heading
    assert len(side) == 3 and all(r.goal[2] == pytest.approx(math.pi / 2) and
                                  r.overrides['fake_odometry']['initial_yaw'] ==
                                  pytest.approx(math.pi / 2) for r in side)
    with pytest.raises(SystemExit):
        build_runs(parse_settings(['moves=1:2:3:4'])[0], ['moves'])
    ident = [r for r in runs if r.experiment == 'identification']
    assert {r.delay for r in ident} == {0.2}         # --set delay=… is the identified delay
    assert sorted(r.actuation for r in ident) == [0.045, pytest.approx(0.16)]
    table = build_runs(parse_settings([])[0], ['identification'])
    assert sorted({r.delay for r in table}) == [0.08, 0.12, 0.165, 0.2, 0.25]
    timing = [r for r in runs if r.experiment == 'timing']
    assert sorted({r.strategy for r in timing}) == ['pid', 'rotate_first']
    assert len(timing) == 6 and len({(r.strategy, r.seed) for r in timing}) == 6
    fig6 = [r.a_max for r in runs if r.experiment == 'fig6']
    assert fig6 == [3.0, 5.0, 7.0, 10.0]
    for r in runs:   # the delay is split between the plant's actuation and sensing
        f = r.overrides['fake_odometry']
        assert f['actuation_delay'] + f['sensing_delay'] == pytest.approx(0.2)
    abl = {r.variant: r.overrides for r in runs if r.experiment == 'ablation'}
    assert abl['no_prediction']['agent']['use_predictor'] is False
    assert abl['no_direction_priority']['hwcomm']['limiter'] == 'classic'
    assert abl['no_chord_arc']['hwcomm']['chord_arc'] is False
    assert abl['no_saturation_scaling']['hwcomm']['saturation_scaling'] is False
    assert abl['no_chord_arc_hwcomm_25hz']['hwcomm']['cycle_period'] == 0.04
    assert abl['full']['hwcomm']['cycle_period'] == 0.01
    assert abl['full']['hwcomm']['max_wheel_speed'] == pytest.approx(cfg['v_max'] / 0.05)
    with pytest.raises(SystemExit):
        parse_settings(['nonsense=1'])


def run_experiment(out, domain, *args, timeout=180) -> list:
    """The installed runner with ``args`` into ``out``; its metrics.json records."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    proc = subprocess.run([executable('experiment'), '--out', str(out), *args],
                          capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    records = json.loads((out / 'metrics.json').read_text())
    n = len(records)
    assert f'[{n}/{n}]' in proc.stdout                   # progress is shown, every run ran
    return records


#: Fig. 3, Fig. 8 and a standard move with time_optimal on the simulated clock.
SIM_ARGS = ('--clock', 'sim', '--only', 'fig3', '--only', 'fig8', '--only', 'moves',
            '--set', 'moves=2:90', '--set', 'moves_strategies=time_optimal',
            '--set', 'timeout=6', '--set', 'hold=0.3')


@pytest.fixture(scope='module')
def sim_twice(tmp_path_factory):
    """SIM_ARGS run twice: [(out, records), (out, records)]."""
    got = []
    for k in range(2):
        out = tmp_path_factory.mktemp('sim') / 'results'
        got.append((out, run_experiment(out, EXPERIMENT_DOMAIN + 6 + 3 * k, *SIM_ARGS)))
    return got


def test_runner_end_to_end(sim_twice):
    out, records = sim_twice[0]
    assert [r['experiment'] for r in records] == ['fig3', 'fig8', 'moves']
    records = records[:2]
    for r in records:
        assert all(k in r for k in KEYS)
        assert r['exit_codes'] == {'agent': 0, 'hwcomm': 0, 'fake_odometry': 0}
    fig3, fig8 = records
    # the developed solution stays within a few cm of the line; without prediction it does not
    assert fig8['max_line_deviation_m'] < 0.08
    assert fig3['max_line_deviation_m'] > 0.2
    assert fig8['time_to_goal_s'] is not None and fig8['time_to_goal_s'] < 4.0
    assert fig8['time_to_goal_s'] > fig8['optimum_s']
    for r in records:                  # no run ever beats the true optimum of its move
        assert r['time_to_goal_s'] is None or r['time_to_goal_s'] >= r['optimum_s'], r
    assert fig8['prediction_error_m'] < 0.02 < fig3['prediction_error_m']
    # the report and its figures
    report = (out / 'report.md').read_text()
    for png in ('fig3.png', 'fig8.png', 'velocity.png', 'deviation.png'):
        assert f']({png})' in report and (out / png).stat().st_size > 10_000
    # the bags: rosbag2 MCAP, metadata version 9, offered QoS and type hashes; read back
    for r in records:
        bag = out / r['bag']
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
        topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
        for name in ('/goal_pose', '/cmd_vel', '/cmd_vel_executed', '/wheel_setpoints', '/odom',
                     '/ground_truth', '/predicted_pose'):
            tm = topics[name]['topic_metadata']
            assert topics[name]['message_count'] > 0, name
            assert tm['type_description_hash'].startswith('RIHS01_')
            assert tm['offered_qos_profiles'][0]['reliability'] == 'reliable'
        assert meta['ros_distro'] == 'jazzy'
        assert all(t['message_count'] > 0 or t['topic_metadata']['offered_qos_profiles']
                   for t in meta['topics_with_message_count'])    # no invented QoS
        with Reader(bag) as reader:
            assert reader.message_count == meta['message_count']
        assert_independent_mcap_reader_decodes(bag, meta)
        again = run_metrics(read_run(str(bag)), limits_of(parse_settings([])[0], r['a_max']))
        assert again['max_line_deviation_m'] == pytest.approx(r['max_line_deviation_m'])
    # the command-line analysis of a bag gives the same numbers
    cli = subprocess.run([executable('analyze'), str(out / fig8['bag']), '--json'],
                         capture_output=True, text=True, timeout=60)
    assert cli.returncode == 0, cli.stderr
    m = json.loads(cli.stdout)
    assert m['time_to_goal_s'] == pytest.approx(fig8['time_to_goal_s'])
    assert m['pose_source'] == 'ground_truth'
    text = subprocess.run([executable('analyze'), str(out / fig8['bag'])], capture_output=True,
                          text=True, timeout=60).stdout       # the readable summary
    assert 'time_to_goal_s' in text and not text.lstrip().startswith('{')


def assert_independent_mcap_reader_decodes(bag, meta):
    """The bag through ``mcap`` + ``mcap-ros2-support`` alone (no metadata.yaml, no ROS, no
    rosbags): every message decodes; each channel carries rosbag2's metadata."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    (path,) = bag.glob('*.mcap')
    counts = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        channels = reader.get_summary().channels.values()
        for ch in channels:
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_'), ch.topic
            qos = yaml.safe_load(ch.metadata['offered_qos_profiles'])
            assert qos and qos[0]['reliability'] in ('reliable', 'best_effort'), ch.topic
        for _, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert decoded is not None
        distro = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert distro and 'ros_distro: jazzy' in distro[0].metadata['serialized_metadata']
    want = {t['topic_metadata']['name']: t['message_count']
            for t in meta['topics_with_message_count'] if t['message_count']}
    assert counts == want


def test_identification_through_the_nodes(tmp_path):
    """A short recording of the real hwcomm and fake_odometry (on the simulated clock),
    measured by the estimator, in the runner and with the installed estimate_delay on its
    bag."""
    out = tmp_path / 'ident'
    (rec,) = run_experiment(out, EXPERIMENT_DOMAIN + 10, '--clock', 'sim', '--only', 'identification',
                            '--set', 'delay=0.1', '--set', 'actuation_delay=0.06',
                            '--set', 'ident_duration=4')
    assert rec['delay_s'] == 0.1 and rec['actuation_delay_s'] == 0.06
    assert rec['exit_codes'] == {'hwcomm': 0, 'fake_odometry': 0}
    assert abs(rec['estimate_error_s']) < 0.005, rec
    assert '## Delay identification' in (out / 'report.md').read_text()
    cli = subprocess.run([executable('estimate_delay'), str(out / rec['bag']), '--json'],
                         capture_output=True, text=True, timeout=60)
    assert cli.returncode == 0, cli.stderr
    est = json.loads(cli.stdout)
    assert est['delay_s'] == pytest.approx(rec['estimate_delay_s'], abs=2e-4)
    assert est['stamp_lag_s'] == pytest.approx(0.04, abs=0.005)     # the sensing part


def _bag_messages(bag) -> dict:
    """Every message of a bag per topic: (log time, its bytes as rosbags writes the message
    again), in the bag's order. Written again: Fast DDS leaves the CDR alignment padding
    uninitialised, so two equal messages can differ in those bytes."""
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    out: dict = {}
    with Reader(bag) as reader:
        for conn, t, raw in reader.messages():
            again = ts.serialize_cdr(ts.deserialize_cdr(raw, conn.msgtype), conn.msgtype)
            out.setdefault(conn.topic, []).append((t, bytes(again)))
    return out


def test_the_simulated_clock_repeats_a_run_exactly(sim_twice):
    """--clock sim twice: every metric and every recorded message equal (Fig. 3, Fig. 8 and
    a standard move with time_optimal, its optimiser's answers included); and on the
    simulated clock the move is judged without wall-clock margins."""
    (out_a, first), (out_b, second) = sim_twice
    for a, b in zip(first, second):
        assert a['clock'] == 'sim' and a['sim_speed'] > 0.2, a
        # how the processes ended is the host's too: now and then a node's teardown
        # hangs in the middleware after the run (docs/limits.md)
        host = WALL_KEYS + ('exit_codes',)
        assert {k: v for k, v in a.items() if k not in host} == \
            {k: v for k, v in b.items() if k not in host}
        msgs_a, msgs_b = _bag_messages(out_a / a['bag']), _bag_messages(out_b / b['bag'])
        assert msgs_a.keys() == msgs_b.keys() and '/ground_truth' in msgs_a
        for topic in msgs_a:
            assert msgs_a[topic] == msgs_b[topic], topic
    fig8, move = first[1:]
    assert fig8['max_line_deviation_m'] < 0.05 and fig8['final_error_m'] < 0.01, fig8
    assert fig8['prediction_error_m'] < 0.001, fig8      # exact stamps, no noise
    assert '/motion_plan' in _bag_messages(out_a / move['bag'])
    # at the physical limit, to the ground truth's 10 ms: never below the optimum at rest
    assert move['rest_optimum_s'] - 0.01 <= move['time_to_goal_s'] <= \
        1.05 * move['rest_optimum_s'], move
    assert move['max_line_deviation_m'] <= 0.005 and move['overshoot_m'] < 0.002, move


def test_the_robustness_runs_and_the_condition_keys():
    """Each condition changes fake_odometry only (unknown to the agent), except where the
    agent is told (stamps on receipt; the declared lag); the slip is a fraction of a_max;
    the conditions with an unknown lag drive a warm-up first;
    a condition key given with --set reaches fake_odometry in every run."""
    from cambada_motion.tools.experiment.spec import EXPERIMENTS, ROBUSTNESS, TRACTION_FRACTION
    cfg, nodes = parse_settings(['robustness_repeats=2', 'moves=1:90,3:0:90'])
    runs = build_runs(cfg, ['robustness'])
    assert len(runs) == len(ROBUSTNESS) * 2 * 2 * 2      # moves, strategies, seeds
    assert {r.experiment for r in runs} == {'robustness'}
    assert len({r.label for r in runs}) == len(runs)
    by = {}
    for r in runs:
        by.setdefault(r.variant.split(':')[0], []).append(r)
    slip = by['slip'][0].overrides
    assert slip['fake_odometry']['traction_limit'] == pytest.approx(TRACTION_FRACTION * 3.0)
    lag = by['lag_80ms'][0].overrides
    assert lag['fake_odometry']['motor_time_constant'] == 0.08
    assert lag['hwcomm']['motor_time_constant'] == 0.0         # unknown to the robot's nodes
    assert by['lag_80ms_known'][0].overrides['hwcomm']['motor_time_constant'] == 0.08
    assert by['receive_stamps'][0].overrides['agent']['use_odom_stamps'] is False
    # an unknown lag and the floor's traction are learned while driving: those moves
    # follow the warm-up, no other
    assert {r.variant.split(':')[0] for r in runs if r.warmup} == {'lag_30ms', 'lag_80ms',
                                                                  'slip', 'all'}
    assert {r.warmup for r in runs if r.warmup} == {cfg['robustness_warmup']}
    seeds = {r.overrides['fake_odometry']['noise_seed'] for r in by['noise']}
    assert seeds == {0, 1}
    # a batch split over several runs of the command: seeds 3.. named as in one run
    later = build_runs(parse_settings(['robustness_repeats=1', 'robustness_first_seed=3',
                                       'robustness_conditions=noise', 'moves=1:90'])[0],
                       ['robustness'])
    assert {r.overrides['fake_odometry']['noise_seed'] for r in later} == {3}
    assert all(r.label.endswith('_r3') for r in later)
    assert 'robustness' not in EXPERIMENTS                  # the default runs none of it
    _, nodes = parse_settings(['motor_time_constant=0.05', 'stamp_mode=receive'])
    assert nodes == {'fake_odometry': {'motor_time_constant': 0.05, 'stamp_mode': 'receive'}}
    with pytest.raises(SystemExit):
        build_runs(parse_settings(['robustness_conditions=ice'])[0], ['robustness'])
