"""The ``lag`` experiment (``experiment --only lag``): the motors' lag learned while driving.

Two graphs, each with ``delay_estimation: adapt``: motors without lag, and motors that lag
``--set lag_tau`` (80 ms) behind their setpoints, unknown to the robot's nodes (the
robot description says none). Each drives random goals 1-3 m away for ``lag_warmup``
seconds of driving (10), then goes to Fig. 8's start and makes Fig. 8's move (3 m with a
170 deg turn; the paper's loop and body-frame limiter). Measured from the true pose: the
move's deviation from its straight line, overshoot and time; from the agent's
diagnostics, the lag it estimated and the one hwcomm leads by. The goal: the lagging
robot's line deviation within 1 cm of the lag-free one's.
"""
from __future__ import annotations

import json
import math
import os
import time

import msg_defs
from msg_defs.conversions import to_sec

from ..drills.harness import Drill, DrillResult
from .adaptation import Run
from .spec import node_overrides

FIG8_START, FIG8_GOAL = (3.0, 0.0, 0.0), (0.0, 0.0, math.radians(170.0))


def _move_metrics(d: Drill, t0: float, t1: float) -> dict:
    """Line deviation, overshoot (past the goal along the line) and time of the move
    from t0 (node clock) to its arrival at t1."""
    (sx, sy, _), (gx, gy, _) = FIG8_START, FIG8_GOAL
    length = math.hypot(gx - sx, gy - sy)
    ux, uy = (gx - sx) / length, (gy - sy) / length
    dev = over = 0.0
    for m in d.probe.get(msg_defs.GROUND_TRUTH):
        t = to_sec(m.header.stamp)
        if t0 <= t <= t1 + 1.0:
            px, py = m.pose.pose.position.x - sx, m.pose.pose.position.y - sy
            dev = max(dev, abs(-px * uy + py * ux))
            over = max(over, px * ux + py * uy - length)
    return {'line_deviation_m': dev, 'overshoot_m': over, 'time_s': t1 - t0}


def _lag_values(d: Drill) -> dict:
    st = d.diag('agent')
    v = {kv.key: kv.value for kv in st.values} if st is not None else {}
    f = (lambda k: float(v[k]) if v.get(k) else None)     # noqa: E731
    return {'estimated_lag_s': f('estimated_motor_lag_s'), 'lag_in_use_s': f('motor_lag_in_use_s'),
            'delay_in_use_s': f('delay_in_use_s')}


def run_one(name: str, tau: float, cfg: dict, base: str, domain: int, warmup: float,
            seed: int, params: str | None) -> dict:
    over = node_overrides(dict(cfg, start_x=0.0, start_y=0.0), frame='body', fixed_rate=True)
    over['fake_odometry']['motor_time_constant'] = tau
    over['agent']['delay_estimation'] = 'adapt'
    res = DrillResult(name, f'motors lag {1e3 * tau:.0f} ms, unknown; adapt')
    rec = {'run': name, 'true_lag_s': tau, 'warmup_s': warmup}
    with Drill(res, base, domain, overrides=over, params=params) as d:
        run = Run(d, seed)
        t_start = time.monotonic()
        run.drive(warmup)
        rec['warmup_wall_s'] = time.monotonic() - t_start
        rec.update(_lag_values(d))
        d.probe.send_goal(*FIG8_START, timeout=5.0)
        rec['at_start'] = d.reaches(FIG8_START, timeout=10.0, tol=0.005) and d.wait_at_rest()
        t0 = d.now()
        d.probe.send_goal(*FIG8_GOAL, timeout=5.0)
        rec['arrived'] = d.reaches(FIG8_GOAL, timeout=10.0, tol=0.02)
        d.wait_at_rest()
        rec.update(_move_metrics(d, t0, d.now()))
        rec.update({f'after_{k}': v for k, v in _lag_values(d).items()})
    rec['exit_codes'] = res.exit_codes
    return rec


def run(out: str, domain0: int, cfg: dict, params: str | None = None) -> list[dict]:
    os.makedirs(out, exist_ok=True)
    records = []
    cases = (('lag_free', 0.0), (f"lag_{1e3 * float(cfg['lag_tau']):.0f}ms",
                                 float(cfg['lag_tau'])))
    for k, (name, tau) in enumerate(cases):
        t = time.monotonic()
        rec = run_one(name, tau, cfg, out, (domain0 + k) % 100 + 1, float(cfg['lag_warmup']),
                      int(cfg['lag_seed']), params)
        records.append(rec)
        print(f"[lag] {name}: lag learned {_f(rec.get('estimated_lag_s'), 1e3, 1)} ms, in use "
              f"{_f(rec.get('lag_in_use_s'), 1e3, 1)} ms; Fig. 8 line "
              f"{_f(rec.get('line_deviation_m'), 1e2)} cm ({time.monotonic() - t:.0f} s)",
              flush=True)
    with open(os.path.join(out, 'lag.json'), 'w') as f:
        json.dump(records, f, indent=1)
    return records


def _f(v, scale=1.0, digits=2) -> str:
    return '–' if v is None else f'{v * scale:.{digits}f}'


def table(records) -> str:
    lines = ['Each graph: random goals for the warm-up (driving time), then Fig. 8\'s move '
             '(3 m, 170 deg; the paper\'s loop, body-frame limiter) with `delay_estimation: '
             'adapt`; the motors\' lag unknown to the robot\'s nodes.', '',
             '| run | true lag (ms) | warm-up (s) | lag estimated (ms) | lag in use (ms) | '
             'delay in use (ms) | Fig. 8 line deviation (cm) | overshoot (cm) | time (s) |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in records:
        lines.append(
            f"| {r['run']} | {1e3 * r['true_lag_s']:.0f} | {r['warmup_s']:g} | "
            f"{_f(r.get('estimated_lag_s'), 1e3, 1)} | {_f(r.get('lag_in_use_s'), 1e3, 1)} | "
            f"{_f(r.get('delay_in_use_s'), 1e3, 1)} | {_f(r.get('line_deviation_m'), 1e2)} | "
            f"{_f(r.get('overshoot_m'), 1e2)} | {_f(r.get('time_s'))} |")
    if len(records) == 2 and all(r.get('line_deviation_m') is not None for r in records):
        diff = records[1]['line_deviation_m'] - records[0]['line_deviation_m']
        lines += ['', f'Line deviation with the lag minus without: {100 * diff:+.2f} cm '
                  '(goal: within 1 cm).']
    return '\n'.join(lines)
