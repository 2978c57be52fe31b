"""How the experiment runs: one run's graph on either clock, recorded to a bag
(:func:`recorded_graph`), one run executed and measured (:func:`execute`), and the runs of
an experiment, several at once on the simulated clock (:func:`run_all`)."""
from __future__ import annotations

import contextlib
import json
import math
import os
import random
import time

import numpy as np

import msg_defs
from msg_defs.conversions import quaternion_to_yaw

from ...analysis.bagio import read_delay_series, read_run
from ...analysis.metrics import in_tolerance, run_metrics
from ...core.delay_estimation import estimate_delay, excitation
from ..harness.domains import held_domain
from ..harness.goals import random_goal
from ..harness.launcher import NODES, RobotGraph
from ..harness.probe import Probe
from ..harness.recorder import BagRecorder
from .spec import RunSpec, limits_of, optimum_of


CLOCKS = ('sim', 'wall')
#: What --clock sim adds to every node's parameters (docs/simulated-time.md).
LOCKSTEP_OVERRIDES = {'use_sim_time': True, 'lockstep': True}
#: The topics the experiment's probe keeps.
PROBE_TOPICS = (msg_defs.GROUND_TRUTH, msg_defs.CMD_VEL_EXECUTED, msg_defs.ODOM,
                msg_defs.PREDICTED_POSE, msg_defs.DIAGNOSTICS)


@contextlib.contextmanager
def recorded_graph(spec: RunSpec, out: str, domain: int, nodes=NODES,
                   params: str | None = None, clock: str = 'wall'):
    """Starts the run's nodes and a probe, waits until they talk, records a bag.

    Yields (probe, bag path, exit codes: filled once the graph has stopped). ``clock``
    sim: the nodes in lockstep with a clock driver on the probe (:func:`lockstep_graph`)."""
    if clock == 'sim':
        with lockstep_graph(spec, out, domain, nodes, params) as got:
            yield got
        return
    bag = os.path.join(out, 'bags', spec.label)
    graph = RobotGraph(os.path.join(out, 'logs', spec.label), domain_id=domain,
                       params=params,
                       overrides=spec.overrides, nodes=tuple(nodes)).start()
    probe = Probe('experiment', domain_id=domain, topics=PROBE_TOPICS)
    codes: dict = {}
    agent = 'agent' in nodes
    try:
        node = probe.node
        up = probe.wait_for(lambda: probe.last(msg_defs.ODOM) and probe.last(msg_defs.CMD_VEL_EXECUTED)
                            and probe.last(msg_defs.GROUND_TRUTH)
                            and (not agent or (probe.goal_subscribed()
                                               and node.count_publishers(msg_defs.CMD_VEL.name) > 0
                                               and node.count_publishers(msg_defs.MOTION_PLAN.name) > 0))
                            and node.count_subscribers(msg_defs.CMD_VEL.name) > 0
                            and node.count_subscribers(msg_defs.MOTION_PLAN.name) > 0, 30.0)
        if not up:
            raise RuntimeError(f'{spec.label}: the nodes did not come up (logs: {graph.log_dir})')
        recorder = BagRecorder(node, bag)
        recorder.start()
        full = node.resolve_topic_name
        if not probe.wait_for(lambda: recorder.counts[full(msg_defs.GROUND_TRUTH.name)] > 3
                              and recorder.counts[full(msg_defs.CMD_VEL_EXECUTED.name)] > 3
                              and (not agent or node.count_subscribers(msg_defs.GOAL_POSE.name) >= 2),
                              10.0):
            raise RuntimeError(f'{spec.label}: the recorder saw no messages')

        period = float(spec.overrides.get('hwcomm', {}).get('cycle_period', 0.01))

        def steady() -> bool:
            """hwcomm's feedback has arrived every cycle for the last 0.3 s (no gap of
            three periods): the graph is past its discovery stalls."""
            ts = [t for t, _ in probe.received(msg_defs.CMD_VEL_EXECUTED)]
            now = time.monotonic()
            recent = [t for t in ts if t >= now - 0.3]
            return len(recent) >= 0.15 / period and all(
                b - a < 3.0 * period for a, b in zip(recent, recent[1:]))
        if not probe.wait_for(lambda: recorder.matched() and steady(), 10.0):
            raise RuntimeError(f'{spec.label}: the graph did not settle (logs: {graph.log_dir})')
        # time_optimal's optimiser warms up in its own process (about a second of CPU at
        # the agent's start): a goal sent meanwhile would be measured against that load
        if agent and not probe.wait_for(lambda: probe.diagnostic('agent', 'plan_optimizer_state')
                                        in ('ready', 'failed')
                                        or probe.diagnostic('agent', 'plan_optimizer') == 'off',
                                        15.0):
            raise RuntimeError(f'{spec.label}: the agent reported no plan optimizer state')
        yield probe, bag, codes
        recorder.close()
    finally:
        probe.close()
        codes.update(graph.stop())


