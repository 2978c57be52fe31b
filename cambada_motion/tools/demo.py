"""demo: start the three nodes here, send one goal, print when and how well it arrived.

    ros2 run cambada_motion demo [--start X Y YAW] [--goal X Y YAW] [--set node.param=value]
"""
from __future__ import annotations

import argparse
import math
import os
import random
import sys
import tempfile

import numpy as np

import msg_defs
from msg_defs.conversions import quaternion_to_yaw, to_sec

from .. import dds_env
from ..analysis.metrics import in_tolerance, time_to_goal
from ..core.geometry import wrap_angle

from .harness.launcher import RobotGraph, parse_literal
from .harness.probe import Probe


def _truth(probe):
    msgs = probe.get(msg_defs.GROUND_TRUTH)
    return (np.array([to_sec(m.header.stamp) for m in msgs]),
            np.array([m.pose.pose.position.x for m in msgs]),
            np.array([m.pose.pose.position.y for m in msgs]),
            np.array([quaternion_to_yaw(m.pose.pose.orientation) for m in msgs]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='demo', description=__doc__.splitlines()[0])
    ap.add_argument('--start', nargs=3, type=float, default=(3.0, 0.0, 0.0),
                    metavar=('X', 'Y', 'YAW'), help='start pose in odom: m, m, rad '
                    '(default 3 0 0)')
    ap.add_argument('--goal', nargs=3, type=float, default=(0.0, 0.0, math.pi),
                    metavar=('X', 'Y', 'YAW'), help='goal pose in odom: m, m, rad '
                    '(default 0 0 3.14159: 3 m and a half turn)')
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help='a node parameter, e.g. hwcomm.limiter=classic (repeatable)')
    ap.add_argument('--timeout', type=float, default=15.0,
                    help='s to wait for the goal before giving up (default 15)')
    args = ap.parse_args(argv)
    dds_env.apply()   # the network rule
    overrides = {'fake_odometry': {'initial_x': args.start[0], 'initial_y': args.start[1],
                                   'initial_yaw': args.start[2]}}
    for item in args.set:
        key, _, val = item.partition('=')
        node, _, name = key.partition('.')
        overrides.setdefault(node, {})[name] = parse_literal(val)
    domain = int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 100))
    graph = RobotGraph(tempfile.mkdtemp(prefix='cambada_demo_'), domain_id=domain,
                       overrides=overrides).start()
    probe = Probe('demo', domain_id=domain)
    goal = tuple(args.goal)
    try:
        if not probe.wait_for(lambda: probe.goal_subscribed() and probe.last(msg_defs.ODOM), 20.0):
            print('the nodes did not come up; logs in', graph.log_dir, file=sys.stderr)
            return 1
        t0 = probe.node.get_clock().now().nanoseconds * 1e-9
        if not probe.send_goal(*goal):
            print('the agent did not take the goal; logs in', graph.log_dir, file=sys.stderr)
            return 1

        def settled():   # the last second of ground truth (100 Hz) inside the tolerance
            t, x, y, yaw = _truth(probe)
            return len(t) > 100 and bool(in_tolerance(x[-100:], y[-100:], yaw[-100:], goal).all())
        probe.wait_for(settled, args.timeout, period=0.05)
        t, x, y, yaw = _truth(probe)
        sel = t >= t0
        ttg = time_to_goal(t[sel], x[sel], y[sel], yaw[sel], goal, t0)
        if ttg is None:
            print(f'did not settle at the goal within {args.timeout} s')
        else:
            print(f'reached the goal {ttg:.2f} s after sending it (within 2 cm and 2 deg, '
                  f'and stayed)')
        err_yaw = abs(wrap_angle(yaw[-1] - goal[2]))
        print(f'final error: {math.hypot(x[-1] - goal[0], y[-1] - goal[1]) * 1000:.2f} mm, '
              f'{math.degrees(err_yaw):.3f} deg')
        return 0 if ttg is not None else 1
    finally:
        probe.close()
        print('exit codes:', graph.stop())


if __name__ == '__main__':
    sys.exit(main())
