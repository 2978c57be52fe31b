"""analyze: the run metrics of a rosbag2, e.g. one recorded on a robot with ros2 bag record.

    ros2 bag record /robot1/odom /robot1/goal_pose /robot1/cmd_vel_executed \\
        /robot1/predicted_pose /robot1/wheel_setpoints
    ros2 run cambada_motion analyze BAG --namespace /robot1 --v-max 2.2 --a-max 3

Without ``ground_truth`` (a real robot) the sensed ``odom`` stands in for the true pose.
Prints one JSON object of the metrics of the last goal in the bag.
"""
from __future__ import annotations

import argparse
import json
import sys

from .bagio import read_run
from .metrics import Limits, run_metrics


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='analyze', description=__doc__.split('\n\n')[0])
    ap.add_argument('bag', help='rosbag2 folder (MCAP or sqlite3)')
    ap.add_argument('--namespace', default='', help='robot namespace of the topics, e.g. /robot1')
    ap.add_argument('--v-max', type=float, default=2.2, help='m/s, for the bound')
    ap.add_argument('--a-max', type=float, default=3.0, help='m/s^2, for the bound')
    ap.add_argument('--w-max', type=float, default=4.0, help='rad/s, for the bound')
    ap.add_argument('--alpha-max', type=float, default=10.0, help='rad/s^2, for the bound')
    ap.add_argument('--delay', type=float, default=0.165, help='s, for the bound')
    ap.add_argument('--wheel-speed-limit', type=float, default=44.0,
                    help='saturation value C, rad/s')
    ap.add_argument('--no-yaw', action='store_true', help='arrival by position only (Fig. 9)')
    args = ap.parse_args(argv)
    try:
        run = read_run(args.bag, args.namespace)
        m = run_metrics(run, Limits(args.v_max, args.a_max, args.w_max, args.alpha_max,
                                    args.delay, args.wheel_speed_limit), not args.no_yaw)
    except (OSError, ValueError) as exc:
        print(f'analyze: {exc}', file=sys.stderr)
        return 2
    m['pose_source'] = 'odom' if run.truth_is_odom else 'ground_truth'
    print(json.dumps(m, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
