"""match: two teams of robots on one simulated clock, each driving to random goals.

    experiment --out DIR --only match [--robots 10] [--set match_duration=60]

Every robot is a whole graph (agent, hwcomm, fake_odometry) in its own namespace
(``/team_a/robot1`` ...) with its own TF tree, all in lockstep with one clock driver
(:mod:`cambada_motion.tools.harness.clock`), so a team larger than the cores can carry still runs,
only slower, and no cycle is ever late. Each robot gets random goals from its own seeded
sequence: a new one when it has held the last for ``hold`` seconds, or after
``timeout``. Each robot's bag is measured goal by goal with the same metrics as the
moves (:func:`goal_metrics`). As the robots share nothing but the clock, a robot's figures
are those of the same robot driving alone: the experiment checks it for the first robot.
"""
from __future__ import annotations

import contextlib
import math
import os
import random
import time

import numpy as np

import msg_defs
from msg_defs.conversions import quaternion_to_yaw

from ...analysis.bagio import RunData, Series, read_run
from ...analysis.metrics import in_tolerance, run_metrics
from ..harness.launcher import NODES, RobotGraph
from ..harness.probe import Probe
from ..harness.recorder import BagRecorder

TEAMS = ('team_a', 'team_b')
#: The field the goals are drawn in (half sizes, m), and the distance of each goal from the
#: one before (m).
FIELD = (4.5, 3.0)
GOAL_DISTANCE = (0.5, 4.0)


def namespaces(robots: int) -> list[str]:
    """Robot k in team k % 2: /team_a/robot1, /team_b/robot1, /team_a/robot2, ..."""
    return [f'/{TEAMS[k % 2]}/robot{k // 2 + 1}' for k in range(robots)]


def start_pose(k: int) -> tuple[float, float, float]:
    """Team a on its half facing +x, team b on the other facing -x, 1.2 m apart."""
    side = -1.0 if k % 2 == 0 else 1.0
    row = k // 2
    return side * 3.0, -2.4 + 1.2 * row, 0.0 if side < 0 else math.pi


def goal_sequence(seed: int, k: int, start: tuple[float, float, float]):
    """Robot k's goals: random poses in FIELD, GOAL_DISTANCE from the one before."""
    rng = random.Random(1000 * seed + k)
    x, y, _ = start
    while True:
        d = rng.uniform(*GOAL_DISTANCE)
        a = rng.uniform(-math.pi, math.pi)
        gx, gy = x + d * math.cos(a), y + d * math.sin(a)
        if abs(gx) <= FIELD[0] and abs(gy) <= FIELD[1]:
            x, y = gx, gy
            yield gx, gy, rng.uniform(-math.pi, math.pi)


def _window(s: Series, t1: float) -> Series:
    keep = s.t < t1
    return Series(s.t[keep], {k: v[keep] for k, v in s.cols.items()})


def goal_metrics(run: RunData, lim, optimum) -> list[dict]:
    """:func:`run_metrics` of each goal of a run, on the data until the next goal."""
    out = []
    for i, goal in enumerate(run.goals):
        t1 = run.goals[i + 1][0] if i + 1 < len(run.goals) else math.inf
        part = RunData(truth=_window(run.truth, t1), odom=_window(run.odom, t1),
                       executed=_window(run.executed, t1),
                       predicted=_window(run.predicted, t1),
                       setpoints=_window(run.setpoints, t1), goals=run.goals[:i + 1])
        m = run_metrics(part, lim, optimum=optimum)
        m['t_goal'] = goal[0]
        out.append(m)
    return out


@contextlib.contextmanager
def team(out: str, domain: int, overrides_of, robots: int, params: str | None):
    """The robots' graphs, an observer probe per robot (one participant) with a recorder
    each, and the driver, started. Yields (driver, probes, bag paths)."""
    from ..harness.clock import LockstepDriver
    from .run import LOCKSTEP_OVERRIDES
    spaces = namespaces(robots)
    remaps = {n: tuple(f'{a}:={b}' for a, b in msg_defs.NAMESPACED_TF_REMAPS) for n in NODES}
    graphs = []
    parent = Probe('match', domain_id=domain, lockstep=True, topics=(), autostart=False)
    probes, recorders, bags = [], [], []
    try:
        for k, ns in enumerate(spaces):
            over = {n: {**overrides_of(k).get(n, {}), **LOCKSTEP_OVERRIDES} for n in NODES}
            graphs.append(RobotGraph(os.path.join(out, 'logs', 'match'), namespace=ns,
                                     domain_id=domain, overrides=over, remaps=remaps,
                                     params=params).start())
            probes.append(Probe(f'match_{k}', namespace=ns, parent=parent, lockstep=True,
                                topics=(msg_defs.GROUND_TRUTH,)))
        parent.start()
        driver = LockstepDriver(parent.node, [f'{ns}/{n}' for ns in spaces for n in NODES],
                                observers=[p.node for p in probes], stall=120.0)
        for k, p in enumerate(probes):
            bags.append(os.path.join(out, 'bags', f'match_{spaces[k].strip("/").replace("/", "_")}'))
            topics = [t for t in msg_defs.ALL_TOPICS if t not in (msg_defs.TF, msg_defs.TF_STATIC,
                                                                  msg_defs.DIAGNOSTICS)]
            recorders.append(BagRecorder(p.node, bags[-1], topics=topics,
                                         clock=lambda: driver.t_ns, ordered=True))
            recorders[-1].start()
            p.driver = driver
        driver.start(timeout=60.0 + 5.0 * robots)
        parent.driver = driver
        yield driver, probes, bags
        for r in recorders:
            r.close()
    finally:
        for p in probes:
            p.close()
        parent.close()
        for g in graphs:       # every robot's clock has stopped: all at once
            g.signal_all()
        for g in graphs:
            g.wait()


