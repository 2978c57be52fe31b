"""The benchmark's tables (markdown)."""
from __future__ import annotations

def _f(v, d=2):
    return '–' if v is None else f'{v:.{d}f}'


def report(res: dict) -> str:
    lines = ['## Core stages (µs per call, best of 5)', '', '| stage | µs |', '|---|---|']
    lines += [f'| {k} | {v:.2f} |' for k, v in res['core_us'].items()]
    lines += ['', '## Hops and latency (ms)', '',
              '| | ' + ' | '.join(res['executors']) + ' |',
              '|---|' + '---|' * len(res['executors'])]

    def row(label, get):
        lines.append(f'| {label} | ' + ' | '.join(get(e) for e in res['executors'].values())
                     + ' |')
    row('raw rclpy ping, median / p99', lambda e: f"{_f(e['raw_ping']['median_ms'], 3)} / "
        f"{_f(e['raw_ping']['p99_ms'], 3)}")
    for hop in next(iter(res['executors'].values()))['hops']:
        row(f'{hop}, median / p99 / worst p99', lambda e, h=hop: (
            f"{_f(e['hops'][h]['median_ms'], 3)} / {_f(e['hops'][h]['p99_ms'], 3)} / "
            f"{_f(e['hops'][h].get('worst_p99_ms'), 3)}"))
    row('**hop_ratio** (graph hop median / ping median)', lambda e: f"**{e['hop_ratio']:.2f}**")
    row('CPU of the three nodes, % of one core', lambda e: (
        f"{sum(n['cpu_percent'] for n in e['nodes'].values()):.1f} %"))
    for key, label in (('odom_to_can', ''), ('odom_to_can_fixed_rate', ', fixed-rate loop')):
        row(f'odometry step to CAN frame{label}, median / p99 / max', lambda e, k=key: (
            f"{_f(e[k]['median_ms'], 1)} / {_f(e[k]['p99_ms'], 1)} / "
            f"{_f(e[k]['max_ms'], 1)} (n={e[k]['count']})"))
    for hz in ('25 Hz', '50 Hz', '100 Hz'):
        row(f'hwcomm at {hz}: rate, jitter std / p99 / max', lambda e, h=hz: (
            f"{e['jitter'][h]['rate_hz']:.1f} Hz, {_f(e['jitter'][h]['jitter_std_ms'], 3)} / "
            f"{_f(e['jitter'][h]['jitter_p99_ms'], 3)} / {_f(e['jitter'][h]['jitter_max_ms'], 3)}"))
    for node in ('agent', 'hwcomm', 'fake_odometry'):
        row(f'{node}: CPU % of a core, RSS MiB', lambda e, n=node: (
            f"{e['nodes'][n]['cpu_percent']:.1f} %, {e['nodes'][n]['rss_mib']:.1f}"))
    lines += ['', f"Better executor: **{res['best_executor']}**; hop_ratio "
              f"{res['hop_ratio']:.2f}.", '', '## Highest sustained control rate '
              f"({res['best_executor']} executor)", '',
              '| node | period (ms) | rate (Hz) | overruns | sustained |', '|---|---|---|---|---|']
    for node, r in res['rates'].items():
        for s in r['sweep']:
            lines.append(f"| {node} | {s['period_s'] * 1e3:g} | {s['rate_hz']:.1f} | "
                         f"{s['overruns']} | {'yes' if s['sustained'] else 'no'} |")
    lines += ['', '; '.join(f"{n}: highest sustained {_f(r['highest_sustained_hz'], 0)} Hz"
                            for n, r in res['rates'].items())]
    return '\n'.join(lines)


def stages_report(core_us: dict) -> str:
    """The core stages alone, and what each fast path saves (its two rows side by side)."""
    lines = ['| stage | µs per call (best of 5) |', '|---|---|']
    lines += [f'| {k} | {v:.2f} |' for k, v in core_us.items()]
    pairs = [(k[:-len(', fast path')], v, core_us.get(k[:-len(', fast path')] + ', plain rclpy'))
             for k, v in core_us.items() if k.endswith(', fast path')]
    lines += ['', 'What each fast path saves per call (`cambada_motion/fastpaths.py`; '
              'plain rclpy − fast path, in this run):', '']
    lines += [f'- {name}: {plain - fast:.2f} µs ({plain:.2f} against {fast:.2f})'
              for name, fast, plain in pairs if plain is not None]
    return '\n'.join(lines)
