"""The results folder's report.md (plots embedded) from the runs' metrics and bags."""
from __future__ import annotations

import collections
import datetime
import os

from ...analysis import plots
from ...analysis.bagio import read_run
from .tables import (HEADER, _row, ablation_table, identification_table, moves_repeats_table,
                     moves_summary, moves_table, robustness_misses, robustness_table,
                     speed_section, timing_table)

OPTIMUM_TEXT = (
    'The optimum of a move (`optimum_s`) is its true minimum time under the constraints the '
    'nodes and the simulated robot enforce — every wheel within C with the real wheel '
    'geometry, the limiter\'s acceleration disc in its frame, the angular speed and '
    'acceleration limits, the actuation delay, arrival within 2 cm / 2° at a speed from '
    'which the robot can stop there — solved by direct optimal control (CasADi + IPOPT, '
    '`cambada_motion/analysis/optimum.py`), less one hwcomm cycle for the limiter\'s '
    'velocity steps; `line_optimum_s` also keeps the path within 2 cm of the straight line. '
    'No run can beat `optimum_s`. Both let the robot arrive still moving (it would stop up to '
    '2 cm and 2° past the goal); `rest_optimum_s` is the same line-held minimum for a robot '
    'that stops *on* the goal (from the time that motion is within the tolerance for good): '
    'the floor of a strategy that ends where it was sent, whose ratio to `line_optimum_s` '
    'the tables give as *floor*.')

METRICS_TEXT = (
    '*time to goal*: from the goal message (after a first goal at the start pose, which '
    'opens the DDS connection) until the true pose is within 2 cm and 2° and stays '
    'there to the end of the run (heading ignored in Fig. 9); *line deviation*: distance of the '
    'true position from the straight start–goal line until arrival (max, RMS over time); '
    '*overshoot*: how far the robot went past the goal along the start–goal direction; *final '
    'error*: at the end of the run; *prediction error*: the agent\'s predicted pose against the '
    'true pose at the instant the command took effect (the prediction\'s stamp), mean over the '
    'move. All from the bags, read back with rosbags.')


def _clock_text(cfg: dict) -> str:
    return ('the simulated clock in lockstep: the same numbers on every run'
            if cfg.get('clock') == 'sim' else 'the wall clock')


