"""The ``adaptation`` experiment (``experiment --only adaptation``): the agent measures its
own delay while it drives (core/online_delay.py) against a simulated robot whose delay is
not the configured one.

The camera stamps on receipt (``stamp_mode: receive``, the agent ``use_odom_stamps:
false``), so the predictor depends on the delay it is given: the configured 0.165 s
(0.045 + 0.12). Runs, each one graph driving random goals 1-3 m away with random headings
(the same seeded sequence in every run):

- ``matched``: robot 0.165 s, ``monitor``: the reference figures;
- ``slow_monitor`` / ``slow_adapt``: robot 0.200 s;
- ``fast_monitor`` / ``fast_adapt``: robot 0.120 s;
- ``live``: ``adapt``, robot 0.165 s, changed to 0.200 s while driving (fake_odometry's
  ``sensing_delay`` set at run time), then the robot stands still for ``--standstill``
  seconds: the estimate must not move.

Measured from the agent's diagnostics (1 Hz) and the true pose: the driving time until
the estimate is within 3 ms of the truth and stays there; the prediction error (the
predicted pose against the true pose at the instant it was predicted for) and the
deviation from each goal's straight line, over the second half of each run.
"""
from __future__ import annotations

import bisect
import json
import math
import os
import random
import time

from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import msg_defs
from msg_defs.conversions import to_sec

from ..drills.harness import Drill, DrillResult
from ..harness.goals import random_goal
from ..harness.launcher import robot

TOLERANCE = 0.003       # s: "within 3 ms"
CAMERA = {'stamp_mode': 'receive'}


def _runs(true_fast: float, true_slow: float, matched: float, d_a: float):
    s = lambda total: round(total - d_a, 6)      # noqa: E731  the robot's sensing part
    return [('matched', 'monitor', s(matched), None),
            ('slow_monitor', 'monitor', s(true_slow), None),
            ('slow_adapt', 'adapt', s(true_slow), None),
            ('fast_monitor', 'monitor', s(true_fast), None),
            ('fast_adapt', 'adapt', s(true_fast), None),
            ('live', 'adapt', s(matched), s(true_slow))]


class Run:
    def __init__(self, d: Drill, seed: int):
        self.d, self.p = d, d.probe
        self.rng = random.Random(seed)
        self.t0 = time.monotonic()
        self.goals: list[tuple[float, tuple, tuple]] = []    # (t start, start, goal)
        self.driving = 0.0

    def drive(self, seconds: float) -> None:
        """Random goals for ``seconds`` of driving."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            x, y = self.d.pose()
            g = random_goal(self.rng, x, y)
            t = self.d.now()
            self.p.send_goal(*g, timeout=5.0)
            self.goals.append((t, (x, y), g))
            self.d.reaches(g, timeout=8.0, tol=0.03)

    def series(self, since_mono: float = 0.0) -> list[dict]:
        """The agent's estimate, once a second: (s since the run began, values)."""
        out = []
        for t, st in self.p.diagnostics('agent', since=since_mono):
            v = {kv.key: kv.value for kv in st.values}
            est = v.get('estimated_delay_s') or ''
            out.append({'t': t - self.t0, 'estimate': float(est) if est else None,
                        'ci': float(v['estimated_delay_ci_s']) if v.get('estimated_delay_ci_s')
                        else None, 'state': v.get('delay_estimate_state'),
                        'in_use': float(v.get('delay_in_use_s') or 'nan')})
        return out

    def errors(self, t_from: float) -> dict:
        """Prediction error and line deviation after ``t_from`` (node clock, s)."""
        truth = self.p.get(msg_defs.GROUND_TRUTH)
        ts = [to_sec(m.header.stamp) for m in truth]

        def at(t):
            k = bisect.bisect_left(ts, t)
            if k <= 0 or k >= len(ts):
                return None
            a, b = truth[k - 1].pose.pose.position, truth[k].pose.pose.position
            f = (t - ts[k - 1]) / max(ts[k] - ts[k - 1], 1e-9)
            return a.x + f * (b.x - a.x), a.y + f * (b.y - a.y)
        pred = []
        for m in self.p.get(msg_defs.PREDICTED_POSE):
            t = to_sec(m.header.stamp)
            q = at(t)
            if t >= t_from and q is not None:
                pred.append(math.dist(q, (m.pose.position.x, m.pose.position.y)))
        devs = []
        for (t, s, g), nxt in zip(self.goals, self.goals[1:] + [(math.inf, None, None)]):
            if t < t_from:
                continue
            seg = [(m.pose.pose.position.x, m.pose.pose.position.y) for m, tm in zip(truth, ts)
                   if t <= tm < nxt[0]]
            length = math.dist(s, g[:2])
            if seg and length > 0.5:
                ux, uy = (g[0] - s[0]) / length, (g[1] - s[1]) / length
                devs.append(max(abs(-(px - s[0]) * uy + (py - s[1]) * ux) for px, py in seg))
        return {'prediction_error_mean_m': sum(pred) / len(pred) if pred else None,
                'prediction_error_max_m': max(pred) if pred else None,
                'line_deviation_mean_m': sum(devs) / len(devs) if devs else None,
                'goals': len(devs)}


