"""experiment: the paper's experiments through the real node graph, with bags, plots, report.

    ros2 run cambada_motion experiment --out DIR [--only NAME ...] [--set name=value ...]

Every run starts agent, hwcomm and fake_odometry as separate processes (the installed
executables, the package's config YAML plus the run's overrides), records the suite's
topics to a rosbag2 (MCAP) with :class:`~cambada_motion.tools.harness.recorder.BagRecorder`, sends
one goal on ``goal_pose`` and stops once the robot has stayed at the goal for ``hold``
seconds (or after ``timeout``). The metrics are computed from the bag read back
(:mod:`cambada_motion.analysis`), the same way as for a bag recorded on a robot.

Experiments: fig3, fig6, fig8, timing, fig9, ablation (see :func:`build_runs`), and
identification: hwcomm and fake_odometry driven on ``cmd_vel`` through an exciting motion
(:func:`~cambada_motion.core.delay_estimation.excitation`) for known delays, each bag
measured with the delay estimator (``estimate_delay``).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import random
import sys
import time
from dataclasses import dataclass, field

import numpy as np

import msg_defs
from msg_defs.conversions import quaternion_to_yaw

from ... import dds_env
from ...analysis.bagio import read_delay_series, read_run
from ...analysis.metrics import Limits, in_tolerance, run_metrics
from ...core.delay_estimation import estimate_delay, excitation
from ...core.robot import FIELD_NAMES
from ..harness.launcher import NODES, RobotGraph, node_values, parse_literal, robot
from ..harness.probe import Probe
from ..harness.recorder import BagRecorder

EXPERIMENTS = ('fig3', 'fig6', 'fig8', 'timing', 'fig9', 'ablation', 'moves',
               'identification')
#: Run only when named (--only), through the node graph like the others: the standard
#: moves under the conditions of a real robot (see ROBUSTNESS).
ON_REQUEST = ('robustness',)
#: Run only when named (--only): the online delay estimator (cambada_motion.tools.experiment.adaptation,
#: about 6 minutes of driving).
EXTRA_EXPERIMENTS = ('adaptation', 'match')

#: The settings that describe the robot and its loop: read from the params file (the
#: robot description in its /** section, the nodes' periods), never typed here.
ROBOT_SETTINGS = ('delay', 'actuation_delay', 'camera_rate', 'v_max', 'a_max',
                  'max_angular_speed', 'max_angular_accel', 'wheel_radius', 'limiter_frame',
                  'agent_period', 'hwcomm_period')


def robot_settings(path: str | None = None) -> dict:
    """:data:`ROBOT_SETTINGS` from the params file ``path`` (default: the installed one)."""
    r = robot(path)
    return {
        'delay': r.delay,                          # s, whole sensor-to-actuator delay
        'actuation_delay': r.actuation_delay,      # s, bus to wheels (the rest is sensing)
        'camera_rate': float(node_values('fake_odometry', path)['camera_rate']),   # Hz
        'v_max': r.rim_speed,                      # m/s, C * wheel radius (paper §2.3)
        'a_max': r.max_linear_accel,               # m/s^2
        'max_angular_speed': r.max_angular_speed,  # rad/s
        'max_angular_accel': r.max_angular_accel,  # rad/s^2
        'wheel_radius': r.wheel_radius,            # m
        'limiter_frame': r.limiter_frame,          # where a_max holds: world or body
        'agent_period': float(node_values('agent', path)['control_period']),     # s
        'hwcomm_period': float(node_values('hwcomm', path)['cycle_period']),     # s
    }


#: Settings of every run besides the robot's; each can be changed with --set name=value.
DEFAULTS = {
    'start_x': 3.0, 'start_y': 0.0, 'start_yaw_deg': 0.0,
    'goal_x': 0.0, 'goal_y': 0.0,
    'turn_deg': 170.0,         # heading change of the move (sign set per experiment)
    'noise_xy': 0.002,         # m, odom noise of the timing runs
    'noise_yaw': 0.003,        # rad
    'runs': 10,                # timing runs per strategy
    'fig6_a_max': '3,5,7,10',  # m/s^2
    'fig6_traction_limit': 4.0,  # m/s^2 floor traction in fig6 (wheels slip beyond)
    'fig9_omega': 2.0,         # rad/s
    'timeout': 10.0,           # s after the goal
    # m:deg[:start_heading_deg], distance, turn (and start heading) of each standard move
    'moves': '1:90,2:0,2:90,3:170,4:45,1.5:180,3:0:90,5:90',
    'moves_strategies': 'rotate_first,pid,time_optimal',
    'moves_limiter_frame': '',  # the limiter frame of the moves runs ('' = the robot's)
    'moves_repeats': 1,        # each move and strategy this many times (the report: worst)
    'ident_delays': '0.08,0.12,0.165,0.2,0.25',  # s, true delays of the identification
    'ident_sensing': 0.04,     # s, sensing part of its second split (the first: actuation_delay)
    'ident_duration': 8.0,     # s of exciting motion per identification run
    'hold': 0.5,               # s at the goal before a run ends
    'robustness_repeats': 3,   # each move, strategy and condition with this many noise seeds
    'robustness_strategies': 'pid,time_optimal',
    'robustness_conditions': '',   # '' = all of ROBUSTNESS, else names separated by commas
    'match_duration': 60.0,    # s of simulated time the match lasts
    'match_seed': 0,           # seeds each robot's random goals
    'match_strategy': 'pid',
}

#: fake_odometry's parameters that describe the robot's world rather than the robot: a
#: ``--set`` of one of them (``--set motor_time_constant=0.05``) applies to every run of
#: every experiment, so that any move can be run under any condition.
CONDITION_KEYS = ('noise_xy_std', 'noise_yaw_std', 'motor_time_constant', 'traction_limit',
                  'stamp_mode', 'dropout_rate', 'dropout_min_duration', 'dropout_max_duration')

#: The robustness experiment's conditions: name -> (fake_odometry's parameters, the
#: agent's). Unknown to the agent unless its parameters say so; the traction limit is the
#: floor's, as a fraction of the robot's a_max (TRACTION_FRACTION).
TRACTION_FRACTION = 0.8
ROBUSTNESS = {
    'noise': ({'noise_xy_std': 0.01, 'noise_yaw_std': math.radians(1.0)}, {}),
    'lag_30ms': ({'motor_time_constant': 0.03}, {}),
    'lag_80ms': ({'motor_time_constant': 0.08}, {}),
    # the same lag, declared in the robot description (the agent predicts and plans with it)
    'lag_80ms_known': ({'motor_time_constant': 0.08}, {'motor_time_constant': 0.08}),
    'slip': ({'traction_limit': TRACTION_FRACTION}, {}),
    # a camera without trustworthy stamps; the agent is told so (the paper's single delay)
    'receive_stamps': ({'stamp_mode': 'receive'}, {'use_odom_stamps': False}),
    'dropouts': ({'dropout_rate': 1.0, 'dropout_min_duration': 0.1,
                  'dropout_max_duration': 0.4}, {}),
    'all': ({'noise_xy_std': 0.01, 'noise_yaw_std': math.radians(1.0),
             'motor_time_constant': 0.03, 'traction_limit': TRACTION_FRACTION,
             'dropout_rate': 1.0, 'dropout_min_duration': 0.1, 'dropout_max_duration': 0.4},
            {}),
}


@dataclass
class RunSpec:
    experiment: str
    strategy: str
    label: str                  # unique, names the bag
    variant: str = 'full'       # what is switched off, for the ablation
    seed: int = 0
    a_max: float = 3.0
    check_yaw: bool = True
    goal: tuple = (0.0, 0.0, 0.0)
    overrides: dict = field(default_factory=dict)
    delay: float | None = None       # the true delay, when it is not the settings' one
    actuation: float | None = None   # its actuation part


def node_overrides(cfg: dict, *, predictor=True, limiter='direction_priority', chord_arc=True,
                   saturation=True, strategy='pid', a_max=None, traction=0.0,
                   seed=0, noise=False, omega=0.0, frame='body', start_yaw=0.0,
                   fixed_rate=False) -> dict:
    """The nodes' parameters of one run. ``fixed_rate``: the paper's loop, the agent on
    its 25 Hz timer and hwcomm on its 100 Hz timer only (the figures of the paper);
    otherwise the agent acts on each camera frame and hwcomm on each fresh command."""
    a = float(a_max if a_max is not None else cfg['a_max'])
    # the robot description, as every node reads it (the limiter frame is the robot's)
    r = robot_of(a, cfg).replace(limiter_frame=frame)
    robot = {f: (list(getattr(r, f)) if f == 'wheel_angles' else getattr(r, f))
             for f in FIELD_NAMES}
    return {
        'agent': dict(robot, **{
            'control_period': cfg['agent_period'], 'use_predictor': predictor,
            'control_trigger': 'timer' if fixed_rate else 'odom',
            'strategy': strategy, 'constant_angular_speed': float(omega),
        }),
        'hwcomm': dict(robot, **{
            'cycle_period': cfg['hwcomm_period'], 'cycle_on_cmd': not fixed_rate,
            'limiter': limiter,
            'chord_arc': chord_arc, 'saturation_scaling': saturation,
        }),
        'fake_odometry': dict(robot, **{
            'camera_rate': cfg['camera_rate'], 'traction_limit': float(traction),
            'initial_x': cfg['start_x'], 'initial_y': cfg['start_y'], 'initial_yaw': start_yaw,
            'noise_xy_std': cfg['noise_xy'] if noise else 0.0,
            'noise_yaw_std': cfg['noise_yaw'] if noise else 0.0, 'noise_seed': int(seed),
        }),
    }


#: The ablation: each of the paper's parts switched off in turn, and our improvement.
#: The paper's limiter keeps the wheels below saturation on this move, so saturation
#: scaling is also compared with the world-frame limiter, which saturates. At hwcomm's
#: 100 Hz the chord-arc angle w*dt/2 is small; the last two rows repeat that comparison at
#: the paper's 25 Hz control cycle, where it is four times larger.
ABLATION = (
    ('full', {}, {}),
    ('no_prediction', {'predictor': False}, {}),
    ('no_direction_priority', {'limiter': 'classic'}, {}),
    ('no_chord_arc', {'chord_arc': False}, {}),
    ('no_saturation_scaling', {'saturation': False}, {}),
    ('plus_world_frame_limiter', {'frame': 'world'}, {}),
    ('plus_world_frame_limiter_no_saturation_scaling', {'frame': 'world', 'saturation': False}, {}),
    ('full_hwcomm_25hz', {}, {'hwcomm_period': 0.04}),
    ('no_chord_arc_hwcomm_25hz', {'chord_arc': False}, {'hwcomm_period': 0.04}),
)


def parse_move(text: str) -> tuple[float, float, float | None]:
    """``m:deg[:start_heading_deg]`` -> (distance m, turn rad, start heading rad or None).
    The robot starts ``m`` along +x from the goal, so it travels along -x."""
    parts = text.split(':')
    try:
        if not 1 <= len(parts) <= 3:
            raise ValueError
        dist = float(parts[0])
        turn = math.radians(float(parts[1])) if len(parts) > 1 and parts[1] else 0.0
        heading = math.radians(float(parts[2])) if len(parts) > 2 and parts[2] else None
    except ValueError:
        raise SystemExit(f'--set moves: {text!r} is not m:deg[:start_heading_deg]')
    return dist, turn, heading


def build_runs(cfg: dict, only=()) -> list[RunSpec]:
    """The runs of the chosen experiments (all when ``only`` is empty)."""
    yaw0 = math.radians(cfg['start_yaw_deg'])
    turn = math.radians(cfg['turn_deg'])
    cw = (cfg['goal_x'], cfg['goal_y'], yaw0 - turn)     # clockwise, as Fig. 3
    ccw = (cfg['goal_x'], cfg['goal_y'], yaw0 + turn)    # counter-clockwise, as Figs. 8, 9
    base = dict(start_yaw=yaw0)
    runs: list[RunSpec] = []

    def add(exp, strategy, label, goal, variant='full', seed=0, a=None, check_yaw=True,
            settings=None, **kw):
        a = float(a if a is not None else cfg['a_max'])
        run_cfg = dict(cfg, **(settings or {}))
        runs.append(RunSpec(exp, strategy, label, variant, seed, a, check_yaw, goal,
                            node_overrides(run_cfg, strategy=strategy, a_max=a, seed=seed,
                                           **base, **kw)))

    want = set(only) or set(EXPERIMENTS)     # ON_REQUEST ones only when named
    if 'fig3' in want:
        add('fig3', 'pid', 'fig3_no_prediction_classic', cw, 'no_prediction',
            predictor=False, limiter='classic', fixed_rate=True)
    if 'fig6' in want:
        for a in [float(v) for v in str(cfg['fig6_a_max']).split(',')]:
            add('fig6', 'pid', f'fig6_a{a:g}', cw, 'classic_limiter', a=a,
                limiter='classic', traction=cfg['fig6_traction_limit'], fixed_rate=True)
    if 'fig8' in want:
        add('fig8', 'pid', 'fig8_pid', ccw, fixed_rate=True)
    if 'timing' in want:
        for strategy in ('rotate_first', 'pid'):
            for seed in range(int(cfg['runs'])):
                add('timing', strategy, f'timing_{strategy}_s{seed}', ccw, seed=seed,
                    noise=True, fixed_rate=True)
    if 'fig9' in want:
        add('fig9', 'pid', 'fig9_constant_omega', ccw, 'constant_angular_velocity',
            check_yaw=False, omega=cfg['fig9_omega'], fixed_rate=True)
    if 'ablation' in want:
        for variant, kw, settings in ABLATION:
            add('ablation', 'pid', f'ablation_{variant}', ccw, variant,
                settings=settings, fixed_rate=True, **kw)
    def move_runs(exp, strategies, repeats, fake=None, agent=None, condition=''):
        for move in str(cfg['moves']).split(','):
            dist, turn, heading = parse_move(move)
            h0 = yaw0 if heading is None else heading
            name = f'{dist:g} m, {math.degrees(turn):.0f} deg'
            tag = f'{dist:g}m_{math.degrees(turn):.0f}deg'
            if heading is not None:
                name += f', from {math.degrees(heading):.0f} deg'
                tag += f'_from{math.degrees(heading):.0f}deg'
            for rep, strategy in ((k, st) for k in range(repeats)
                                  for st in strategies.split(',')):
                suffix = f'_r{rep}' if repeats > 1 else ''
                over = node_overrides(dict(cfg, start_x=cfg['goal_x'] + dist,
                                           start_y=cfg['goal_y']),
                                      strategy=strategy, frame=moves_frame(cfg),
                                      start_yaw=h0, seed=rep)
                over['fake_odometry'].update(fake or {})
                over['agent'].update(agent or {})
                prefix = f'{exp}_{condition}_' if condition else f'{exp}_'
                runs.append(RunSpec(exp, strategy, f'{prefix}{tag}_{strategy}{suffix}',
                                    f'{condition}: {name}' if condition else name, rep,
                                    float(cfg['a_max']), True,
                                    (cfg['goal_x'], cfg['goal_y'], h0 + turn), over))

    if 'moves' in want:
        move_runs('moves', str(cfg['moves_strategies']), int(cfg['moves_repeats']))
    if 'robustness' in want:
        names = [n for n in str(cfg['robustness_conditions']).split(',') if n] or \
            list(ROBUSTNESS)
        for name in names:
            if name not in ROBUSTNESS:
                raise SystemExit(f'--set robustness_conditions: {name!r} is not one of '
                                 f'{", ".join(ROBUSTNESS)}')
            fake, agent = ROBUSTNESS[name]
            if 'traction_limit' in fake:     # a fraction of a_max: the floor's, in m/s^2
                fake = dict(fake, traction_limit=fake['traction_limit'] * float(cfg['a_max']))
            move_runs('robustness', str(cfg['robustness_strategies']),
                      int(cfg['robustness_repeats']), fake, agent, name)
    if 'identification' in want:
        for k, delay in enumerate(float(v) for v in str(cfg['ident_delays']).split(',')):
            splits = {round(min(cfg['actuation_delay'], delay), 6),
                      round(max(0.0, delay - cfg['ident_sensing']), 6)}
            for act in sorted(splits):
                settings = {'delay': delay, 'actuation_delay': act}
                add('identification', 'excitation', f'identification_d{delay * 1e3:.0f}ms_'
                    f'act{act * 1e3:.0f}ms', (0.0, 0.0, 0.0), f'actuation {act * 1e3:.0f} ms',
                    seed=k, settings=settings, noise=True)
                runs[-1].delay, runs[-1].actuation = delay, act
    return runs


def moves_frame(cfg: dict) -> str:
    """The limiter frame of the moves (and robustness) runs: the robot's unless set."""
    return cfg.get('moves_limiter_frame') or cfg.get('limiter_frame') or 'world'


