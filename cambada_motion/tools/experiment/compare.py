"""The same experiment on the simulated and on the wall clock, run by run.

    experiment --compare SIM_DIR WALL_DIR [WALL_DIR ...] [--results RESULTS.md]

The folders hold ``experiment`` runs (``metrics.json``) of the same settings, the first
with ``--clock sim`` and the others with ``--clock wall``. Each run present in both is
compared on its time to goal, its largest distance from the line and its prediction
error, against the bounds the simulated clock must keep to the wall clock's physics
(:data:`BOUNDS`). With two or more wall-clock folders, :func:`spread` also says how far the
wall clock agrees with itself, and how often the simulated run lies within the wall
clock's own range widened by the bounds.
"""
from __future__ import annotations

import json
import os

#: (key, bound, kind): time to goal within 2 %, line deviation within 0.3 cm, prediction
#: error within 0.1 mm.
BOUNDS = (('time_to_goal_s', 0.02, 'relative'), ('max_line_deviation_m', 0.003, 'absolute'),
          ('prediction_error_m', 0.0001, 'absolute'))


def time_to_within(bag: str, distance: float) -> float | None:
    """From a run's bag: the time from its (last) goal until the robot first came within
    ``distance`` of it, or None."""
    import numpy as np

    from ...analysis.bagio import read_run
    run = read_run(bag)
    t0, gx, gy, _ = run.goals[-1]
    tr = run.truth
    sel = tr.t >= t0
    near = np.where(np.hypot(tr['x'][sel] - gx, tr['y'][sel] - gy) < distance)[0]
    return float(tr.t[sel][near[0]] - t0) if len(near) else None


#: The distance of the second time column: where the two clocks' paths still agree, before
#: the last centimetres at creeping speed (docs/simulated-time.md).
NEAR = 0.05


def load(path: str) -> dict[str, dict]:
    with open(os.path.join(path, 'metrics.json')) as f:
        return {r['run']: r for r in json.load(f)}


def differences(sim: dict, wall: dict) -> dict[str, float | None]:
    """Per key of BOUNDS: the difference sim - wall (relative for the time), None where
    either run has no value (a goal not reached)."""
    out = {}
    for key, _, kind in BOUNDS:
        a, b = sim.get(key), wall.get(key)
        if a is None or b is None:
            out[key] = None if (a is None) != (b is None) else 0.0
        elif kind == 'relative':
            out[key] = (a - b) / b if b else 0.0
        else:
            out[key] = a - b
    return out


def within(diff: dict) -> bool:
    return all(d is not None and abs(d) <= bound for (key, bound, _), d in
               zip(BOUNDS, (diff[k] for k, _, _ in BOUNDS)))


def _in_range(v, values: list, bound: float, kind: str) -> bool:
    """``v`` within [min - bound, max + bound] of ``values`` (relative bounds scale with
    each end); a missing value only where one is missing."""
    if v is None or any(x is None for x in values):
        return (v is None) == any(x is None for x in values)
    lo, hi = min(values), max(values)
    if kind == 'relative':
        return lo * (1 - bound) <= v <= hi * (1 + bound)
    return lo - bound <= v <= hi + bound


def spread(sim_dir: str, wall_dirs: list[str]) -> str:
    """The wall clock against itself and the simulated runs against its range."""
    sim, walls = load(sim_dir), [load(d) for d in wall_dirs]
    runs = [r for r in sim if all(r in w for w in walls)
            and sim[r]['experiment'] != 'identification']
    pairs = sum(within(differences(walls[0][r], w[r])) for r in runs for w in walls[1:])
    inside = {key: sum(_in_range(sim[r].get(key), [w[r].get(key) for w in walls], bound, kind)
                       for r in runs) for key, bound, kind in BOUNDS}
    every = sum(all(_in_range(sim[r].get(key), [w[r].get(key) for w in walls], bound, kind)
                    for key, bound, kind in BOUNDS) for r in runs)
    n, k = len(runs), len(walls)
    return (f'The wall clock against itself ({k} runs of the experiment: '
            f'{", ".join(f"`{os.path.relpath(d)}`" for d in wall_dirs)}): '
            f'{pairs} of {n * (k - 1)} runs within every bound of the first. The simulated '
            f'run within the wall clock\'s range widened by the bounds: {every} of {n} in '
            f'every figure; time to goal {inside["time_to_goal_s"]}, line deviation '
            f'{inside["max_line_deviation_m"]}, prediction error '
            f'{inside["prediction_error_m"]} of {n}.')


def _v(v, scale, digits):
    return '-' if v is None else f'{v * scale:.{digits}f}'


def table(sim_dir: str, wall_dir: str) -> str:
    sim, wall = load(sim_dir), load(wall_dir)
    runs = [r for r in sim if r in wall and sim[r]['experiment'] != 'identification']
    rows = ['| run | time to goal, sim / wall (s) | Δ | time to 5 cm, sim / wall (s) | Δ | max '
            'line deviation, sim / wall (cm) | Δ (cm) | prediction error, sim / wall (mm) | '
            'Δ (mm) | within the bounds |', '|---|---|---|---|---|---|---|---|---|---|']
    good, near_ok = [], []
    for run in runs:
        a, b = sim[run], wall[run]
        d = differences(a, b)
        ok = within(d)
        good.append(ok)
        dt = d['time_to_goal_s']
        na = time_to_within(os.path.join(sim_dir, a['bag']), NEAR)
        nb = time_to_within(os.path.join(wall_dir, b['bag']), NEAR)
        dn = (na - nb) / nb if na is not None and nb else None
        near_ok.append(dn is not None and abs(dn) <= BOUNDS[0][1])
        rows.append(
            f"| {run} | {_v(a['time_to_goal_s'], 1, 2)} / {_v(b['time_to_goal_s'], 1, 2)} | "
            f"{'-' if dt is None else f'{dt * 100:+.1f} %'} | {_v(na, 1, 2)} / {_v(nb, 1, 2)} | "
            f"{'-' if dn is None else f'{dn * 100:+.1f} %'} | "
            f"{_v(a['max_line_deviation_m'], 100, 2)} / {_v(b['max_line_deviation_m'], 100, 2)} | "
            f"{_v(d['max_line_deviation_m'], 100, 2)} | "
            f"{_v(a['prediction_error_m'], 1e3, 3)} / {_v(b['prediction_error_m'], 1e3, 3)} | "
            f"{_v(d['prediction_error_m'], 1e3, 3)} | {'yes' if ok else 'no'} |")
    ident = [(r, sim[r], wall[r]) for r in sim if r in wall
             and sim[r]['experiment'] == 'identification']
    head = (f'{sum(good)} of {len(good)} runs within every bound (time to goal within 2 %, '
            'line deviation within 0.3 cm, prediction error within 0.1 mm) '
            f'of the same run on the wall clock; {sum(near_ok)} of {len(near_ok)} within 2 % '
            f'in the time to come within {NEAR * 100:.0f} cm of the goal. Simulated: '
            f'`{os.path.relpath(sim_dir)}`; wall: `{os.path.relpath(wall_dir)}`.')
    out = [head, ''] + rows
    if ident:
        worst = [max(abs(x['estimate_error_s']) for _, x, _ in ident),
                 max(abs(y['estimate_error_s']) for _, _, y in ident)]
        out += ['', f'Delay identification, {len(ident)} recordings: largest estimation '
                f'error {worst[0] * 1e3:.1f} ms simulated, {worst[1] * 1e3:.1f} ms on the wall '
                'clock.']
    return '\n'.join(out)