def play(driver, probes, goals, duration: float, hold: float, timeout: float) -> None:
    """Sends each robot its next goal when it has held the last for ``hold`` s (or after
    ``timeout``), checked every 0.1 s of simulated time, for ``duration`` s."""
    n_hold = max(1, int(round(hold * 100)))      # ground truth at 100 Hz
    state = [None] * len(probes)                 # (goal, sent at)
    end = driver.now() + duration
    while driver.now() < end - 1e-9:
        now = driver.now()
        for k, p in enumerate(probes):
            goal, sent = state[k] or (None, -math.inf)
            done = False
            if goal is not None:
                msgs = p.get(msg_defs.GROUND_TRUTH)[-n_hold:]
                if len(msgs) == n_hold and now - sent >= hold:
                    xs = [m.pose.pose.position.x for m in msgs]
                    ys = [m.pose.pose.position.y for m in msgs]
                    yaws = [quaternion_to_yaw(m.pose.pose.orientation) for m in msgs]
                    done = bool(in_tolerance(xs, ys, yaws, goal).all())
            if goal is None or done or now - sent >= timeout:
                goal = next(goals[k])
                p.send_goal(*goal, confirm=False)
                state[k] = (goal, now)
        driver.sleep(0.1)


def run_match(out: str, cfg: dict, domain: int, robots: int, duration: float,
              overrides_of, limits, optimum, params: str | None = None) -> dict:
    """The match: each robot's per-goal metrics and the run's speed."""
    wall0 = time.monotonic()
    with team(out, domain, overrides_of, robots, params) as (driver, probes, bags):
        driver.sleep(1.0)                       # first frames, feedback
        goals = [goal_sequence(int(cfg.get('match_seed', 0)), k, start_pose(k))
                 for k in range(robots)]
        play(driver, probes, goals, duration, cfg['hold'], cfg['timeout'])
        stats = driver.stats()
    stats['wall_s'] = time.monotonic() - wall0       # start, simulation and stop
    spaces = namespaces(robots)
    # each robot's goals measured in a process of its own (each goal's optimum is a solve)
    import concurrent.futures
    import multiprocessing
    with concurrent.futures.ProcessPoolExecutor(
            min(robots, os.cpu_count() or 1),
            mp_context=multiprocessing.get_context('spawn')) as pool:
        measured = list(pool.map(_measure, bags, spaces, [limits] * robots,
                                 [optimum] * robots))
    per_robot = [{'robot': ns, 'bag': os.path.relpath(bag, out), 'goals': goals}
                 for ns, bag, goals in zip(spaces, bags, measured)]
    return {'robots': per_robot, **stats}


def _measure(bag: str, namespace: str, limits, optimum) -> list[dict]:
    return goal_metrics(read_run(bag, namespace), limits, optimum)


def robot_summary(r: dict) -> dict:
    """A robot's figures over its goals: sent, reached, time / rest optimum (median and
    worst), largest line deviation, mean prediction error."""
    reached = [g for g in r['goals'] if g['time_to_goal_s'] is not None]
    # the last goal, not reached when the match ended, was still under way
    finished = len(r['goals']) - (1 if r['goals'] and r['goals'][-1]['time_to_goal_s'] is None
                                  else 0)
    ratios = [g['time_to_goal_s'] / g['rest_optimum_s'] for g in reached
              if g.get('rest_optimum_s')]
    return {'robot': r['robot'], 'goals': finished, 'reached': len(reached),
            'ratio_median': float(np.median(ratios)) if ratios else None,
            'ratio_max': max(ratios) if ratios else None,
            'line_max_m': max((g['max_line_deviation_m'] for g in reached), default=None),
            'prediction_mean_m': float(np.mean(pred)) if (pred := [
                g['prediction_error_m'] for g in reached
                if g.get('prediction_error_m') is not None]) else None}


def table(result: dict, alone: dict | None = None) -> str:
    """The match's per-robot table: goals finished (the last goal of a robot, still under
    way when the match ended, is not counted) and reached."""
    lines = [f"{len(result['robots'])} robots, {result['sim_seconds']:.1f} s simulated in "
             f"{result['wall_s']:.0f} s wall time (speed {result['sim_speed']:.3f}; "
             f"{result['sim_instants']} instants, {result['sim_rounds']} rounds).", '',
             '| robot | goals finished | reached | time / rest optimum, median (worst) | max line '
             'deviation | mean prediction error |', '|---|---|---|---|---|---|']
    for r in result['robots']:
        s = robot_summary(r)
        ratio = '-' if s['ratio_median'] is None else \
            f"{s['ratio_median']:.3f} ({s['ratio_max']:.3f})"
        line = '-' if s['line_max_m'] is None else f"{s['line_max_m'] * 100:.1f} cm"
        pred = '-' if s['prediction_mean_m'] is None else f"{s['prediction_mean_m'] * 1e3:.2f} mm"
        lines.append(f"| {s['robot']} | {s['goals']} | {s['reached']} | {ratio} | {line} | {pred} |")
    if alone is not None:
        same = alone['robots'][0]['goals'] == result['robots'][0]['goals']
        lines += ['', f"{alone['robots'][0]['robot']} driving alone (the same goals): "
                  + ('every figure identical to its figures in the match.' if same else
                     'its figures differ from those in the match.')]
    return '\n'.join(lines)