def robot_of(a_max: float, cfg: dict):
    """The robot description of a run: the params file's, with the run's settings."""
    act = min(cfg['actuation_delay'], cfg['delay'])
    return robot(cfg.get('params_file') or None).replace(
        wheel_radius=cfg['wheel_radius'], max_wheel_speed=cfg['v_max'] / cfg['wheel_radius'],
        max_linear_accel=a_max, max_angular_speed=cfg['max_angular_speed'],
        max_angular_accel=cfg['max_angular_accel'], actuation_delay=act,
        sensing_delay=cfg['delay'] - act)


@dataclass(frozen=True)
class MoveOptimum:
    """(start, goal) -> the true optimum of a move (:mod:`..analysis.optimum`) under
    ``robot``, its limiter frame and hwcomm's cycle; with ``floor`` (a robot whose a_max
    is the floor's traction) also ``condition_rest_optimum_s``. A plain object: it goes to
    worker processes."""

    robot: object
    frame: str
    cycle_period: float
    check_yaw: bool = True
    floor: object | None = None

    def __call__(self, start, goal) -> dict:
        from ...analysis.optimum import move_optimum
        out = move_optimum(start, goal, self.robot, self.frame, self.cycle_period,
                           check_yaw=self.check_yaw)
        if self.floor is not None:
            floor = move_optimum(start, goal, self.floor, self.frame, self.cycle_period,
                                 check_yaw=self.check_yaw)
            if 'rest_optimum_s' in floor:
                out['condition_rest_optimum_s'] = floor['rest_optimum_s']
        return out


