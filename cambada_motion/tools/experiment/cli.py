"""experiment: the paper's experiments through the real node graph, with bags, plots, report.

    ros2 run cambada_motion experiment --out DIR [--only NAME ...] [--set name=value ...]

Every run starts agent, hwcomm and fake_odometry as separate processes (the installed
executables, the package's config YAML plus the run's overrides), records the suite's
topics to a rosbag2 (MCAP) with :class:`~cambada_motion.tools.harness.recorder.BagRecorder`, sends
one goal on ``goal_pose`` and stops once the robot has stayed at the goal for ``hold``
seconds (or after ``timeout``). The metrics are computed from the bag read back
(:mod:`cambada_motion.analysis`), the same way as for a bag recorded on a robot.

Experiments: fig3, fig6, fig8, timing, fig9, ablation (see :func:`build_runs`), and
identification: hwcomm and fake_odometry driven on ``cmd_vel`` through an exciting motion
(:func:`~cambada_motion.core.delay_estimation.excitation`) for known delays, each bag
measured with the delay estimator (``estimate_delay``).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import sys
import time

from ... import dds_env
from .run import CLOCKS, run_all
from .spec import (CONDITION_KEYS, DEFAULTS, EXPERIMENTS, EXTRA_EXPERIMENTS, ON_REQUEST,
                   ROBOT_SETTINGS, SETTINGS_FILE, RunSpec, build_runs, limits_of, moves_frame,
                   node_overrides, optimum_of, parse_settings, robot_of, save_settings,
                   saved_settings)


#: domains per parallel job the runs go round (run k in ROS_DOMAIN_ID + 1 + k mod this
#: times --jobs): a domain comes back after that many runs, when its graph is long gone
DOMAIN_RING = 8


def report(out: str, records: list, cfg: dict, wall: float | None, args, argv) -> None:
    """report.md in ``out``, and with ``--results`` the results document's section."""
    from .report import write_report
    from ...analysis.optimum import cached_minimum_time
    path = write_report(out, records, cfg, wall, argv if argv is not None else sys.argv[1:],
                        optimum_profile=lambda r: cached_minimum_time(
                            r['start'], r['goal'], robot_of(r['a_max'], cfg),
                            moves_frame(cfg)))
    if args.results:
        from ..results import demote, write_section
        with open(path) as f:
            body = f.read().split('\n', 1)[1]     # the report without its title
        title = 'Experiments (`experiment`)' if args.section == 'experiment' else \
            f'Experiments: {args.section} (`experiment`)'
        write_section(args.results, args.section, title,
                      f'Plots, bags and metrics.json of this run: `{os.path.relpath(out)}`.\n\n'
                      + demote(body), argv)