@contextlib.contextmanager
def lockstep_graph(spec: RunSpec, out: str, domain: int, nodes=NODES,
                   params: str | None = None):
    """recorded_graph on the simulated clock: the nodes with :data:`LOCKSTEP_OVERRIDES`,
    the probe and the recorder subscribed before the clock starts (they see every message
    from t = 0), the driver started once everything is connected, and a second of
    simulated time for the graph to settle (the first camera frames, the executed-command
    feedback). The driver's figures (:meth:`LockstepDriver.stats`) and the wall time of
    the start (processes, discovery, the optimiser's warm-up) and of the stop are left in
    ``probe.sim_stats``."""
    from ..harness.clock import LockstepDriver
    t_spawn = time.monotonic()
    bag = os.path.join(out, 'bags', spec.label)
    overrides = {n: {**spec.overrides.get(n, {}), **LOCKSTEP_OVERRIDES} for n in nodes}
    graph = RobotGraph(os.path.join(out, 'logs', spec.label), domain_id=domain,
                       params=params, overrides=overrides, nodes=tuple(nodes)).start()
    # the run needs these typed (the recorder keeps everything): the harness's work
    # limits the simulation's speed
    probe = Probe('experiment', domain_id=domain, lockstep=True,
                  topics=(msg_defs.GROUND_TRUTH, msg_defs.PREDICTED_POSE))
    codes: dict = {}
    try:
        driver = LockstepDriver(probe.node, [f'/{n}' for n in nodes])
        recorder = BagRecorder(probe.node, bag, clock=lambda: driver.t_ns, ordered=True)
        recorder.start()
        driver.start()
        started = time.monotonic() - t_spawn      # processes, discovery, warm-up
        probe.driver = driver
        probe.sleep(1.0)
        if not recorder.counts.get(probe.node.resolve_topic_name(msg_defs.CMD_VEL_EXECUTED.name)) \
                or not probe.last(msg_defs.GROUND_TRUTH):
            raise RuntimeError(f'{spec.label}: no feedback after 1 s of simulated time '
                               f'(logs: {graph.log_dir})')
        yield probe, bag, codes
        probe.sim_stats = dict(driver.stats(), wall_startup_s=started)
        recorder.close()
    finally:
        probe.close()
        t_stop = time.monotonic()
        codes.update(graph.stop(together=True))
        if hasattr(probe, 'sim_stats'):
            probe.sim_stats['wall_stop_s'] = time.monotonic() - t_stop


def execute(spec: RunSpec, cfg: dict, out: str, domain: int) -> dict:
    """Runs one spec through the node graph; returns its metrics record."""
    if spec.experiment == 'identification':
        return execute_identification(spec, cfg, out, domain)
    with recorded_graph(spec, out, domain, params=cfg.get('params_file') or None,
                        clock=cfg.get('clock', 'wall')) as (probe, bag, codes):
        gx, gy, gyaw = spec.goal
        goal = (gx, gy, gyaw)
        # First the start pose as a goal (the robot stays where it is): the first message
        # of a new DDS writer reaches the agent 15-25 ms late here (measured: later ones
        # in about 1 ms), which the run would count as the controller's. A robot's goal
        # source (RViz, Nav2) is connected long before its goals.
        here = probe.last(msg_defs.GROUND_TRUTH).pose.pose
        sx, sy, syaw = here.position.x, here.position.y, quaternion_to_yaw(here.orientation)
        if spec.warmup > 0.0 and not warm_up(probe, spec.warmup, spec.seed, (sx, sy, syaw)):
            raise RuntimeError(f'{spec.label}: the robot did not come back to the start '
                               'after its warm-up')
        if not probe.send_goal(sx, sy, syaw):
            raise RuntimeError(f'{spec.label}: the agent did not take the start as a goal')
        # a few frames at the start pose, then the move (unconfirmed: predicted_pose flows
        # already); after a warm-up the robot may still correct the last millimetres of
        # its way back, so the move waits until it is at rest, as its rest optimum starts
        probe.sleep(0.2)
        if spec.warmup > 0.0:
            probe.wait_for(lambda: at_rest(probe, REST_HOLD), REST_TIMEOUT, period=0.02)
        probe.send_goal(gx, gy, gyaw, confirm=False)
        t_sent = probe.now()
        hold_n = max(1, int(cfg['hold'] * 100))     # ground truth at 100 Hz

        def settled():
            msgs = probe.get(msg_defs.GROUND_TRUTH)[-hold_n:]
            if len(msgs) < hold_n or probe.now() - t_sent < cfg['hold']:
                return False
            xs = [m.pose.pose.position.x for m in msgs]
            ys = [m.pose.pose.position.y for m in msgs]
            yaws = [quaternion_to_yaw(m.pose.pose.orientation) for m in msgs]
            return bool(in_tolerance(xs, ys, yaws, goal, spec.check_yaw).all())
        probe.wait_for(settled, cfg['timeout'], period=0.05)
    data = read_run(bag)
    rec = {
        'experiment': spec.experiment, 'strategy': spec.strategy, 'run': spec.label,
        'variant': spec.variant, 'seed': spec.seed, 'a_max': spec.a_max,
        'delay_s': cfg['delay'], 'bag': os.path.relpath(bag, out), 'exit_codes': codes,
        'clock': cfg.get('clock', 'wall'), **getattr(probe, 'sim_stats', {}),
    }
    rec.update(run_metrics(data, limits_of(cfg, spec.a_max), spec.check_yaw,
                           optimum=optimum_of(spec, cfg)))
    return rec