def optimum_of(spec: RunSpec, cfg: dict) -> MoveOptimum:
    """The true optimum of the run's move, under the run's robot, limiter frame and hwcomm
    cycle. On a floor that transmits less than a_max (fake_odometry's ``traction_limit``)
    also ``condition_rest_optimum_s``: the rest optimum of a robot whose a_max is that
    traction, the bound of that condition."""
    hw = spec.overrides['hwcomm']
    traction = float(spec.overrides.get('fake_odometry', {}).get('traction_limit') or 0.0)
    floor = robot_of(traction, cfg) if 0.0 < traction < spec.a_max else None
    return MoveOptimum(robot_of(spec.a_max, cfg), hw['limiter_frame'], hw['cycle_period'],
                       spec.check_yaw, floor)


def limits_of(cfg: dict, a_max: float) -> Limits:
    return Limits(v_max=cfg['v_max'], a_max=a_max, w_max=cfg['max_angular_speed'],
                  alpha_max=cfg['max_angular_accel'], delay=cfg['delay'],
                  wheel_speed_limit=cfg['v_max'] / cfg['wheel_radius'])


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
        if not probe.send_goal(sx, sy, syaw):
            raise RuntimeError(f'{spec.label}: the agent did not take the start as a goal')
        probe.sleep(0.2)   # a few frames at the start pose, then the move (unconfirmed:
        probe.send_goal(gx, gy, gyaw, confirm=False)   # predicted_pose flows already)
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


