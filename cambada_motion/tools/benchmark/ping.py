"""The floor the middleware sets: a minimal rclpy two-process ping (benchmark only).

    python -m cambada_motion.tools.benchmark.ping pub --rate 100 --seconds 4
    python -m cambada_motion.tools.benchmark.ping sub --seconds 4 --out stats.json

The publisher sends the same message as hwcomm's ``cmd_vel_executed`` (a TwistStamped,
reliable, keep last 10), stamped when published, from a timer; the subscriber records
receive time minus stamp and writes the median, 99th percentile and count as JSON. Both
use the executor the nodes use (``CAMBADA_MOTION_EXECUTOR``), and nothing else runs in
them: what is left is rclpy, rmw and DDS.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

import msg_defs
from msg_defs.conversions import to_sec, to_stamp

from ...core.cycle_monitor import latency_summary
from ...process import make_executor


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='ping')
    ap.add_argument('role', choices=('pub', 'sub'))
    ap.add_argument('--rate', type=float, default=100.0)
    ap.add_argument('--seconds', type=float, default=4.0)
    ap.add_argument('--warmup', type=float, default=1.0, help='s of messages not counted')
    ap.add_argument('--out', default='')
    args = ap.parse_args(argv)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node(f'ping_{args.role}')
    executor = make_executor()
    executor.add_node(node)
    clock = node.get_clock()
    latencies: list[float] = []
    start = time.monotonic()
    if args.role == 'pub':
        pub = msg_defs.PING.publisher(node)

        def send():
            m = msg_defs.PING.type()
            m.header.stamp = to_stamp(clock.now().nanoseconds * 1e-9)
            pub.publish(m)
        node.create_timer(1.0 / args.rate, send)
    else:
        def receive(m):
            if time.monotonic() - start > args.warmup:
                latencies.append(clock.now().nanoseconds * 1e-9 - to_sec(m.header.stamp))
        msg_defs.PING.subscription(node, receive)
    deadline = start + args.warmup + args.seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    if args.role == 'sub':
        text = json.dumps(latency_summary(latencies))
        if args.out:
            with open(args.out, 'w') as f:
                f.write(text)
        print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
