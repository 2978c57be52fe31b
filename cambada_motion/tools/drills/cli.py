"""fault_drill: each fault of the manual's safety table injected into the running graph.

    ros2 run cambada_motion fault_drill [--only NAME ...] [--json] [--out DIR]
    ros2 run cambada_motion fault_drill --chaos SECONDS [--seed N]
    ros2 run cambada_motion fault_drill --soak SECONDS [--seed N]

The drills are in :mod:`.faults`, the chaos drill in :mod:`.chaos`, the soak in
:mod:`.soak`, what they share in :mod:`.harness`.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

from ... import dds_env
from .chaos import run_chaos
from .faults import DRILLS
from .harness import DrillResult, _fmt, drill_table


def chaos_table(r: DrillResult) -> str:
    """The chaos run as markdown: the invariants, then what was measured."""
    m = r.measured
    lines = [f"{r.fault}: {'every invariant held' if r.ok else 'an invariant FAILED'}.", '',
             '| invariant | held |', '|---|---|']
    lines += [f"| {k.replace('_', ' ')} | {'yes' if v else '**no**'} |"
              for k, v in r.checks.items()]
    lines += ['', '| measured | value |', '|---|---|']
    lines += [f'| {k.replace("_", " ")} | {_fmt(v)} |' for k, v in m.items()]
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fault_drill', description=__doc__.split('\n\n')[0])
    ap.add_argument('--only', action='append', choices=tuple(DRILLS), default=[],
                    metavar='NAME', help='run only this drill (repeatable): '
                    + ', '.join(DRILLS))
    ap.add_argument('--out', default=None, help='folder for logs and CAN frames')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    ap.add_argument('--results', metavar='FILE', help='also write a table of the drills into '
                    'the fault_drill section of this results document (RESULTS.md)')
    ap.add_argument('--params-file', help='the robot\'s params file (default: the installed '
                    'config); the stop bounds follow its robot description and timeouts')
    ap.add_argument('--chaos', type=float, metavar='SECONDS', help='instead of the drills: '
                    'random goals with every fault at random times for SECONDS, the safety '
                    'invariants checked throughout (cambada_motion.tools.drills.chaos)')
    ap.add_argument('--soak', type=float, metavar='SECONDS', help='instead of the drills: '
                    'SECONDS of random goals (action and topic), teleop bursts and emergency '
                    'stops, with memory, CPU, latency drift and the bag measured '
                    '(cambada_motion.tools.drills.soak)')
    ap.add_argument('--seed', type=int, help='--chaos, --soak: the random seed (default: a '
                    'new one)')
    ap.add_argument('--section', help='--chaos, --soak with --results: the section to write '
                    '(default: chaos, soak), so that a second run keeps the first')
    args = ap.parse_args(argv)
    params = os.path.abspath(args.params_file) if args.params_file else None
    dds_env.apply()   # the network rule
    base = os.path.abspath(args.out or tempfile.mkdtemp(prefix='fault_drill_'))
    domain0 = int(os.environ.get('ROS_DOMAIN_ID') or 40)
    if args.chaos is not None or args.soak is not None:
        return _chaos_main(args, base, domain0 % 100 + 1, argv, params)
    results = []
    for i, name in enumerate(args.only or DRILLS):
        t = time.monotonic()
        try:
            res = DRILLS[name](base, (domain0 + 1 + i) % 100 + 1, params=params)
        except Exception as exc:           # one broken drill must not lose the others
            res = DrillResult(name, 'did not run', checks={'ran': False},
                              measured={'error': str(exc)})
        results.append(res)
        if not args.json:
            status = 'PASS' if res.ok else 'FAIL'
            print(f'[{status}] {name} ({time.monotonic() - t:.0f} s): {res.fault}', flush=True)
            for k, v in res.measured.items():
                print(f'    {k}: {_fmt(v)}')
            for k, v in res.checks.items():
                print(f'    {"ok " if v else "NOT"} {k}')
            for k, why in res.unjudged.items():
                print(f'    --- {k}: not judged, {why}')
            if res.exit_codes and any(res.exit_codes.values()):
                print(f'    exit codes: {res.exit_codes}')
    if args.results:
        from ..results import write_section
        write_section(args.results, 'fault_drill', 'Faults (`fault_drill`)',
                      drill_table(results), argv)
    if args.json:
        print(json.dumps({'logs': base, 'drills': [r.as_dict() for r in results]}))
    else:
        print(f'{sum(r.ok for r in results)}/{len(results)} drills passed; logs in {base}')
    return 0 if all(r.ok for r in results) else 1


def _chaos_main(args, base: str, domain_id: int, argv, params: str | None) -> int:
    """--chaos or --soak: one long run, its table."""
    if args.soak is not None:
        from .soak import run_soak
        res, name, title = run_soak(args.soak, base, domain_id, args.seed, params=params), \
            'soak', 'A match-length soak (`fault_drill --soak`)'
    else:
        res, name, title = run_chaos(args.chaos, base, domain_id, args.seed, params=params), \
            'chaos', 'Chaos (`fault_drill --chaos`)'
    if args.results:
        from ..results import write_section
        write_section(args.results, args.section or name, title, chaos_table(res), argv)
    if args.json:
        print(json.dumps({'logs': base, name: res.as_dict()}))
    else:
        print(chaos_table(res))
        print(f'logs in {base}')
    return 0 if res.ok else 1


if __name__ == '__main__':
    sys.exit(main())