def parse_settings(items, params: str | None = None) -> tuple[dict, dict]:
    """--set values: experiment settings (the robot's from the params file ``params``, and
    DEFAULTS) and node.param overrides."""
    base = dict(robot_settings(params), **DEFAULTS)
    cfg = dict(base)
    nodes: dict = {}
    for item in items:
        key, sep, val = item.partition('=')
        if not sep:
            raise SystemExit(f'--set {item!r}: expected name=value')
        if key in CONDITION_KEYS:    # the simulated world's, for every run
            nodes.setdefault('fake_odometry', {})[key] = parse_literal(val)
        elif key in cfg:
            default = base[key]
            try:
                cfg[key] = type(default)(val) if not isinstance(default, str) else val
            except ValueError:
                raise SystemExit(f'--set {key}: {val!r} is not a {type(default).__name__}')
        elif '.' in key:
            node, _, name = key.partition('.')
            nodes.setdefault(node, {})[name] = parse_literal(val)
        else:
            raise SystemExit(f'--set {key}: unknown; one of {", ".join(base)}, '
                             f'{", ".join(CONDITION_KEYS)} or node.parameter')
    explicit = {item.partition('=')[0] for item in items}
    if 'delay' in explicit and 'ident_delays' not in explicit:
        cfg['ident_delays'] = str(cfg['delay'])   # --set delay=X: identify that delay only
    if cfg['delay'] < 0 or cfg['a_max'] <= 0 or cfg['v_max'] <= 0:
        raise SystemExit('--set: delay must be >= 0, a_max and v_max > 0')
    return cfg, nodes


