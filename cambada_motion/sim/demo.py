"""demo: start the three nodes here, send one goal, print when and how well it arrived.

    ros2 run cambada_motion demo [--start X Y YAW] [--goal X Y YAW] [--set node.param=value]

(on this machine: ``python -m cambada_motion.sim.demo`` or ``lib/cambada_motion/demo``).
"""
from __future__ import annotations

import argparse
import math
import os
import random
import sys
import tempfile

import msg_defs as T
from ..nodes.common import quaternion_to_yaw, to_sec
from .launcher import RobotGraph
from .probe import Probe


def _value(text: str):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {'true': True, 'false': False}.get(text.lower(), text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--start', nargs=3, type=float, default=(3.0, 0.0, 0.0), metavar=('X', 'Y', 'YAW'))
    ap.add_argument('--goal', nargs=3, type=float, default=(0.0, 0.0, math.pi), metavar=('X', 'Y', 'YAW'))
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE')
    ap.add_argument('--timeout', type=float, default=15.0)
    args = ap.parse_args(argv)
    overrides = {'fake_odometry': {'initial_x': args.start[0], 'initial_y': args.start[1],
                                   'initial_yaw': args.start[2]}}
    for item in args.set:
        key, _, val = item.partition('=')
        node, _, name = key.partition('.')
        overrides.setdefault(node, {})[name] = _value(val)
    domain = int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 100))
    graph = RobotGraph(tempfile.mkdtemp(prefix='cambada_demo_'), domain_id=domain,
                       overrides=overrides).start()
    probe = Probe('demo', domain_id=domain)
    gx, gy, gth = args.goal
    try:
        if not probe.wait_for(lambda: probe.goal_subscribed() and probe.last(T.ODOM), 20.0):
            print('the nodes did not come up; logs in', graph.log_dir, file=sys.stderr)
            return 1
        t0 = probe.node.get_clock().now().nanoseconds * 1e-9
        probe.send_goal(gx, gy, gth)

        def error(m):
            p = m.pose.pose
            yaw = quaternion_to_yaw(p.orientation)
            return (math.hypot(p.position.x - gx, p.position.y - gy),
                    abs((yaw - gth + math.pi) % (2 * math.pi) - math.pi))

        def settled():
            msgs = probe.get(T.GROUND_TRUTH)
            return len(msgs) > 100 and all(
                d < 0.02 and a < math.radians(2) for d, a in map(error, msgs[-100:]))
        ok = probe.wait_for(settled, args.timeout)
        msgs = probe.get(T.GROUND_TRUTH)
        inside = [d < 0.02 and a < math.radians(2) for d, a in map(error, msgs)]
        outside = [i for i, v in enumerate(inside) if not v]
        first = outside[-1] + 1 if outside else 0
        d, a = error(msgs[-1])
        if ok:
            print(f'reached the goal {to_sec(msgs[first].header.stamp) - t0:.2f} s after sending it '
                  f'(within 2 cm and 2 deg, and stayed)')
        else:
            print(f'did not settle at the goal within {args.timeout} s')
        print(f'final error: {d * 1000:.2f} mm, {math.degrees(a):.3f} deg')
        return 0 if ok else 1
    finally:
        probe.close()
        codes = graph.stop()
        print('exit codes:', codes)


if __name__ == '__main__':
    sys.exit(main())