def _settle_time(series, truth: float) -> float | None:
    """The first time after which every estimate is within TOLERANCE of ``truth``."""
    ok_from = None
    for s in series:
        good = s['estimate'] is not None and abs(s['estimate'] - truth) <= TOLERANCE
        if good and ok_from is None:
            ok_from = s['t']
        elif not good:
            ok_from = None
    return ok_from


def run_one(name, mode, sensing, change_to, base, domain, seconds, standstill, seed,
            params: str | None = None):
    r = robot(params)
    ov = {'fake_odometry': dict(CAMERA, sensing_delay=sensing),
          'agent': {'delay_estimation': mode, 'use_odom_stamps': False}}
    res = DrillResult(name, f'{mode}, robot delay {r.actuation_delay + sensing:.3f} s')
    rec = {'run': name, 'mode': mode, 'configured_s': r.delay,
           'true_s': r.actuation_delay + sensing}
    with Drill(res, base, domain, overrides=ov, params=params) as d:
        run = Run(d, seed)
        if change_to is None:
            run.drive(seconds)
            rec['settle_s'] = _settle_time(run.series(), rec['true_s'])
            rec.update(run.errors(d.now() - seconds / 2))
        else:
            run.drive(seconds / 2)
            rec['settle_s'] = _settle_time(run.series(), rec['true_s'])
            client = AsyncParameterClient(d.probe.node, 'fake_odometry')
            client.wait_for_services(timeout_sec=5.0)
            fut = client.set_parameters([Parameter('sensing_delay', value=change_to)])
            d.probe.wait_for(fut.done, 5.0)
            rec['changed_to_s'] = r.actuation_delay + change_to
            t_change, mono_change = d.now(), time.monotonic()
            rec['change_accepted'] = bool(fut.done() and fut.result().results[0].successful)
            run.drive(seconds / 2)
            after = run.series(mono_change)
            rec['settle_after_change_s'] = (lambda s: None if s is None else s - (
                mono_change - run.t0))(_settle_time(after, rec['changed_to_s']))
            rec.update(run.errors(t_change + seconds / 4))
            # standing still: the estimate frozen
            mono_still = time.monotonic()
            d.probe.wait_for(lambda: time.monotonic() > mono_still + standstill, standstill + 5)
            still = [s['estimate'] for s in run.series(mono_still) if s['estimate'] is not None]
            rec['standstill_s'] = standstill
            rec['standstill_drift_s'] = max(still) - min(still) if still else None
        rec['series'] = run.series()
    rec['exit_codes'] = res.exit_codes
    return rec


