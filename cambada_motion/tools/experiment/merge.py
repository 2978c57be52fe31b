"""``experiment --merge``: the runs of finished ``--out`` folders gathered into one, for a
batch of seeds split over several runs of the command (``robustness_first_seed``).

On the simulated clock a run gives the same numbers however it is batched, so the
folders' runs together are the batch run at once. Their settings must agree except in
the keys that choose runs (SELECTING). A run held by two folders must have the same
figures in both (WALL aside), else the merge stops: it is the check that the clock was
exact. A run made alone for its seed (no ``_r<seed>`` in its name) takes that suffix
when the merged folder holds several seeds.
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil

from .spec import save_settings, saved_settings

#: settings that choose which runs a folder holds; every other one must agree
SELECTING = ('robustness_repeats', 'robustness_first_seed', 'robustness_strategies',
             'robustness_conditions', 'moves', 'moves_strategies', 'moves_repeats')
#: figures of a run measured on the wall clock: they differ from one batch to another
WALL = ('wall_s', 'wall_startup_s', 'wall_stop_s', 'sim_speed')
_SEED = re.compile(r'_r\d+$')


def _same(a, b) -> bool:
    """Two figures equal (floats to 1e-12, as JSON gives them back)."""
    if isinstance(a, float) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12)
    return a == b


def differing(a: dict, b: dict) -> list[str]:
    """The figures in which two records of one run differ (WALL aside)."""
    return sorted(k for k in set(a) | set(b)
                  if k not in WALL and k != 'bag' and not _same(a.get(k), b.get(k)))


def merged_settings(sources: list[str]) -> dict:
    """The settings of the merged folder: the first folder's, with SELECTING widened to
    what the folders hold together; SystemExit if the others differ elsewhere."""
    found = [(d, saved_settings(d)) for d in sources]
    for d, s in found:
        if s is None:
            raise SystemExit(f'--merge: {d} has no settings.json')
    first, base = found[0]
    for d, s in found[1:]:
        diff = sorted(k for k in set(base) | set(s)
                      if k not in SELECTING and base.get(k) != s.get(k))
        if diff:
            raise SystemExit(f'--merge: {d} differs from {first} in {", ".join(diff)}')
    if base.get('clock') != 'sim':
        raise SystemExit(f'--merge: {first} ran on the {base.get("clock")} clock; only '
                         'simulated-clock runs are the same however they are batched')
    out = dict(base)
    for key in ('robustness_strategies', 'moves_strategies', 'robustness_conditions'):
        parts = [str(s.get(key, '')) for _, s in found]
        names = list(dict.fromkeys(n for p in parts for n in p.split(',') if n))
        out[key] = '' if key == 'robustness_conditions' and '' in parts else ','.join(names)
    out['merged_from'] = ','.join(os.path.relpath(d) for d in sources)
    return out


def merge(out: str, sources: list[str]) -> tuple[list[dict], dict]:
    """Copy the runs of ``sources`` (metrics, bags, logs) into ``out``; return its records
    and settings (also written there)."""
    if os.path.exists(os.path.join(out, 'bags')):
        raise SystemExit(f'{out} already holds results; choose a new --out')
    cfg = merged_settings(sources)
    loaded = []
    for d in sources:
        with open(os.path.join(d, 'metrics.json')) as f:
            loaded.append((d, json.load(f)))
    seeds = {r.get('seed', 0) for _, rs in loaded for r in rs if r['experiment'] == 'robustness'}
    records: dict[str, tuple[str, dict, dict]] = {}     # name -> (folder, its record, ours)
    twice = 0
    for d, rs in loaded:
        for r in rs:
            name = r['run']
            if len(seeds) > 1 and not _SEED.search(name) and r['experiment'] == 'robustness':
                name = f"{name}_r{r.get('seed', 0)}"
            if name in records:
                diff = differing(records[name][2], dict(r, run=name))
                if diff:
                    raise SystemExit(f'--merge: {name} differs between {records[name][0]} and '
                                     f'{d} in {", ".join(diff)}: not an exact clock')
                twice += 1
                continue
            records[name] = (d, r, dict(r, run=name, bag=os.path.join('bags', name)))
    os.makedirs(out, exist_ok=True)
    for name, (d, old, _) in records.items():
        shutil.copytree(os.path.join(d, old['bag']), os.path.join(out, 'bags', name))
        logs = os.path.join(d, 'logs', old['run'])
        if os.path.isdir(logs):
            shutil.copytree(logs, os.path.join(out, 'logs', name))
    result = [r for _, _, r in records.values()]
    if seeds:
        cfg['robustness_repeats'], cfg['robustness_first_seed'] = len(seeds), min(seeds)
    print(f'--merge: {twice} runs held by two folders gave the same figures in both',
          flush=True)
    save_settings(out, cfg)
    with open(os.path.join(out, 'metrics.json'), 'w') as f:
        json.dump(result, f, indent=1)
    return result, cfg