#: The settings of a run, written into its --out folder: --report-only reads them back,
#: so that a section regenerated later says (and tabulates) what the run did.
SETTINGS_FILE = 'settings.json'


def save_settings(out: str, cfg: dict) -> None:
    with open(os.path.join(out, SETTINGS_FILE), 'w') as f:
        json.dump(cfg, f, indent=1, sort_keys=True)


def saved_settings(out: str) -> dict | None:
    """The settings the run in ``out`` was made with; None for a run from before they
    were saved (then the command line's are used)."""
    path = os.path.join(out, SETTINGS_FILE)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def report(out: str, records: list, cfg: dict, wall: float | None, args, argv) -> None:
    """report.md in ``out``, and with ``--results`` the results document's section."""
    from .report import write_report
    from ...analysis.optimum import cached_minimum_time
    path = write_report(out, records, cfg, wall, argv if argv is not None else sys.argv[1:],
                        optimum_profile=lambda r: cached_minimum_time(
                            r['start'], r['goal'], robot_of(r['a_max'], cfg),
                            moves_frame(cfg)))
    if args.results:
        from ..results import demote, write_section
        with open(path) as f:
            body = f.read().split('\n', 1)[1]     # the report without its title
        title = 'Experiments (`experiment`)' if args.section == 'experiment' else \
            f'Experiments: {args.section} (`experiment`)'
        write_section(args.results, args.section, title,
                      f'Plots, bags and metrics.json of this run: `{os.path.relpath(out)}`.\n\n'
                      + demote(body), argv)