def run(out: str, domain0: int, seconds: float = 40.0, standstill: float = 60.0,
        seed: int = 7, params: str | None = None) -> list[dict]:
    """``params``: the robot's params file (None: the installed config)."""
    r = robot(params)
    os.makedirs(out, exist_ok=True)
    records = []
    for k, (name, mode, sensing, change_to) in enumerate(
            _runs(0.120, 0.200, r.delay, r.actuation_delay)):
        t = time.monotonic()
        rec = run_one(name, mode, sensing, change_to, out, (domain0 + k) % 100 + 1, seconds,
                      standstill, seed, params)
        records.append(rec)
        print(f"[adaptation] {name}: settle {_f(rec.get('settle_s'))} s, prediction error "
              f"{_f(rec.get('prediction_error_mean_m'), 1e3)} mm, line deviation "
              f"{_f(rec.get('line_deviation_mean_m'), 1e2)} cm ({time.monotonic() - t:.0f} s)",
              flush=True)
    with open(os.path.join(out, 'adaptation.json'), 'w') as f:
        json.dump(records, f, indent=1)
    plot(out, records)
    return records


def _f(v, scale=1.0, digits=2) -> str:
    return '–' if v is None else f'{v * scale:.{digits}f}'


def plot(out: str, records) -> str:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 1, figsize=(9, 4.5))
    for rec in records:
        s = [x for x in rec['series'] if x['estimate'] is not None]
        ax.plot([x['t'] for x in s], [1e3 * x['estimate'] for x in s], '.-', label=rec['run'])
        if rec['mode'] == 'adapt':
            ax.plot([x['t'] for x in rec['series']], [1e3 * x['in_use'] for x in rec['series']],
                    ':', color=ax.lines[-1].get_color())
    for v in sorted({rec['true_s'] for rec in records} | {rec.get('changed_to_s')
                                                          for rec in records} - {None}):
        ax.axhline(1e3 * v, color='grey', lw=0.6, ls='--')
    ax.set_xlabel('time since the graph started, s')
    ax.set_ylabel('estimated whole delay, ms (dotted: in use)')
    ax.set_title('Online delay estimate against the true delay (dashed)')
    ax.legend(fontsize=7)
    path = os.path.join(out, 'adaptation.png')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table(records) -> str:
    ref = next((r for r in records if r['run'] == 'matched'), None)
    lines = ['Configured delay 0.165 s (0.045 + 0.12); the camera stamps on receipt. '
             '"settle" = driving time until the estimate stays within 3 ms of the truth; '
             'errors over the second half of each run (after the change for `live`).', '',
             '| run | mode | true delay (ms) | final estimate (ms) | settle (s) | prediction '
             'error, mean (mm) | line deviation, mean of goals (cm) | goals |',
             '|---|---|---|---|---|---|---|---|']
    for r in records:
        est = [x['estimate'] for x in r['series'] if x['estimate'] is not None]
        true = r.get('changed_to_s') or r['true_s']
        settle = r.get('settle_after_change_s') if 'changed_to_s' in r else r.get('settle_s')
        was = '' if 'changed_to_s' not in r else f" (from {1e3 * r['true_s']:.0f})"
        lines.append(f"| {r['run']} | {r['mode']} | {1e3 * true:.0f}{was} | "
                     f"{_f(est[-1] if est else None, 1e3, 1)} | {_f(settle, 1, 0)} | "
                     f"{_f(r.get('prediction_error_mean_m'), 1e3)} | "
                     f"{_f(r.get('line_deviation_mean_m'), 1e2)} | {r.get('goals')} |")
    live = next((r for r in records if 'standstill_drift_s' in r), None)
    if live is not None:
        lines += ['', f"Standing still for {live['standstill_s']:g} s after the live run: the "
                  f"estimate moved by {_f(live['standstill_drift_s'], 1e3, 2)} ms."]
    if ref is not None:
        lines += [f"Matched reference: prediction error {_f(ref.get('prediction_error_mean_m'), 1e3)}"
                  f" mm, line deviation {_f(ref.get('line_deviation_mean_m'), 1e2)} cm."]
    return '\n'.join(lines)