#: s the robot must have stood still (REST_SPEED) before a measured move; s to wait for it
REST_HOLD, REST_TIMEOUT = 0.2, 3.0
#: m/s, rad/s: standing still
REST_SPEED = (0.002, 0.005)


def at_rest(probe, hold: float) -> bool:
    """The true speed below REST_SPEED over the last ``hold`` s (ground truth at 100 Hz)."""
    n = max(1, round(hold * 100))
    msgs = probe.get(msg_defs.GROUND_TRUTH)[-n:]
    return len(msgs) == n and all(
        math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y) < REST_SPEED[0]
        and abs(m.twist.twist.angular.z) < REST_SPEED[1] for m in msgs)


def _near(probe, goal, tol: float, speed: float = 1e30) -> bool:
    """The true pose within ``tol`` (m) and 2 deg of ``goal``, slower than ``speed`` (m/s)."""
    m = probe.last(msg_defs.GROUND_TRUTH)
    p, v = m.pose.pose, m.twist.twist.linear
    return (math.hypot(p.position.x - goal[0], p.position.y - goal[1]) <= tol
            and abs(math.remainder(quaternion_to_yaw(p.orientation) - goal[2], math.tau))
            <= math.radians(2.0) and math.hypot(v.x, v.y) < speed)


def warm_up(probe, seconds: float, seed: int, start: tuple) -> bool:
    """Random goals 1-3 m away (within 3 m of ``start``) for ``seconds`` of the probe's
    time, then back to ``start`` and at rest there; True once it is."""
    rng = random.Random(seed)
    end = probe.now() + seconds
    while probe.now() < end:
        p = probe.last(msg_defs.GROUND_TRUTH).pose.pose.position
        g = random_goal(rng, p.x, p.y, start[:2])
        probe.send_goal(*g)
        probe.wait_for(lambda: _near(probe, g, 0.03), 8.0)
    probe.send_goal(*start)
    return probe.wait_for(lambda: _near(probe, start, 0.005, 0.01), 10.0)


