"""What the experiment runs: the experiments and their runs (:func:`build_runs`, a
:class:`RunSpec` each), the settings (:data:`DEFAULTS`, the robot's from the params file,
``--set``), the conditions of a real robot's world, and each move's optimum."""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

from ...analysis.metrics import Limits
from ...core.robot import FIELD_NAMES
from ..harness.launcher import node_values, parse_literal, robot


EXPERIMENTS = ('fig3', 'fig6', 'fig8', 'timing', 'fig9', 'ablation', 'moves',
               'identification')
#: Run only when named (--only), through the node graph like the others: the standard
#: moves under the conditions of a real robot (see ROBUSTNESS).
ON_REQUEST = ('robustness',)
#: Run only when named (--only): the online delay estimator (tools/experiment/adaptation.py,
#: about 6 minutes of driving), the motor lag learned while driving (lag_learning.py, about
#: a minute) and a match (match.py).
EXTRA_EXPERIMENTS = ('adaptation', 'lag', 'match')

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
    'robustness_first_seed': 0,  # the first of them (a batch split over runs of the command)
    'robustness_strategies': 'pid,time_optimal',
    'robustness_conditions': '',   # '' = all of ROBUSTNESS, else names separated by commas
    'robustness_warmup': 10.0,  # s of driving before each move of a condition that learns
    'lag_tau': 0.08,           # s, the unknown motor lag of the lag experiment
    'lag_warmup': 10.0,        # s of driving before its Fig. 8 move
    'lag_seed': 3,             # seeds its random goals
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
#: other nodes' {node: parameters}). Unknown to the robot's nodes unless those say so; the traction limit is the
#: floor's, as a fraction of the robot's a_max (TRACTION_FRACTION).
TRACTION_FRACTION = 0.8
ROBUSTNESS = {
    'noise': ({'noise_xy_std': 0.01, 'noise_yaw_std': math.radians(1.0)}, {}),
    'lag_30ms': ({'motor_time_constant': 0.03}, {}),
    'lag_80ms': ({'motor_time_constant': 0.08}, {}),
    # the same lag, declared in the robot description (the agent predicts and plans with it)
    'lag_80ms_known': ({'motor_time_constant': 0.08},
                       {n: {'motor_time_constant': 0.08} for n in ('agent', 'hwcomm')}),
    'slip': ({'traction_limit': TRACTION_FRACTION}, {}),
    # a camera without trustworthy stamps; the agent is told so (the paper's single delay)
    'receive_stamps': ({'stamp_mode': 'receive'}, {'agent': {'use_odom_stamps': False}}),
    'dropouts': ({'dropout_rate': 1.0, 'dropout_min_duration': 0.1,
                  'dropout_max_duration': 0.4}, {}),
    'all': ({'noise_xy_std': 0.01, 'noise_yaw_std': math.radians(1.0),
             'motor_time_constant': 0.03, 'traction_limit': TRACTION_FRACTION,
             'dropout_rate': 1.0, 'dropout_min_duration': 0.1, 'dropout_max_duration': 0.4},
            {}),
}


#: The conditions whose robot learns before its move: an unknown motor lag and the floor's
#: traction are learned while driving (``delay_estimation: adapt``), so each of their
#: moves follows ``robustness_warmup`` seconds of random goals, as on a robot that has been
#: driving.
LEARNING = ('lag_30ms', 'lag_80ms', 'slip', 'all')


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
    warmup: float = 0.0              # s of random goals driven before the move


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
    def move_runs(exp, strategies, repeats, fake=None, nodes=None, condition='', warmup=0.0,
                  first=0):
        for move in str(cfg['moves']).split(','):
            dist, turn, heading = parse_move(move)
            h0 = yaw0 if heading is None else heading
            name = f'{dist:g} m, {math.degrees(turn):.0f} deg'
            tag = f'{dist:g}m_{math.degrees(turn):.0f}deg'
            if heading is not None:
                name += f', from {math.degrees(heading):.0f} deg'
                tag += f'_from{math.degrees(heading):.0f}deg'
            for rep, strategy in ((k, st) for k in range(first, first + repeats)
                                  for st in strategies.split(',')):
                suffix = f'_r{rep}' if repeats > 1 or first else ''
                over = node_overrides(dict(cfg, start_x=cfg['goal_x'] + dist,
                                           start_y=cfg['goal_y']),
                                      strategy=strategy, frame=moves_frame(cfg),
                                      start_yaw=h0, seed=rep)
                over['fake_odometry'].update(fake or {})
                for node, values in (nodes or {}).items():
                    over[node].update(values)
                prefix = f'{exp}_{condition}_' if condition else f'{exp}_'
                runs.append(RunSpec(exp, strategy, f'{prefix}{tag}_{strategy}{suffix}',
                                    f'{condition}: {name}' if condition else name, rep,
                                    float(cfg['a_max']), True,
                                    (cfg['goal_x'], cfg['goal_y'], h0 + turn), over,
                                    warmup=warmup))

    if 'moves' in want:
        move_runs('moves', str(cfg['moves_strategies']), int(cfg['moves_repeats']))
    if 'robustness' in want:
        names = [n for n in str(cfg['robustness_conditions']).split(',') if n] or \
            list(ROBUSTNESS)
        for name in names:
            if name not in ROBUSTNESS:
                raise SystemExit(f'--set robustness_conditions: {name!r} is not one of '
                                 f'{", ".join(ROBUSTNESS)}')
            fake, nodes = ROBUSTNESS[name]
            if 'traction_limit' in fake:     # a fraction of a_max: the floor's, in m/s^2
                fake = dict(fake, traction_limit=fake['traction_limit'] * float(cfg['a_max']))
            move_runs('robustness', str(cfg['robustness_strategies']),
                      int(cfg['robustness_repeats']), fake, nodes, name,
                      float(cfg['robustness_warmup']) if name in LEARNING else 0.0,
                      int(cfg['robustness_first_seed']))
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