def write_report(out: str, records: list[dict], cfg: dict, wall_s: float | None, argv,
                 optimum_profile=None) -> str:
    """report.md of ``records`` in ``out``; ``optimum_profile(record)``: the time optimum
    of a move (``analysis.optimum.Optimum``), drawn dashed in the moves' profiles."""
    by = {}
    for r in records:
        by.setdefault(r['experiment'], []).append(r)
    ident = by.pop('identification', [])
    records = [r for r in records if r['experiment'] != 'identification']
    data = {r['run']: read_run(os.path.join(out, r['bag'])) for r in records}

    def items(exp, label=lambda r: r['variant']):
        return [(data[r['run']], r, label(r)) for r in by.get(exp, [])]

    md = ['# cambada_motion: the paper\'s experiments through the node graph', '',
          f"Generated {datetime.datetime.now().isoformat(timespec='seconds')} by "
          f"`experiment {' '.join(argv)}`: {len(records)} runs"
          + (f", {wall_s:.0f} s wall time. " if wall_s is not None else " (report regenerated). ")
          + 'Each run started agent, hwcomm and fake_odometry as separate processes on real '
          f"topics ({_clock_text(cfg)}), recorded a rosbag2 (MCAP) under `bags/`, and was "
          'measured from that bag. Per-run numbers are in `metrics.json`.', '',
          'Settings: ' + ', '.join(f'`{k}={v}`' for k, v in cfg.items()) + '.', '']

    summary = []
    f3, f8 = by.get('fig3', []), by.get('fig8', [])
    if f3 and f8:
        summary.append(f"Without prediction (Fig. 3) the path leaves the straight line by up to "
                       f"{f3[0]['max_line_deviation_m'] * 100:.1f} cm; with prediction, the "
                       f"direction-priority limiter and chord-arc compensation (Fig. 8) by "
                       f"{f8[0]['max_line_deviation_m'] * 100:.1f} cm.")
    tt = timing_table(records)
    if len(tt) > 3:
        summary.append('Timing (§5): ' + '; '.join(
            f"{line.split('|')[1].strip()} {line.split('|')[4].strip()} s"
            for line in tt[2:]) + '.')
    if by.get('moves'):
        summary += ['Moves: ' + line for line in moves_summary(records)]
    for strategy in dict.fromkeys(r['strategy'] for r in by.get('robustness', [])):
        rs = [r for r in by['robustness'] if r['strategy'] == strategy]
        summary.append(f'Robustness: {strategy}, {sum(1 for r in rs if not robustness_misses(r))}'
                       f'/{len(rs)} runs met every goal of their condition.')
    if ident:
        worst = max(abs(r['estimate_error_s']) for r in ident)
        summary.append(f'Delay identification: {len(ident)} recordings of known delays, '
                       f'largest estimation error {worst * 1e3:.1f} ms.')
    unclean = [r for r in records if any(r.get('exit_codes', {}).values())]
    if unclean:
        codes = collections.Counter(f'{n} {c}' for r in unclean
                                    for n, c in r['exit_codes'].items() if c)
        summary.append(f'Processes: in {len(unclean)} of {len(records)} runs a node did not '
                       'exit with status 0 after the run (' +
                       ', '.join(f'{k}: {v}' for k, v in sorted(codes.items())) +
                       '; docs/limits.md).')
    if summary:
        md += ['## Summary', ''] + [f'- {s}' for s in summary] + ['']

    if 'fig3' in by:
        plots.paths_figure(os.path.join(out, 'fig3.png'), [(
            'Fig. 3: no prediction, classic limiter, rotating clockwise', items('fig3'))])
        md += ['## Fig. 3 — moving while rotating, without prediction', '',
               '![Fig. 3](fig3.png)', '',
               'The paper: the path bends off the straight line (to the right when rotating '
               'clockwise): the command of the first cycle only shows after the delay, and the '
               'cycles in between compute the same command from a pose that has not moved. Here '
               'the same gains as with prediction are used, so without it the heading loop also '
               'oscillates (see the angular speed below): the path swings rather than bending '
               'once, and a run that "did not settle" was still oscillating at the timeout.', '',
               HEADER] + [_row(r) for r in by['fig3']] + ['']
    if 'fig6' in by:
        plots.paths_figure(os.path.join(out, 'fig6.png'), [
            (f"a_max = {r['a_max']:g} m/s² (classic limiter, prediction on)",
             [(data[r['run']], r, 'path')]) for r in by['fig6']], predicted=True, cols=2)
        md += ['## Fig. 6 — prediction with the classic limiter at higher a_max', '',
               '![Fig. 6](fig6.png)', '',
               f"Dashed: the true path; solid: the agent's predicted path (the paper's "
               f"\"simulated robot path\"). The simulated floor transmits at most "
               f"{cfg.get('fig6_traction_limit', cfg.get('traction_limit')):g} m/s²; beyond it "
               "the wheels slip, which the predictor "
               'does not model. The paper: raising a_max reduces the classic limiter\'s bend but '
               'the slip makes the prediction, and so the path, inaccurate.', '',
               HEADER] + [_row(r) for r in by['fig6']] + ['']
    if 'fig8' in by:
        plots.paths_figure(os.path.join(out, 'fig8.png'), [(
            'Fig. 8: prediction + direction-priority limiter + chord-arc, counter-clockwise',
            items('fig8'))], predicted=True)
        md += ['## Fig. 8 — the developed solution', '', '![Fig. 8](fig8.png)', '',
               'The paper: a straight path while rotating.', '',
               HEADER] + [_row(r) for r in by['fig8']] + ['']
    vel = items('fig3', lambda r: 'fig3 (no prediction)') + \
        items('fig8', lambda r: 'fig8 (developed)')
    if vel:
        plots.velocity_figure(os.path.join(out, 'velocity.png'), vel, cfg['v_max'],
                              lambda r: r['a_max'], cfg['max_angular_speed'])
        md += ['### Velocity profiles against the limits', '', '![velocity](velocity.png)', '',
               'Executed commands (cmd_vel_executed). a_max (dotted) bounds the change of the '
               'base_link velocity per cycle, as the paper\'s limiter does; the acceleration over '
               'the floor adds ω × v to it, so it exceeds a_max while the robot rotates with a '
               'velocity that turns with its body, and stays within it while the velocity keeps '
               'its direction in the world.', '']
    if 'timing' in by:
        times = {s: [r['time_to_goal_s'] for r in by['timing']
                     if r['strategy'] == s and r['time_to_goal_s'] is not None]
                 for s in ('rotate_first', 'pid')}
        plots.timing_figure(os.path.join(out, 'timing.png'), times, by['timing'][0]['optimum_s'])
        plots.paths_figure(os.path.join(out, 'timing_paths.png'), [
            (s, [(data[r['run']], r, f"seed {r['seed']}") for r in by['timing']
                 if r['strategy'] == s][:3]) for s in ('rotate_first', 'pid')], cols=2)
        md += ['## §5 timing — rotate first, then move, against the developed solution', '',
               f"{int(cfg['runs'])} runs each between the same two points, odom noise "
               f"σ = {cfg['noise_xy'] * 1000:g} mm / {cfg['noise_yaw']:g} rad with a different "
               'seed per run.', ''] + tt + ['', '![timing](timing.png)', '',
                                            '![timing paths](timing_paths.png)', '']
    if 'fig9' in by:
        plots.paths_figure(os.path.join(out, 'fig9.png'), [(
            f"Fig. 9: constant ω = {cfg['fig9_omega']:g} rad/s while moving", items('fig9'))])
        r = by['fig9'][0]
        md += ['## Fig. 9 — constant angular velocity while moving', '', '![Fig. 9](fig9.png)',
               '', f"Deviation up to {r['max_line_deviation_m'] * 100:.1f} cm, overshoot "
               f"{r['overshoot_m'] * 100:.1f} cm. The paper: acceptable, though not straight "
               'and with an overshoot.', '', HEADER, _row(r), '']
    if 'ablation' in by:
        plots.paths_figure(os.path.join(out, 'ablation.png'), [(
            'Ablation: each part switched off in turn', items('ablation'))])
        md += ['## Ablation', '',
               'The developed solution (`full`: prediction, direction-priority limiter, '
               'chord-arc compensation, saturation scaling) with one part switched off per run; '
               '`plus_world_frame_limiter` is our improvement (the limiter bounds the '
               'acceleration over the floor, not the change of the base_link velocity). The '
               'chord-arc angle ω·Δt/2 grows with the cycle, so the `_hwcomm_25hz` rows repeat '
               'that comparison at the paper\'s 25 Hz cycle; saturation scaling only acts in '
               'the cycles where a wheel reaches C (last column).', ''] + \
            ablation_table(records) + ['', '![ablation](ablation.png)', '']
    if 'moves' in by:
        by = dict(by, moves=[r for r in by['moves'] if r.get('seed', 0) == 0])  # figures: one each
        plots.paths_figure(os.path.join(out, 'moves.png'), [
            (f"{v}", [(data[r['run']], r, r['strategy']) for r in by['moves']
                      if r['variant'] == v]) for v in dict.fromkeys(r['variant']
                                                                   for r in by['moves'])],
            cols=2)
        repeats = int(cfg.get('moves_repeats', 1))
        md += ['## Moves — the time-optimal strategy against PID and rotate-first', '',
               f"Standard moves (distance and turn) with each strategy, limiter frame "
               f"`{cfg.get('moves_limiter_frame') or cfg.get('limiter_frame') or 'world'}`"
               + (f', each {repeats} times' if repeats > 1 else '') + '. `time_optimal` '
               'sends a time-stamped plan at the limits, kept while the robot follows it and '
               'refined by an optimiser in that limiter frame, which hwcomm '
               'evaluates at its own cycle (`cambada_motion/core/motion_plan.py`, '
               '`optimal_plan.py`). The reference is `rest_optimum_s`, the least time of a '
               'robot that stops on the goal; `line_optimum_s` (arriving still moving) is the '
               'lower bound. Goal: within 1.05 of the rest optimum, fastest of the '
               'strategies, within 1 cm of the line, overshoot under 5 mm.', ''] + \
            [f'- {line}' for line in moves_summary(records)] + [''] + \
            (moves_repeats_table(records) if repeats > 1 else moves_table(records)) + \
            ['', '![moves](moves.png)', '']
        variants = list(dict.fromkeys(r['variant'] for r in by['moves']))
        first = {v: next(r for r in by['moves'] if r['variant'] == v) for v in variants}
        plots.profiles_figure(os.path.join(out, 'moves_profiles.png'), [
            (v, [(data[r['run']], r, r['strategy']) for r in by['moves'] if r['variant'] == v],
             optimum_profile(first[v]) if optimum_profile else None) for v in variants])
        md += ['Speed and heading against time, each strategy, with the free optimum of the '
               'move dashed:', '', '![moves profiles](moves_profiles.png)', '']
    if 'robustness' in by:
        misses = [(r['run'], robustness_misses(r)) for r in by['robustness']]
        misses = [(run, m) for run, m in misses if m]
        md += ['## Robustness — the standard moves under the conditions of a real robot', '',
               'Each standard move with each strategy and several noise seeds under one '
               'condition of the simulated robot\'s world at a time, unknown to the agent '
               '(`cambada_motion.tools.experiment.spec.ROBUSTNESS`; fake_odometry\'s parameters). '
               '*reference*: the rest optimum of the move, or on the slippery floor the rest '
               'optimum of a robot whose a_max is the floor\'s traction (the bound of that '
               'condition), whichever is larger. The goals (`tables.ROBUSTNESS_GOALS`): '
               '`time_optimal` within 1.10× the reference (median 1.05×), 2 cm of the line, '
               '1 cm of overshoot, final error 1 cm and 1°; `pid` within 3 cm of the line, '
               '1 cm of overshoot and 1 cm of final error.', ''] + \
            robustness_table(records) + [''] + \
            ([f'Runs that missed a goal ({len(misses)}):', ''] +
             [f"- {run}: {', '.join(m)}" for run, m in misses] + [''] if misses else [])
    dev_panels = [(name, items(name)) for name in ('fig3', 'fig8', 'fig9', 'ablation')
                  if name in by]
    if dev_panels:
        plots.deviation_figure(os.path.join(out, 'deviation.png'), dev_panels)
        md += ['## Lateral deviation over time', '', '![deviation](deviation.png)', '']
    if ident:
        md += ['## Delay identification', '',
               f"hwcomm and fake_odometry (no agent) driven on `cmd_vel` through the exciting "
               f"motion of `cambada_motion.core.delay_estimation.excitation` for "
               f"{cfg['ident_duration']:g} s, odom at {cfg['camera_rate']:g} fps with noise "
               f"σ = {cfg['noise_xy'] * 1000:g} mm / {cfg['noise_yaw']:g} rad; each bag measured "
               'by the estimator (`estimate_delay BAG`: odom receive times against '
               '`cmd_vel_executed`). *error* = estimate − the delay set in fake_odometry; '
               '*transport* = the median lag of `ground_truth` (stamped when published) behind '
               'its receive time: the middleware\'s share of the delay, which the estimate '
               'includes because the graph sees the poses that late too.', ''] + \
            identification_table(ident) + ['']
        for r in ident:
            if r['estimate_warnings']:
                md.append(f"- {r['run']}: " + '; '.join(r['estimate_warnings']))
        md.append('')
    md += speed_section(records + ident)
    md += ['## Method', '', METRICS_TEXT, '', OPTIMUM_TEXT, '',
           'Bags: `bags/<run>/` (rosbag2, MCAP storage, metadata version 9, offered QoS and type '
           'hashes) open in `ros2 bag info`, `ros2 bag play` and Foxglove. The analysis '
           '(`cambada_motion.analysis`) reads them with rosbags and works the same on a bag '
           'recorded on a robot with `ros2 bag record`.', '', '## All runs', '', HEADER] + \
        [_row(r) for r in records] + ['']
    path = os.path.join(out, 'report.md')
    with open(path, 'w') as f:
        f.write('\n'.join(md))
    return path

