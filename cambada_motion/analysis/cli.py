"""analyze: the run metrics of a rosbag2, e.g. one recorded on a robot with ros2 bag record.

    ros2 bag record /robot1/odom /robot1/goal_pose /robot1/cmd_vel_executed \\
        /robot1/predicted_pose /robot1/wheel_setpoints
    ros2 run cambada_motion analyze BAG --namespace /robot1 [--params-file robot.yaml]

The robot's limits and delay (for the optimum and the saturation count) come from the
robot description of the params file (its ``/**`` section; default: the installed
config), each changeable by its option. Without ``ground_truth`` (a real robot) the
sensed ``odom`` stands in for the true pose. Prints one JSON object of the metrics of the
last goal in the bag.
"""
from __future__ import annotations

import argparse
import json
import sys

from ..core.robot import RobotDescription
from ..share import config_file
from .bagio import read_run
from .metrics import Limits, run_metrics


def limits(args) -> Limits:
    """The limits of the metrics: the options given, else the params file's robot."""
    robot = RobotDescription.from_yaml(args.params_file or config_file())

    def pick(value, default):
        return default if value is None else value
    return Limits(pick(args.v_max, robot.rim_speed), pick(args.a_max, robot.max_linear_accel),
                  pick(args.w_max, robot.max_angular_speed),
                  pick(args.alpha_max, robot.max_angular_accel), pick(args.delay, robot.delay),
                  pick(args.wheel_speed_limit, robot.max_wheel_speed))


def optimum_for(args):
    """(start, goal) -> the move's true optimum under the params file's robot (its
    limiter frame) and hwcomm's cycle."""
    from ..params_file import node_values
    from .optimum import move_optimum
    path = args.params_file or config_file()
    robot = RobotDescription.from_yaml(path)
    hw = node_values('hwcomm', path)
    frame = args.frame or robot.limiter_frame
    return lambda start, goal: move_optimum(start, goal, robot, frame,
                                            hw.get('cycle_period', 0.01),
                                            check_yaw=not args.no_yaw)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='analyze', description=__doc__.split('\n\n')[0])
    ap.add_argument('bag', help='rosbag2 folder (MCAP or sqlite3)')
    ap.add_argument('--namespace', default='', help='robot namespace of the topics, e.g. /robot1')
    ap.add_argument('--params-file', help='the robot\'s params file (default: the installed '
                    'config/cambada_motion.yaml)')
    ap.add_argument('--v-max', type=float, help='m/s (default: C x wheel radius)')
    ap.add_argument('--a-max', type=float, help='m/s^2, (max_linear_accel)')
    ap.add_argument('--w-max', type=float, help='rad/s, (max_angular_speed)')
    ap.add_argument('--alpha-max', type=float, help='rad/s^2, (max_angular_accel)')
    ap.add_argument('--delay', type=float, help='s, (actuation + sensing delay)')
    ap.add_argument('--wheel-speed-limit', type=float,
                    help='saturation value C, rad/s (max_wheel_speed)')
    ap.add_argument('--no-yaw', action='store_true', help='arrival by position only (Fig. 9)')
    ap.add_argument('--frame', choices=('body', 'world'), help='the limiter frame of the '
                    'optimum (default: the robot\'s limiter_frame in the params file)')
    ap.add_argument('--json', action='store_true', help='print the metrics as one JSON '
                    'object (default: a readable summary)')
    args = ap.parse_args(argv)
    try:
        lim = limits(args)
        run = read_run(args.bag, args.namespace)
        m = run_metrics(run, lim, not args.no_yaw, optimum=optimum_for(args))
    except (OSError, ValueError) as exc:
        print(f'analyze: {exc}', file=sys.stderr)
        return 2
    m['pose_source'] = 'odom' if run.truth_is_odom else 'ground_truth'
    print(json.dumps(m, indent=1) if args.json else summary(m))
    return 0


def _value(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return f'{v:.4g}'
    if isinstance(v, dict):
        return ', '.join(f'{k} {_value(x)}' for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return f'{len(v)} values' if len(v) > 6 else ', '.join(_value(x) for x in v)
    return str(v)


def summary(m: dict) -> str:
    """The metrics, one per line, names aligned (``--json`` gives them all as JSON)."""
    width = max(len(k) for k in m)
    return '\n'.join(f'{k:<{width}}  {_value(v)}' for k, v in m.items())


if __name__ == '__main__':
    sys.exit(main())