def execute_identification(spec: RunSpec, cfg: dict, out: str, domain: int) -> dict:
    """hwcomm and fake_odometry driven on cmd_vel through :func:`excitation` (no agent),
    recorded, and the bag measured with the delay estimator."""
    with recorded_graph(spec, out, domain, nodes=('hwcomm', 'fake_odometry'),
                        params=cfg.get('params_file') or None,
                        clock=cfg.get('clock', 'wall')) as (probe, bag, codes):
        t0 = probe.now()
        while (t := probe.now() - t0) < cfg['ident_duration']:
            probe.send_twist(*(float(v) for v in excitation(t)))
            probe.sleep(0.02)                 # a 50 Hz teleop-like command stream
        probe.send_twist(0.0, 0.0, 0.0)
    series = read_delay_series(bag, '/' + msg_defs.ODOM.name, '/' + msg_defs.CMD_VEL_EXECUTED.name)
    est = estimate_delay(series.cmd_t, *series.cmd.T, series.pose_received, *series.pose.T,
                         d_max=max(0.5, 2.0 * spec.delay))
    rec = {
        'experiment': spec.experiment, 'strategy': spec.strategy, 'run': spec.label,
        'variant': spec.variant, 'seed': spec.seed, 'a_max': spec.a_max,
        'delay_s': spec.delay, 'actuation_delay_s': spec.actuation,
        'sensing_delay_s': spec.delay - spec.actuation,
        'noise_xy_m': cfg['noise_xy'], 'noise_yaw_rad': cfg['noise_yaw'],
        'camera_rate_hz': cfg['camera_rate'],
        'bag': os.path.relpath(bag, out), 'exit_codes': codes,
        'clock': cfg.get('clock', 'wall'), **getattr(probe, 'sim_stats', {}),
    }
    rec.update({f'estimate_{k}': v for k, v in est.as_dict().items()})
    rec['estimate_error_s'] = est.delay_s - spec.delay
    # The middleware's share: ground_truth is stamped when it is published, so its lag
    # behind the bag's receive time is the transport (+ callback) latency, which the
    # estimate rightly includes (the agent sees odom that late too) and the set delay not.
    gt = read_delay_series(bag, '/' + msg_defs.GROUND_TRUTH.name, '/' + msg_defs.CMD_VEL_EXECUTED.name)
    rec['transport_latency_s'] = float(np.median(gt.pose_received - gt.pose_stamp))
    return rec


def summary_line(rec: dict) -> str:
    if rec['experiment'] == 'identification':
        return (f"true delay {rec['delay_s'] * 1e3:.1f} ms, estimate "
                f"{rec['estimate_delay_s'] * 1e3:.1f} ms [{rec['estimate_ci_low_s'] * 1e3:.1f}, "
                f"{rec['estimate_ci_high_s'] * 1e3:.1f}], error "
                f"{rec['estimate_error_s'] * 1e3:+.1f} ms (transport "
                f"{rec['transport_latency_s'] * 1e3:.1f} ms)")
    ttg = rec['time_to_goal_s']
    return (f'time to goal {"-" if ttg is None else f"{ttg:.2f} s"}, max deviation '
            f'{rec["max_line_deviation_m"] * 100:.1f} cm, final error '
            f'{rec["final_error_m"] * 1000:.1f} mm')


#: The fields of a record that are wall-clock by nature (on the simulated clock the rest of
#: a record is the same on every run).
WALL_KEYS = ('sim_speed', 'wall_startup_s', 'wall_stop_s', 'wall_s')


def _execute_timed(spec: RunSpec, cfg: dict, out: str, domain: int) -> tuple[dict, float]:
    """The run in ``domain``, or the next one no other run on this machine holds."""
    t0 = time.monotonic()
    with held_domain(domain) as held:
        rec = execute(spec, cfg, out, held)
    rec['wall_s'] = time.monotonic() - t0
    return rec, rec['wall_s']


def run_all(runs: list, cfg: dict, out: str, jobs: int, domain_of) -> list[dict]:
    """Every run, ``jobs`` at a time (each in a worker process and a ROS domain of its own:
    on the simulated clock the runs do not disturb each other); prints each as it ends and
    keeps metrics.json up to date, in the runs' order. A failed run is reported and left
    out."""
    done: dict[int, dict] = {}

    def finish(i: int, spec: RunSpec, got) -> None:
        if isinstance(got, Exception):     # one broken run must not lose the others
            print(f'[{i}/{len(runs)}] {spec.label}: FAILED: {got}', flush=True)
            return
        rec, seconds = got
        done[i] = rec
        print(f'[{i}/{len(runs)}] {spec.label}: {summary_line(rec)} ({seconds:.1f} s)',
              flush=True)
        with open(os.path.join(out, 'metrics.json'), 'w') as f:
            json.dump([done[k] for k in sorted(done)], f, indent=1)
    if jobs <= 1:
        for i, spec in enumerate(runs, 1):
            try:
                got = _execute_timed(spec, cfg, out, domain_of(i))
            except Exception as exc:
                got = exc
            finish(i, spec, got)
    else:
        import concurrent.futures
        import multiprocessing
        with concurrent.futures.ProcessPoolExecutor(
                jobs, mp_context=multiprocessing.get_context('spawn')) as pool:
            futures = {pool.submit(_execute_timed, spec, cfg, out, domain_of(i)): (i, spec)
                       for i, spec in enumerate(runs, 1)}
            for fut in concurrent.futures.as_completed(futures):
                i, spec = futures[fut]
                try:
                    got = fut.result()
                except Exception as exc:
                    got = exc
                finish(i, spec, got)
    return [done[k] for k in sorted(done)]
