"""estimate_delay: the sensor-to-actuator delay of a robot, measured from a rosbag2.

    ros2 bag record /odom /cmd_vel_executed      # while the robot accelerates and turns
    ros2 run cambada_motion estimate_delay BAG [--json] [--plot cost.png]

Reads the executed commands (``cmd_vel_executed``, TwistStamped, or any Twist/TwistStamped
topic) and the sensed poses (``odom``: Odometry, PoseStamped or PoseWithCovarianceStamped),
and finds the delay that makes the commands explain the poses best
(:mod:`cambada_motion.core.delay_estimation`). By default a pose counts from the time the
bag received it, so the result is the whole delay the predictor covers (the agent's
``delay``); with ``--pose-time stamp`` from its header stamp, which for a camera that
stamps capture times gives the actuation part alone. The odom stamps' lag behind their
receive times (the sensing part, when they are capture times) is printed too.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

import msg_defs
from ..core.delay_estimation import estimate_delay
from .bagio import read_delay_series


def _topic(name: str, namespace: str) -> str:
    if name.startswith('/'):
        return name
    ns = namespace.rstrip('/')
    return f'{ns}/{name}' if ns else f'/{name}'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='estimate_delay', description=__doc__.split('\n\n')[0])
    ap.add_argument('bag', help='rosbag2 folder (MCAP or sqlite3)')
    ap.add_argument('--namespace', default='', help='robot namespace of the topics, e.g. /robot1')
    ap.add_argument('--pose-topic', default=msg_defs.ODOM.name, help='sensed poses (default %(default)s)')
    ap.add_argument('--cmd-topic', default=msg_defs.CMD_VEL_EXECUTED.name,
                    help='executed body twists (default %(default)s)')
    ap.add_argument('--pose-time', choices=('receive', 'stamp'), default='receive',
                    help='time of a pose: when the bag received it (whole delay, default) '
                    'or its header stamp')
    ap.add_argument('--min', type=float, default=0.0, dest='d_min', help='s, search from')
    ap.add_argument('--max', type=float, default=0.5, dest='d_max', help='s, search to')
    ap.add_argument('--horizon', type=float, default=0.4,
                    help='s between the two poses of a prediction (default %(default)s)')
    ap.add_argument('--yaw-weight', type=float, default=0.25,
                    help='m of error per rad of heading error (default %(default)s)')
    ap.add_argument('--bootstrap', type=int, default=200, help='resamples for the interval')
    ap.add_argument('--start', type=float, default=None,
                    help='use poses from this many s after the bag\'s first pose')
    ap.add_argument('--end', type=float, default=None, help='... up to this many s')
    ap.add_argument('--plot', default=None,
                    help='PNG of the error against the delay (default: BAG.delay.png)')
    ap.add_argument('--no-plot', action='store_true')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    args = ap.parse_args(argv)
    pose_topic, cmd_topic = _topic(args.pose_topic, args.namespace), _topic(args.cmd_topic,
                                                                              args.namespace)
    try:
        s = read_delay_series(args.bag, pose_topic, cmd_topic)
        t_pose = s.pose_received if args.pose_time == 'receive' else s.pose_stamp
        sel = np.ones(len(t_pose), dtype=bool)
        t0 = t_pose[0]
        if args.start is not None:
            sel &= t_pose >= t0 + args.start
        if args.end is not None:
            sel &= t_pose <= t0 + args.end
        est = estimate_delay(s.cmd_t, s.cmd[:, 0], s.cmd[:, 1], s.cmd[:, 2], t_pose[sel],
                             s.pose[sel, 0], s.pose[sel, 1], s.pose[sel, 2],
                             d_min=args.d_min, d_max=args.d_max, horizon=args.horizon,
                             yaw_weight=args.yaw_weight, bootstrap=args.bootstrap)
    except (OSError, ValueError) as exc:
        print(f'estimate_delay: {exc}', file=sys.stderr)
        return 2
    out = est.as_dict()
    lag = float(np.median(s.pose_received - s.pose_stamp))
    out.update(bag=os.path.abspath(args.bag), pose_topic=pose_topic, cmd_topic=cmd_topic,
               pose_time=args.pose_time, stamp_lag_s=lag, commands=len(s.cmd_t),
               poses=int(sel.sum()))
    if not s.cmd_stamped:
        out['warnings'].append(f'{cmd_topic} has no stamps: its receive times were used')
        out['ok'] = False
    if not args.no_plot:
        plot = args.plot or args.bag.rstrip('/') + '.delay.png'
        from .plots import delay_cost_figure
        delay_cost_figure(est, plot, f'{os.path.basename(args.bag.rstrip("/"))}: '
                          f'{pose_topic} vs {cmd_topic}')
        out['plot'] = os.path.abspath(plot)
    if args.json:
        print(json.dumps(out))
        return 0
    what = 'whole delay (pose receive time)' if args.pose_time == 'receive' else \
        'delay to the pose stamps'
    print(f'{what}: {est.delay_s * 1e3:.1f} ms, 95 % interval '
          f'[{est.ci_low_s * 1e3:.1f}, {est.ci_high_s * 1e3:.1f}] ms')
    print(f'residual: {est.residual * 100:.2f} cm RMS ({est.residual_xy_m * 100:.2f} cm, '
          f'{np.degrees(est.residual_yaw_rad):.2f} deg) over {est.pairs} pose pairs, '
          f'{len(s.cmd_t)} commands')
    print(f'{pose_topic} stamps lag their receive times by {lag * 1e3:.1f} ms (median)')
    for w in out['warnings']:
        print(f'WARNING: {w}')
    if 'plot' in out:
        print(f'plot: {out["plot"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
