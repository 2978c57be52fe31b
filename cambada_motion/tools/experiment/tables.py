"""The report's tables (markdown) from the runs' records: the runs, the timing runs, the
ablation, the moves and their repeats, robustness, identification, the simulated clock's
speed."""
from __future__ import annotations

import math
import statistics


def _f(v, scale=1.0, digits=2, unit=''):
    return '–' if v is None else f'{v * scale:.{digits}f}{unit}'


def _ratio(ttg, ref) -> str:
    """time to goal / a reference time, or a dash."""
    return '–' if ttg is None or not ref else f'{ttg / ref:.3f}'


def _row(r):
    note = ' (did not settle)' if r['time_to_goal_s'] is None else ''
    ttg = r['time_to_goal_s']
    return (f"| {r['run']}{note} | {r['strategy']} | {r['variant']} | {r['a_max']:g} | "
            f"{_f(ttg)} | {_ratio(ttg, r.get('rest_optimum_s'))} | "
            f"{_ratio(ttg, r.get('line_optimum_s'))} | "
            f"{_f(r['max_line_deviation_m'], 100, 1)} | {_f(r['rms_line_deviation_m'], 100, 1)} | "
            f"{_f(r['overshoot_m'], 100, 1)} | {_f(r['final_error_m'], 1000, 1)} | "
            f"{_f(r['final_error_rad'], 57.29577951308232, 2)} | "
            f"{_f(r['prediction_error_m'], 1000, 2)} |")


HEADER = ('| run | strategy | variant | a_max | time to goal (s) | time / rest optimum | '
          'time / line optimum | max dev (cm) | RMS dev (cm) | overshoot (cm) | '
          'final error (mm) | final error (°) | prediction error (mm) |\n|' + '---|' * 13)


def timing_table(records) -> list[str]:
    lines = ['| strategy | runs | arrived | time to goal, mean ± std (s) | rest optimum (s) | '
             'optimum (s) | paper (s) |',
             '|---|---|---|---|---|---|---|']
    paper = {'rotate_first': '3.62 ± 0.11', 'pid': '3.28 ± 0.16'}
    for strategy in ('rotate_first', 'pid'):
        rs = [r for r in records if r['experiment'] == 'timing' and r['strategy'] == strategy]
        if not rs:
            continue
        ts = [r['time_to_goal_s'] for r in rs if r['time_to_goal_s'] is not None]
        mean = statistics.mean(ts) if ts else None
        std = statistics.stdev(ts) if len(ts) > 1 else 0.0
        lines.append(f"| {strategy} | {len(rs)} | {len(ts)} | "
                     f"{_f(mean)} ± {_f(std if ts else None)} | {_f(rs[0].get('rest_optimum_s'))} | "
                     f"{_f(rs[0].get('optimum_s'))} | "
                     f"{paper[strategy]} |")
    return lines


def ablation_table(records) -> list[str]:
    lines = ['| variant | time to goal (s) | max dev (cm) | RMS dev (cm) | overshoot (cm) | '
             'prediction error (mm) | saturated cycles |', '|---|---|---|---|---|---|---|']
    for r in records:
        if r['experiment'] == 'ablation':
            lines.append(f"| {r['variant']} | {_f(r['time_to_goal_s'])} | "
                         f"{_f(r['max_line_deviation_m'], 100, 1)} | "
                         f"{_f(r['rms_line_deviation_m'], 100, 1)} | "
                         f"{_f(r['overshoot_m'], 100, 1)} | {_f(r['prediction_error_m'], 1000, 2)} | "
                         f"{r['saturated_fraction'] * 100:.0f} % |")
    return lines