#: The fields of a record that are wall-clock by nature (on the simulated clock the rest of
#: a record is the same on every run).
WALL_KEYS = ('sim_speed', 'wall_startup_s', 'wall_stop_s', 'wall_s')


def _execute_timed(spec: RunSpec, cfg: dict, out: str, domain: int) -> tuple[dict, float]:
    t0 = time.monotonic()
    rec = execute(spec, cfg, out, domain)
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


def run_match(out: str, cfg: dict, node_sets: dict, args, argv) -> None:
    """``--only match``: the team on the simulated clock (:mod:`.match`), then its first
    robot alone on the same goals; match.json, match.md and the results section."""
    from . import match
    from ..harness.launcher import NODES as _NODES

    def overrides_of(k):
        x, y, yaw = match.start_pose(k)
        over = node_overrides(dict(cfg, start_x=x, start_y=y), strategy=cfg['match_strategy'],
                              frame=moves_frame(cfg), start_yaw=yaw)
        over['agent']['delay_estimation'] = 'off'     # no worker per robot
        for n in _NODES:
            over[n].update(node_sets.get(n, {}))
        return over
    spec = RunSpec('match', cfg['match_strategy'], 'match', 'match', 0, float(cfg['a_max']),
                   True, (0.0, 0.0, 0.0), overrides_of(0))
    domain = args.domain if args.domain is not None else \
        int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 60))
    common = dict(cfg=cfg, duration=float(cfg['match_duration']), overrides_of=overrides_of,
                  limits=limits_of(cfg, float(cfg['a_max'])), optimum=optimum_of(spec, cfg),
                  params=cfg.get('params_file') or None)
    print(f"match: {args.robots} robots, {cfg['match_duration']:g} s -> {out}", flush=True)
    result = match.run_match(os.path.join(out, 'match'), domain=domain, robots=args.robots,
                             **common)
    alone = match.run_match(os.path.join(out, 'match_alone'), domain=domain % 100 + 1,
                            robots=1, **common) if args.robots > 1 else None
    with open(os.path.join(out, 'match.json'), 'w') as f:
        json.dump({'match': result, 'alone': alone}, f, indent=1)
    body = match.table(result, alone)
    with open(os.path.join(out, 'match.md'), 'w') as f:
        f.write('# A match on the simulated clock (`experiment --only match`)\n\n' + body + '\n')
    print(body, flush=True)
    if args.results:
        from ..results import write_section
        write_section(args.results, 'match', 'A match on the simulated clock '
                      '(`experiment --only match`)',
                      f'match.json of this run: `{os.path.relpath(out)}`.\n\n' + body, argv)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='experiment', description=__doc__.split('\n\n')[0])
    ap.add_argument('--out', help='results folder (bags, plots, report.md)')
    ap.add_argument('--compare', nargs='+', metavar='DIR',
                    help='run nothing: compare finished --out folders of the same '
                    'experiment run by run, SIM_DIR WALL_DIR [WALL_DIR ...]: the first on '
                    'the simulated clock, the others on the wall clock (tools/experiment/compare.py)')
    ap.add_argument('--only', action='append',
                    choices=EXPERIMENTS + ON_REQUEST + EXTRA_EXPERIMENTS,
                    default=[], metavar='NAME', help='run only this experiment (repeatable): '
                    + ', '.join(EXPERIMENTS) + '; and, only when named, '
                    + ', '.join(ON_REQUEST + EXTRA_EXPERIMENTS))
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                    help='change a setting (' + ', '.join(ROBOT_SETTINGS) + ' (from the params '
                    'file), ' + ', '.join(f'{k}={v}' for k, v in DEFAULTS.items())
                    + '), a condition of the simulated robot\'s world for every run ('
                    + ', '.join(CONDITION_KEYS) + ': fake_odometry\'s parameters) or a node '
                    'parameter (hwcomm.cycle_period=0.02)')
    ap.add_argument('--clock', choices=CLOCKS, default='sim', help='sim (the default): the '
                    'nodes in lockstep with a simulated clock (exact and repeatable, as fast '
                    'as the machine allows; docs/simulated-time.md); wall: on the wall clock, '
                    'as a robot runs')
    ap.add_argument('--jobs', type=int, default=(os.cpu_count() or 1) + 1, metavar='N',
                    help='--clock sim: run N runs at once, each in a process and a ROS '
                    'domain of its own (default: the number of CPUs + 1: a run waits on '
                    'its hops part of the time); --clock wall runs one at a time')
    ap.add_argument('--robots', type=int, default=10, metavar='N',
                    help='match: robots in the two teams (default 10)')
    ap.add_argument('--results', metavar='FILE', help='also write the report into the '
                    'experiment section of this results document (RESULTS.md)')
    ap.add_argument('--report-only', action='store_true', help='run nothing: write report.md '
                    '(and, with --results, the section) again from --out\'s metrics.json and bags')
    ap.add_argument('--section', default='experiment', help='the results document\'s section '
                    'to write (default experiment; another name keeps a second run beside it)')
    ap.add_argument('--params-file', help='the robot\'s params file (default: the installed '
                    'config/cambada_motion.yaml); its /** section describes the robot')
    ap.add_argument('--domain', type=int, metavar='ID', help='run everything in this '
                    'ROS_DOMAIN_ID (0-101). Default: run k in ROS_DOMAIN_ID + k (mod 100, '
                    'plus 1), a fresh domain per run, so that no run hears the departed '
                    'participants of the one before')
    args = ap.parse_args(argv)
    if args.compare:
        from .compare import spread, table
        if len(args.compare) < 2:
            ap.error('--compare: SIM_DIR WALL_DIR [WALL_DIR ...]')
        body = table(*args.compare[:2])
        if len(args.compare) > 2:
            body = spread(args.compare[0], args.compare[1:]) + '\n\n' + body
        print(body, flush=True)
        if args.results:
            from ..results import write_section
            write_section(args.results, 'clocks', 'The simulated clock against the wall clock '
                          '(`experiment --compare`)', body, argv)
        return 0
    if not args.out:
        ap.error('--out is required (unless --compare)')
    if args.jobs < 1:
        ap.error(f'--jobs {args.jobs}: at least 1')
    if args.domain is not None and args.jobs > 1 and args.clock == 'sim':
        args.jobs = 1          # one domain: the runs must not share it
    if args.domain is not None and not 0 <= args.domain <= 101:
        ap.error(f'--domain {args.domain}: a ROS_DOMAIN_ID is 0..101 on Linux')
    cfg, node_sets = parse_settings(args.set, args.params_file)
    cfg['params_file'] = os.path.abspath(args.params_file) if args.params_file else ''
    cfg['clock'] = args.clock

    dds_env.apply()   # the network rule
    out = os.path.abspath(args.out)
    if args.report_only:
        with open(os.path.join(out, 'metrics.json')) as f:
            records = json.load(f)
        saved = saved_settings(out)
        if saved is not None:       # the run's own settings, not today's command line
            if args.set:
                print(f'--report-only: {SETTINGS_FILE} of the run gives the settings; '
                      '--set ignored', flush=True)
            cfg = saved
        report(out, records, cfg, None, args, argv)
        return 0
    if os.path.exists(os.path.join(out, 'bags')):
        raise SystemExit(f'{out} already holds results; choose a new --out')
    os.makedirs(out, exist_ok=True)
    save_settings(out, cfg)
    if 'adaptation' in args.only:
        from . import adaptation
        base_domain = args.domain if args.domain is not None else \
            int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 60))
        recs = adaptation.run(os.path.join(out, 'adaptation'), base_domain,
                              params=cfg.get('params_file') or None)
        body = adaptation.table(recs) + '\n\n![adaptation](adaptation/adaptation.png)\n'
        with open(os.path.join(out, 'adaptation.md'), 'w') as f:
            f.write('# The delay measured while driving (`experiment --only adaptation`)\n\n'
                    + body)
        print(adaptation.table(recs), flush=True)
        if args.results:
            from ..results import write_section
            write_section(args.results, 'adaptation', 'Online delay estimation '
                          '(`experiment --only adaptation`)',
                          'The estimate against time (adaptation.png) and adaptation.json '
                          f'of this run: `{os.path.relpath(out)}/adaptation`.\n\n'
                          + adaptation.table(recs), argv)
        args.only = [n for n in args.only if n != 'adaptation']
        if not args.only:
            return 0
    if 'match' in args.only:
        run_match(out, cfg, node_sets, args, argv)
        args.only = [n for n in args.only if n != 'match']
        if not args.only:
            return 0
    runs = build_runs(cfg, args.only)
    for spec in runs:
        for node, values in node_sets.items():
            spec.overrides.setdefault(node, {}).update(values)
    base_domain = int(os.environ.get('ROS_DOMAIN_ID') or random.randrange(1, 60))
    print(f'{len(runs)} runs of {", ".join(args.only or EXPERIMENTS)} -> {out}', flush=True)
    t_start = time.monotonic()
    records = run_all(runs, cfg, out, args.jobs if cfg['clock'] == 'sim' else 1,
                      lambda i: args.domain if args.domain is not None
                      else (base_domain + i) % 100 + 1)
    wall = time.monotonic() - t_start
    report(out, records, cfg, wall, args, argv)
    print(f'wrote {os.path.join(out, "report.md")} ({len(records)}/{len(runs)} runs, '
          f'{wall:.0f} s wall time)', flush=True)
    return 0 if len(records) == len(runs) else 1


if __name__ == '__main__':
    sys.exit(main())