def run_match(out: str, cfg: dict, node_sets: dict, args, argv) -> None:
    """``--only match``: the team on the simulated clock (:mod:`.match`), then its first
    robot alone on the same goals; match.json, match.md and the results section."""
    from . import match
    from ..harness.launcher import NODES as _NODES

    def overrides_of(k):
        x, y, yaw = match.start_pose(k)
        over = node_overrides(dict(cfg, start_x=x, start_y=y), strategy=cfg['match_strategy'],
                              frame=moves_frame(cfg), start_yaw=yaw)
        over['agent']['delay_estimation'] = 'off'     # no worker per robot
        for n in _NODES:
            over[n].update(node_sets.get(n, {}))
        return over
    spec = RunSpec('match', cfg['match_strategy'], 'match', 'match', 0, float(cfg['a_max']),
                   True, (0.0, 0.0, 0.0), overrides_of(0))
    domain = args.domain if args.domain is not None else \
        int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 60))
    common = dict(cfg=cfg, duration=float(cfg['match_duration']), overrides_of=overrides_of,
                  limits=limits_of(cfg, float(cfg['a_max'])), optimum=optimum_of(spec, cfg),
                  params=cfg.get('params_file') or None)
    print(f"match: {args.robots} robots, {cfg['match_duration']:g} s -> {out}", flush=True)
    result = match.run_match(os.path.join(out, 'match'), domain=domain, robots=args.robots,
                             **common)
    alone = match.run_match(os.path.join(out, 'match_alone'), domain=domain % 100 + 1,
                            robots=1, **common) if args.robots > 1 else None
    with open(os.path.join(out, 'match.json'), 'w') as f:
        json.dump({'match': result, 'alone': alone}, f, indent=1)
    body = match.table(result, alone)
    with open(os.path.join(out, 'match.md'), 'w') as f:
        f.write('# A match on the simulated clock (`experiment --only match`)\n\n' + body + '\n')
    print(body, flush=True)
    if args.results:
        from ..results import write_section
        write_section(args.results, 'match', 'A match on the simulated clock '
                      '(`experiment --only match`)',
                      f'match.json of this run: `{os.path.relpath(out)}`.\n\n' + body, argv)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='experiment', description=__doc__.split('\n\n')[0])
    ap.add_argument('--out', help='results folder (bags, plots, report.md)')
    ap.add_argument('--compare', nargs='+', metavar='DIR',
                    help='run nothing: compare finished --out folders of the same '
                    'experiment run by run, SIM_DIR WALL_DIR [WALL_DIR ...]: the first on '
                    'the simulated clock, the others on the wall clock (tools/experiment/compare.py)')
    ap.add_argument('--merge', nargs='+', metavar='DIR',
                    help='run nothing: gather the runs of finished --out folders of one batch '
                    'split over several runs of the command (--set robustness_first_seed) '
                    'into --out and write its report; the folders\' settings must agree, '
                    'and a run two of them hold must give the same figures '
                    '(tools/experiment/merge.py)')
    ap.add_argument('--only', action='append',
                    choices=EXPERIMENTS + ON_REQUEST + EXTRA_EXPERIMENTS,
                    default=[], metavar='NAME', help='run only this experiment (repeatable): '
                    + ', '.join(EXPERIMENTS) + '; and, only when named, '
                    + ', '.join(ON_REQUEST + EXTRA_EXPERIMENTS))
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                    help='change a setting (' + ', '.join(ROBOT_SETTINGS) + ' (from the params '
                    'file), ' + ', '.join(f'{k}={v}' for k, v in DEFAULTS.items())
                    + '), a condition of the simulated robot\'s world for every run ('
                    + ', '.join(CONDITION_KEYS) + ': fake_odometry\'s parameters) or a node '
                    'parameter (hwcomm.cycle_period=0.02)')
    ap.add_argument('--clock', choices=CLOCKS, default='sim', help='sim (the default): the '
                    'nodes in lockstep with a simulated clock (exact and repeatable, as fast '
                    'as the machine allows; docs/simulated-time.md); wall: on the wall clock, '
                    'as a robot runs')
    ap.add_argument('--jobs', type=int, default=(os.cpu_count() or 1) + 1, metavar='N',
                    help='--clock sim: run N runs at once, each in a process and a ROS '
                    'domain of its own (default: the number of CPUs + 1: a run waits on '
                    'its hops part of the time); --clock wall runs one at a time')
    ap.add_argument('--robots', type=int, default=10, metavar='N',
                    help='match: robots in the two teams (default 10)')
    ap.add_argument('--results', metavar='FILE', help='also write the report into the '
                    'experiment section of this results document (RESULTS.md)')
    ap.add_argument('--report-only', action='store_true', help='run nothing: write report.md '
                    '(and, with --results, the section) again from --out\'s metrics.json and bags')
    ap.add_argument('--section', default='experiment', help='the results document\'s section '
                    'to write (default experiment; another name keeps a second run beside it)')
    ap.add_argument('--params-file', help='the robot\'s params file (default: the installed '
                    'config/cambada_motion.yaml); its /** section describes the robot')
    ap.add_argument('--domain', type=int, metavar='ID', help='run everything in this '
                    'ROS_DOMAIN_ID (0-101). Default: run k in ROS_DOMAIN_ID + 1 + (k mod '
                    'DOMAIN_RING jobs), a fresh domain per run, so that no run hears the '
                    'departed participants of the one before, within a few domains, so that '
                    'another tool beside it in another ROS_DOMAIN_ID is not reached')
    args = ap.parse_args(argv)
    if args.compare:
        from .compare import spread, table
        if len(args.compare) < 2:
            ap.error('--compare: SIM_DIR WALL_DIR [WALL_DIR ...]')
        body = table(*args.compare[:2])
        if len(args.compare) > 2:
            body = spread(args.compare[0], args.compare[1:]) + '\n\n' + body
        print(body, flush=True)
        if args.results:
            from ..results import write_section
            write_section(args.results, 'clocks', 'The simulated clock against the wall clock '
                          '(`experiment --compare`)', body, argv)
        return 0
    if not args.out:
        ap.error('--out is required (unless --compare)')
    if args.jobs < 1:
        ap.error(f'--jobs {args.jobs}: at least 1')
    if args.domain is not None and args.jobs > 1 and args.clock == 'sim':
        args.jobs = 1          # one domain: the runs must not share it
    if args.domain is not None and not 0 <= args.domain <= 101:
        ap.error(f'--domain {args.domain}: a ROS_DOMAIN_ID is 0..101 on Linux')
    cfg, node_sets = parse_settings(args.set, args.params_file)
    cfg['params_file'] = os.path.abspath(args.params_file) if args.params_file else ''
    cfg['clock'] = args.clock

    dds_env.apply()   # the network rule
    out = os.path.abspath(args.out)
    if args.report_only:
        with open(os.path.join(out, 'metrics.json')) as f:
            records = json.load(f)
        saved = saved_settings(out)
        if saved is not None:       # the run's own settings, not today's command line
            if args.set:
                print(f'--report-only: {SETTINGS_FILE} of the run gives the settings; '
                      '--set ignored', flush=True)
            cfg = saved
        report(out, records, cfg, None, args, argv)
        return 0
    if args.merge:
        from .merge import merge
        records, cfg = merge(out, [os.path.abspath(d) for d in args.merge])
        report(out, records, cfg, None, args, argv)
        print(f'wrote {os.path.join(out, "report.md")} ({len(records)} runs from '
              f'{len(args.merge)} folders)', flush=True)
        return 0
    if os.path.exists(os.path.join(out, 'bags')):
        raise SystemExit(f'{out} already holds results; choose a new --out')
    os.makedirs(out, exist_ok=True)
    save_settings(out, cfg)
    for name in [n for n in ('adaptation', 'lag') if n in args.only]:
        _drill_experiment(name, out, cfg, args, argv)
        args.only = [n for n in args.only if n != name]
        if not args.only:
            return 0
    if 'match' in args.only:
        run_match(out, cfg, node_sets, args, argv)
        args.only = [n for n in args.only if n != 'match']
        if not args.only:
            return 0
    runs = build_runs(cfg, args.only)
    for spec in runs:
        for node, values in node_sets.items():
            spec.overrides.setdefault(node, {}).update(values)
    base_domain = int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 60))
    print(f'{len(runs)} runs of {", ".join(args.only or EXPERIMENTS)} -> {out}', flush=True)
    t_start = time.monotonic()
    jobs = args.jobs if cfg['clock'] == 'sim' else 1
    ring = min(DOMAIN_RING * jobs, 100)
    records = run_all(runs, cfg, out, jobs,
                      lambda i: args.domain if args.domain is not None
                      else (base_domain + i % ring) % 100 + 1)
    wall = time.monotonic() - t_start
    report(out, records, cfg, wall, args, argv)
    print(f'wrote {os.path.join(out, "report.md")} ({len(records)}/{len(runs)} runs, '
          f'{wall:.0f} s wall time)', flush=True)
    return 0 if len(records) == len(runs) else 1