def moves_table(records) -> list[str]:
    lines = ['| move | strategy | time to goal (s) | rest optimum (s) | time / rest optimum | '
             'line optimum (s) | time / line optimum | max dev (cm) | overshoot (cm) | '
             'saturated cycles | prediction error, mean / max (mm) |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in records:
        if r['experiment'] != 'moves':
            continue
        ttg = r['time_to_goal_s']
        lines.append(f"| {r['variant']} | {r['strategy']} | {_f(ttg)} | "
                     f"{_f(r.get('rest_optimum_s'))} | {_ratio(ttg, r.get('rest_optimum_s'))} | "
                     f"{_f(r.get('line_optimum_s'))} | {_ratio(ttg, r.get('line_optimum_s'))} | "
                     f"{_f(r['max_line_deviation_m'], 100, 1)} | "
                     f"{_f(r['overshoot_m'], 100, 1)} | {r['saturated_fraction'] * 100:.0f} % | "
                     f"{_f(r['prediction_error_m'], 1000, 2)} / "
                     f"{_f(r['prediction_error_max_m'], 1000, 2)} |")
    return lines


def _ratios(rs, key) -> list[float]:
    """Sorted time to goal / ``key`` of the runs ``rs`` (inf for a run that did not arrive)."""
    ref = rs[0].get(key)
    if not ref:
        return []
    return sorted(r['time_to_goal_s'] / ref if r['time_to_goal_s'] is not None else math.inf
                  for r in rs)


def moves_repeats_table(records) -> list[str]:
    """Repeated moves: per move and strategy the median and the worst of the runs against
    the rest optimum (the reference: a robot sent to a pose stops on it), then against the
    line optimum (the lower bound), the worst line deviation and overshoot."""
    groups: dict = {}
    for r in records:
        if r['experiment'] == 'moves':
            groups.setdefault((r['variant'], r['strategy']), []).append(r)
    lines = ['| move | strategy | runs | time to goal, median / worst (s) | time / rest '
             'optimum, median / worst | runs within 1.05 of it | time / line optimum, '
             'median / worst | max dev, worst (cm) | overshoot, worst (cm) | fastest by median |',
             '|---|---|---|---|---|---|---|---|---|---|']
    medians: dict = {}
    for (variant, strategy), rs in groups.items():
        t = sorted(r['time_to_goal_s'] if r['time_to_goal_s'] is not None else math.inf
                   for r in rs)
        medians[(variant, strategy)] = t[len(t) // 2]
    for (variant, strategy), rs in groups.items():
        t = sorted(r['time_to_goal_s'] if r['time_to_goal_s'] is not None else math.inf
                   for r in rs)
        qr, ql = _ratios(rs, 'rest_optimum_s'), _ratios(rs, 'line_optimum_s')
        vs_rest = (f"{qr[len(qr) // 2]:.3f} / {qr[-1]:.3f} | {sum(1 for x in qr if x <= 1.05)}"
                   if qr else '– | –')
        vs_line = f"{ql[len(ql) // 2]:.3f} / {ql[-1]:.3f}" if ql else '–'
        best = min(m for (v, _), m in medians.items() if v == variant)
        lines.append(f"| {variant} | {strategy} | {len(rs)} | {t[len(t) // 2]:.2f} / "
                     f"{t[-1]:.2f} | {vs_rest} | {vs_line} | "
                     f"{max(r['max_line_deviation_m'] for r in rs) * 100:.1f} | "
                     f"{max(r['overshoot_m'] for r in rs) * 100:.2f} | "
                     f"{'yes' if medians[(variant, strategy)] <= best else ''} |")
    return lines


def moves_summary(records) -> list[str]:
    """Per strategy, over its runs: time against the rest optimum (within 1.05×, its
    range), against the line optimum, within 1 cm of the line, overshoot under 5 mm."""
    out = []
    for strategy in dict.fromkeys(r['strategy'] for r in records if r['experiment'] == 'moves'):
        rs = [r for r in records if r['experiment'] == 'moves' and r['strategy'] == strategy]
        arrived = [r for r in rs if r['time_to_goal_s']]
        rest = [r['time_to_goal_s'] / r['rest_optimum_s'] for r in arrived
                if r.get('rest_optimum_s')]
        line = [r['time_to_goal_s'] / r['line_optimum_s'] for r in arrived]
        straight = sum(1 for r in rs if r['max_line_deviation_m'] <= 0.01)
        tidy = sum(1 for r in rs if r['overshoot_m'] < 0.005)
        vs_rest = (f'{sum(1 for q in rest if q <= 1.05)}/{len(rs)} runs within 1.05× the rest '
                   f'optimum ({min(rest):.3f}–{max(rest):.3f}× it)') if rest else \
            f'{len(arrived)}/{len(rs)} runs arrived'
        vs_line = f'{min(line):.2f}–{max(line):.2f}× the line optimum' if line else ''
        out.append(f'{strategy}: {vs_rest}, {vs_line}, {straight}/{len(rs)} within 1 cm of '
                   f'the line, {tidy}/{len(rs)} with overshoot under 5 mm')
    return out


#: The goals of a run under a robustness condition, per strategy: (time / reference, worst
#: and median; line deviation, m; overshoot, m; final error, m and rad). None: no goal.
ROBUSTNESS_GOALS = {
    'time_optimal': (1.10, 1.05, 0.02, 0.01, 0.01, math.radians(1.0)),
    'pid': (None, None, 0.03, 0.01, 0.01, None),
}


def _reference(r) -> float | None:
    """The time a run is measured against: the rest optimum, or the bound of its
    condition where that is larger (a floor that transmits less than a_max)."""
    refs = [r.get('rest_optimum_s'), r.get('condition_rest_optimum_s')]
    refs = [x for x in refs if x]
    return max(refs) if refs else None


def robustness_misses(r) -> list[str]:
    """The goals a robustness run missed (ROBUSTNESS_GOALS), each with its figure."""
    goals = ROBUSTNESS_GOALS.get(r['strategy'])
    if goals is None:
        return []
    worst, _, dev, over, err, err_yaw = goals
    ttg, ref = r['time_to_goal_s'], _reference(r)
    if ttg is None:
        return ['did not arrive']
    out = []
    if worst is not None and ref and ttg / ref > worst:
        out.append(f'time {ttg / ref:.3f}x')
    if r['max_line_deviation_m'] > dev:
        out.append(f"line {r['max_line_deviation_m'] * 100:.1f} cm")
    if r['overshoot_m'] > over:
        out.append(f"overshoot {r['overshoot_m'] * 100:.1f} cm")
    if r['final_error_m'] > err:
        out.append(f"final {r['final_error_m'] * 1000:.1f} mm")
    if err_yaw is not None and r['final_error_rad'] > err_yaw:
        out.append(f"final {math.degrees(r['final_error_rad']):.2f} deg")
    return out


def robustness_table(records) -> list[str]:
    """Per condition and strategy over its moves and seeds: arrivals, time against the
    reference (median / worst), the worst line deviation, overshoot and final errors, and
    how many runs met every goal of ROBUSTNESS_GOALS."""
    groups: dict = {}
    for r in records:
        if r['experiment'] == 'robustness':
            groups.setdefault((r['variant'].split(':')[0], r['strategy']), []).append(r)
    lines = ['| condition | strategy | runs | arrived | time / reference, median / worst | '
             'max dev, worst (cm) | overshoot, worst (cm) | final error, worst (mm / °) | '
             'runs meeting every goal |', '|---|---|---|---|---|---|---|---|---|']
    for (cond, strategy), rs in groups.items():
        arrived = [r for r in rs if r['time_to_goal_s'] is not None]
        q = sorted(r['time_to_goal_s'] / _reference(r) for r in arrived if _reference(r))
        ratio = f'{q[len(q) // 2]:.3f} / {q[-1]:.3f}' if q else '–'
        good = sum(1 for r in rs if not robustness_misses(r))
        lines.append(f"| {cond} | {strategy} | {len(rs)} | {len(arrived)} | {ratio} | "
                     f"{max(r['max_line_deviation_m'] for r in rs) * 100:.1f} | "
                     f"{max(r['overshoot_m'] for r in rs) * 100:.1f} | "
                     f"{max(r['final_error_m'] for r in rs) * 1000:.1f} / "
                     f"{max(math.degrees(r['final_error_rad']) for r in rs):.2f} | "
                     f"{good}/{len(rs)} |")
    return lines


def identification_table(records) -> list[str]:
    lines = ['| true delay (ms) | actuation + sensing (ms) | estimate (ms) | 95 % interval (ms) '
             '| error (ms) | transport (ms) | residual (cm) |', '|---|---|---|---|---|---|---|']
    for r in records:
        lines.append(f"| {r['delay_s'] * 1e3:.1f} | {r['actuation_delay_s'] * 1e3:.0f} + "
                     f"{r['sensing_delay_s'] * 1e3:.0f} | {r['estimate_delay_s'] * 1e3:.1f} | "
                     f"[{r['estimate_ci_low_s'] * 1e3:.1f}, {r['estimate_ci_high_s'] * 1e3:.1f}] | "
                     f"{r['estimate_error_s'] * 1e3:+.1f} | {r['transport_latency_s'] * 1e3:.1f} | "
                     f"{r['estimate_residual'] * 100:.2f} |")
    return lines


def _ms_per_round(r: dict) -> float:
    """A run's wall time between its start and its stop, per round (ms)."""
    return (r['wall_s'] - r['wall_startup_s'] - r['wall_stop_s']) / r['sim_rounds'] * 1e3


def speed_section(records: list[dict]) -> list[str]:
    """The simulated clock's speed per run (simulated s per wall s), with its instants and
    rounds (docs/simulated-time.md); nothing for wall-clock runs."""
    rs = [r for r in records if r.get('sim_speed')]
    if not rs:
        return []
    speeds = [r['sim_speed'] for r in rs]
    md = ['## Simulated time — the speed of each run', '',
          f'Simulated seconds per wall second, from the clock driver\'s start to the end of '
          f'the run (the processes\' start and stop not included): median '
          f'{statistics.median(speeds):.2f}, range {min(speeds):.2f}–{max(speeds):.2f}.', '']
    timed = [r for r in rs if r.get('wall_s') and r.get('sim_rounds')]
    if timed:     # where a run's wall time goes: its start, its rounds, its stop
        def med(f):
            return statistics.median(f(r) for r in timed)
        md += [f"Medians: a run {med(lambda r: r['wall_s']):.1f} s of wall time, of which "
               f"{med(lambda r: r['wall_startup_s']):.1f} s its start (processes, discovery, "
               f"the optimiser's warm-up) and {med(lambda r: r['wall_stop_s']):.1f} s its "
               f"stop; {med(lambda r: r['sim_rounds'] / max(1, r['sim_instants'])):.1f} "
               f"rounds per instant, {med(_ms_per_round):.1f} ms of wall time per round.", '']
    md += ['| run | simulated s | speed | instants | rounds | rounds per instant |',
          '|---|---|---|---|---|---|']
    for r in rs:
        md.append(f"| {r['run']} | {r['sim_seconds']:.2f} | {r['sim_speed']:.2f} | "
                  f"{r['sim_instants']} | {r['sim_rounds']} | "
                  f"{r['sim_rounds'] / max(1, r['sim_instants']):.2f} |")
    return md + ['']
