"""benchmark: what the pipeline costs — core stages, ROS hops against raw rclpy, jitter,
CPU and memory, and the highest control rates, with both rclpy executors.

    ros2 run cambada_motion benchmark [--json] [--quick]

* **Core stages**: microseconds per call of each stage of the paper's pipeline and of a
  whole agent and HWcomm cycle (``timeit``, best of 5), plus the same kinematics with a
  tiny numpy matrix for comparison.
* **Hops**: for each executor (``single`` = SingleThreadedExecutor, ``events`` =
  rclpy.experimental.EventsExecutor, chosen by ``CAMBADA_MOTION_EXECUTOR``), a minimal
  two-process rclpy ping of the message the graph passes (``cambada_motion.tools.benchmark.ping``),
  then the real graph driving to a goal: each node measures its stamped inputs' latency
  (publish stamp to callback: agent ``cmd_vel_executed``, hwcomm ``cmd_vel`` stamped,
  fake_odometry ``wheel_setpoints``). ``hop_ratio`` = the graph's median hop latency over
  the ping's median, measured in the same run (p99: the median over the per-second
  windows; worst: the worst second's). The better executor: within the 2x goal, the one
  using less CPU, then the smaller tails.
* **Odometry to CAN**: a step in the sensed pose (the benchmark plays the camera) until
  the first CAN frame that answers it (hwcomm's stamp of that cycle). It includes the
  wait for the agent's and hwcomm's next timer ticks (on average half of each period).
* **Jitter** of hwcomm's cycle at 25, 50 and 100 Hz (the executed commands' stamps), CPU
  (share of one core) and memory (RSS) of each node, and the **highest rate** each
  control node sustains (rate within 3 % of nominal, no overrun) in a sweep.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from ... import dds_env
from .hops import run
from .report import report
from .team import report_team, run_team


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='benchmark', description=__doc__.split('\n\n')[0])
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    ap.add_argument('--quick', action='store_true', help='shorter windows (a smoke test)')
    ap.add_argument('--results', metavar='FILE', help='also write the tables into the '
                    'benchmark (or, with --robots, team) section of this results document')
    ap.add_argument('--params-file', help='the robot\'s params file (default: the installed '
                    'config); its /** section describes the robot')
    ap.add_argument('--robots', metavar='N,N,...', help='only the team benchmark: N '
                    'namespaced robots driving on this machine, for each N given (1,2,3,5)')
    ap.add_argument('--tf', choices=('namespaced', 'shared'), default='namespaced',
                    help='with --robots: a TF tree per robot (/tf remapped into each '
                    'namespace, the launch file\'s namespaced_tf:=true; default) or one '
                    'shared /tf that every agent reads')
    ap.add_argument('--stages', action='store_true',
                    help='only the core stages (µs per call), with each fast path against '
                    'plain rclpy')
    ap.add_argument('--startup', type=int, metavar='K',
                    help='only the start-up benchmark: K starts of the graph on the '
                    'simulated clock with the package\'s Fast DDS discovery profile and K '
                    'with Fast DDS\'s defaults')
    ap.add_argument('--repeat', type=int, default=1, metavar='K',
                    help='with --robots: run the whole list K times (default 1)')
    args = ap.parse_args(argv)
    params = os.path.abspath(args.params_file) if args.params_file else None
    if args.stages:
        from .report import stages_report
        from .stages import core_costs
        dds_env.apply()   # the network rule
        res = core_costs(params=params)
        print(json.dumps(res) if args.json else stages_report(res))
        if args.results:
            from ..results import write_section
            write_section(args.results, 'stages', 'Core stages and fast paths '
                          '(`benchmark --stages`)', stages_report(res), argv)
        return 0
    if args.startup is not None:
        if not 1 <= args.startup <= 50:
            ap.error('--startup: K in 1..50')
        from . import startup
        dds_env.apply()   # the network rule
        res = startup.measure(args.startup)
        print(json.dumps(res) if args.json else startup.report(res))
        if args.results:
            from ..results import demote, write_section
            write_section(args.results, 'startup', 'Start-up (`benchmark --startup`)',
                          demote(startup.report(res), 2), argv)
        return 0
    if args.robots:
        try:
            sizes = [int(v) for v in args.robots.split(',')]
        except ValueError:
            ap.error(f'--robots {args.robots!r}: expected numbers like 1,2,3,5')
        if not sizes or min(sizes) < 1 or max(sizes) > 20:
            ap.error('--robots: each N in 1..20')
        if not 1 <= args.repeat <= 50:
            ap.error('--repeat: K in 1..50')
        res = run_team(sizes, 3.0 if args.quick else 8.0, args.repeat, args.tf, params)
        print(json.dumps(res) if args.json else report_team(res))
        if args.results:
            from ..results import demote, write_section
            # the shared-tree comparison keeps a section of its own
            name, title = (('team', 'A team on one machine (`benchmark --robots`)')
                           if args.tf == 'namespaced' else
                           ('team-shared-tf', 'A team on one machine, one shared TF tree '
                            '(`benchmark --robots --tf shared`)'))
            write_section(args.results, name, title, demote(report_team(res), 2), argv)
        return 0
    res = run(args.quick, params)
    print(json.dumps(res) if args.json else report(res))
    if args.results:
        from ..results import demote, write_section
        write_section(args.results, 'benchmark', 'Performance (`benchmark`)',
                      demote(report(res), 1), argv)
    return 0


if __name__ == '__main__':
    sys.exit(main())