if __name__ == '__main__':
    sys.exit(main())


#: The experiments that drive one graph each through the drills' harness (wall clock):
#: name -> (module, its section's title, the first line of its report)
DRILL_EXPERIMENTS = {
    'adaptation': ('adaptation', 'Online delay estimation (`experiment --only adaptation`)',
                   'The estimate against time (adaptation.png) and adaptation.json of this '
                   'run: `{dir}`.'),
    'lag': ('lag_learning', 'The motor lag learned while driving (`experiment --only lag`)',
            'lag.json of this run: `{dir}`.'),
}


def _drill_experiment(name: str, out: str, cfg: dict, args, argv) -> None:
    import importlib
    module, title, note = DRILL_EXPERIMENTS[name]
    mod = importlib.import_module(f'.{module}', __package__)
    base_domain = args.domain if args.domain is not None else \
        int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 60))
    where = os.path.join(out, name)
    params = cfg.get('params_file') or None
    recs = mod.run(where, base_domain, params=params) if name == 'adaptation' else \
        mod.run(where, base_domain, cfg, params=params)
    body = mod.table(recs)
    if name == 'adaptation':
        body += '\n\n![adaptation](adaptation/adaptation.png)\n'
    with open(os.path.join(out, f'{name}.md'), 'w') as f:
        f.write(f'# {title}\n\n{body}')
    print(mod.table(recs), flush=True)
    if args.results:
        from ..results import write_section
        write_section(args.results, name, title.split(' (`')[0] + f" (`experiment --only {name}`)",
                      note.format(dir=os.path.relpath(where)) + '\n\n' + mod.table(recs), argv)
