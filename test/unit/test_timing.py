"""The timing model (core/agent_cycle.py; docs/timing.md): each delay is
counted once, from stamps. The values come from the package's config file, as the nodes
get them, so a hand-kept copy of a delay fails here."""
import math
import os
from dataclasses import replace

import pytest
import yaml

from cambada_motion.core.agent_cycle import AgentCycle
from cambada_motion.core.compensation import chord_velocity
from cambada_motion.core.controller import PoseController
from cambada_motion.core.geometry import Pose2D, wrap_angle
from cambada_motion.core.hwcomm_cycle import HwcommCycle
from cambada_motion.core.kinematics import OmniKinematics
from cambada_motion.core.plant import OmniPlant
from cambada_motion.core.predictor import CommandHistory, ExecutedCommand, predict_pose
from cambada_motion.core.simulation import simulate
from cambada_motion.nodes import agent_params as agent
from cambada_motion.nodes import fake_odometry_params as fake_odometry
from cambada_motion.nodes import hwcomm_params as hwcomm
from cambada_motion.nodes.params import robot_from

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'cambada_motion.yaml')


def node_values(node: str) -> dict:
    """The parameters ``node`` gets from the config file: ``/**`` then ``/**/node``."""
    with open(CONFIG) as f:
        doc = yaml.safe_load(f)
    values = dict(doc['/**']['ros__parameters'])
    values.update(doc.get(f'/**/{node}', {}).get('ros__parameters', {}))
    return values


AGENT, HWCOMM, ROBOT = node_values('agent'), node_values('hwcomm'), node_values('fake_odometry')


def kinematics() -> OmniKinematics:
    return robot_from(HWCOMM).kinematics()


def controller(**kw) -> PoseController:
    return PoseController(replace(agent.controller_config(AGENT), **kw))


def agent_cycle(**kw) -> AgentCycle:
    return AgentCycle(controller(**kw), AGENT['actuation_delay'])


def hwcomm_cycle(**kw) -> HwcommCycle:
    return HwcommCycle(replace(hwcomm.hwcomm_config(HWCOMM), **kw), kinematics())


def plant(start=Pose2D()) -> OmniPlant:
    return OmniPlant(fake_odometry.plant_config(ROBOT), kinematics(), start)


def test_the_agent_and_the_robot_share_one_bus_to_wheel_delay():
    assert AGENT['actuation_delay'] == ROBOT['actuation_delay']


def test_executed_commands_act_from_their_bus_stamp_plus_the_bus_to_wheel_delay():
    """1 m/s put on the bus at t = 0: at 0.15 s the robot is at 0.15 - d_a; the predictor
    (agent's lag) must say the same (it said 0.100 m with a lag of 0.05 s)."""
    d_a = ROBOT['actuation_delay']
    robot = plant()
    wheels = kinematics().inverse(1.0, 0.0, 0.0)
    robot.command(0.0, wheels)
    true_x = robot.advance_to(0.15).x
    assert true_x == pytest.approx(0.15 - d_a, abs=1e-9)     # 0.105 m
    agent = agent_cycle()
    hist = CommandHistory()
    hist.add(ExecutedCommand(0.0, *kinematics().forward(wheels)))
    pred = predict_pose(Pose2D(), 0.0, 0.15, hist, agent.actuation_delay)
    assert pred.x == pytest.approx(true_x, abs=1e-9)


def test_hwcomm_wait_is_counted_once_in_heading():
    """Rotating at 4 rad/s, a command for world direction 0 computed at t = 1.0 s reaches
    the bus at HWcomm's cycle 5 ms later: the velocity then points at 0 deg over the floor
    once it takes effect (it pointed at -1.15 deg with the wait counted twice)."""
    w = 4.0
    hw = hwcomm_cycle(max_linear_accel=100.0, max_angular_accel=1000.0, limiter='classic')
    robot = plant()
    agent = agent_cycle(constant_angular_speed=w, max_speed=0.5, approach_decel=0.0)
    agent.set_goal(Pose2D(100.0, 0.0, 0.0))
    t = 0.5
    hw.set_command(0.0, 0.0, w, t)
    while t < 0.995:                     # HWcomm cycles at 0.50, 0.51, ..., 0.99
        out = hw.step(t)
        robot.command(t, out.setpoints)
        agent.on_executed(ExecutedCommand(t, *out.executed))
        hw.set_command(0.0, 0.0, w, t)
        t = round(t + 0.01, 9)
    t_sensed = 0.88
    agent.on_pose(robot.advance_to(t_sensed), t_sensed)
    now = 1.0
    cmd = agent.step(now, 0.04).command
    hw.set_command(*cmd, now)
    s = 1.005                            # the first HWcomm cycle after the command
    out = hw.step(s)
    robot.command(s, out.setpoints)
    theta = robot.advance_to(s + ROBOT['actuation_delay'] + 1e-9).theta   # when it acts
    lx, ly = chord_velocity(*out.executed, hw.config.cycle_period)
    direction = wrap_angle(theta + math.atan2(ly, lx))
    assert abs(math.degrees(direction)) < 0.02


def _line_deviation(trace, start: Pose2D, goal: Pose2D) -> float:
    dx, dy = goal.x - start.x, goal.y - start.y
    n = math.hypot(dx, dy)
    return max(abs((p.x - start.x) * dy - (p.y - start.y) * dx) / n for p in trace.true_pose)


def _closed_loop(frame: str, trigger: str, on_cmd: bool, hop: float, offset: float):
    start, goal = Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(170.0))
    tr = simulate(agent_cycle(), hwcomm_cycle(limiter_frame=frame), plant(start),
                  agent_period=AGENT['control_period'], camera_period=1.0 / ROBOT['camera_rate'],
                  sensing_delay=ROBOT['sensing_delay'], duration=4.0, goal=goal, hop=hop,
                  hwcomm_offset=offset, agent_trigger=trigger, hwcomm_on_cmd=on_cmd)
    assert tr.true_pose[-1].distance_to(goal) < 0.02          # it got there
    errors = [p.distance_to(q) for tt, p, q in tr.predictions if tt > 0.2]
    headings = [abs(wrap_angle(p.theta - q.theta)) for tt, p, q in tr.predictions if tt > 0.2]
    return tr, errors, headings, _line_deviation(tr, start, goal)


@pytest.mark.parametrize('frame', ['body', 'world'])
@pytest.mark.parametrize('trigger,on_cmd', [('timer', False), ('odom', True)])
def test_noise_free_closed_loop_predicts_exactly(frame, trigger, on_cmd):
    """Agent, HWcomm and the plant in virtual time with a 5 ms HWcomm phase and a 0.5 ms
    hop per message: the prediction equals the true pose at its stamp (the wrong lag left
    3.7-7.6 mm at worst here), and with the world-frame limiter the path stays on the line
    (0.1 mm; 1.8 cm with the wait counted twice)."""
    _, errors, headings, dev = _closed_loop(frame, trigger, on_cmd, hop=0.0005, offset=0.005)
    assert len(errors) > 50
    assert max(errors) < 0.2e-3                      # the hop alone: far below a millimetre
    assert max(headings) < math.radians(0.05)
    if frame == 'world':
        assert dev < 0.001


def test_event_driven_loop_puts_each_command_on_the_bus_after_one_hop():
    tr, *_ = _closed_loop('world', 'odom', True, hop=0.0005, offset=0.005)
    waits = [bus - t for t, bus in tr.command_to_bus]
    assert len(waits) > 50 and max(waits) == pytest.approx(0.0005, abs=1e-9)
    period = HWCOMM['cycle_period']
    gaps = [b - a for a, b in zip(tr.t, tr.t[1:])]
    assert max(gaps) <= period + 1e-9                 # the regular cycle goes on
    assert all(b - a >= period - 1e-9 for a, b in zip(tr.t, tr.t[2:]))  # <= 2 per period
    tr, *_ = _closed_loop('world', 'timer', False, hop=0.0005, offset=0.005)
    assert max(bus - t for t, bus in tr.command_to_bus) == pytest.approx(0.005, abs=1e-9)


def test_single_delay_mode_without_stamps():
    """use_odom_stamps false: the pose taken as true at receipt - (delay - d_a), with the
    agent's configured delay (the paper's 0.165 s): the prediction is off by the hop alone."""
    start, goal = Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(170.0))
    delay = AGENT['sensing_delay'] + AGENT['actuation_delay']     # the paper's 0.165 s
    tr = simulate(agent_cycle(), hwcomm_cycle(limiter_frame='world'), plant(start),
                  agent_period=AGENT['control_period'], camera_period=1.0 / ROBOT['camera_rate'],
                  sensing_delay=ROBOT['sensing_delay'], duration=4.0, goal=goal, hop=0.0005,
                  agent_trigger='odom', hwcomm_on_cmd=True, single_delay=delay)
    errors = [p.distance_to(q) for tt, p, q in tr.predictions if tt > 0.2]
    assert len(errors) > 50 and max(errors) < 2e-3          # 0.5 ms at up to 2.2 m/s
    assert tr.true_pose[-1].distance_to(goal) < 0.02


@pytest.mark.parametrize('strategy', ['pid', 'time_optimal'])
def test_a_known_motor_lag_is_led_by_hwcomm(strategy):
    """3 m with a 170 deg turn on motors that lag 80 ms (first order): taken for an
    instant response the path leaves the line by over 10 cm and overshoots; with the robot
    description's motor_time_constant hwcomm leads the setpoints (the agent is unchanged)
    and the path stays within 1 cm of the line, without overshoot, as fast as without lag."""
    start, goal = Pose2D(3.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(170.0))
    tau = 0.08
    result = {}
    for lag, led in ((0.0, 0.0), (tau, 0.0), (tau, tau)):
        lagging = OmniPlant(replace(fake_odometry.plant_config(ROBOT), motor_time_constant=lag),
                            kinematics(), start)
        tr = simulate(agent_cycle(strategy=strategy),
                      hwcomm_cycle(limiter_frame='world', motor_time_constant=led), lagging,
                      agent_period=AGENT['control_period'],
                      camera_period=1.0 / ROBOT['camera_rate'],
                      sensing_delay=ROBOT['sensing_delay'], duration=4.0, goal=goal,
                      hop=0.0005, hwcomm_offset=0.005, agent_trigger='odom', hwcomm_on_cmd=True)
        assert tr.true_pose[-1].distance_to(goal) < 0.02
        arrival = next(t for t, p in zip(tr.t, tr.true_pose) if p.distance_to(goal) < 0.02)
        result[lag, led] = (_line_deviation(tr, start, goal),
                            max(0.0, -min(p.x for p in tr.true_pose)), arrival)
    free, unknown, known = result[0, 0], result[tau, 0], result[tau, tau]
    assert unknown[0] > 0.1 and unknown[1] > 0.1, unknown
    assert known[0] < 0.01 and known[1] < 0.002, known
    assert known[2] < free[2] + 0.05, (known, free)


def test_through_a_camera_dropout_the_agent_steers_on_its_prediction():
    """The 4 m / 45 deg move with frames lost for 0.3 s while it brakes: the agent's
    fallback cycles (1.1 periods after the last cycle) keep the robot braking on time: no
    overshoot, as without the dropout."""
    from cambada_motion.core import simulation
    start, goal = Pose2D(4.0, 0.0, 0.0), Pose2D(0.0, 0.0, math.radians(45.0))
    lost = lambda t, pose: None if 2.0 <= t < 2.3 else pose       # noqa: E731
    over = {}
    for name, camera in (('none', None), ('dropout', lost)):
        tr = simulate(agent_cycle(), hwcomm_cycle(limiter_frame='world'), plant(start),
                      agent_period=AGENT['control_period'],
                      camera_period=1.0 / ROBOT['camera_rate'],
                      sensing_delay=ROBOT['sensing_delay'], duration=4.0, goal=goal,
                      hop=0.0005, hwcomm_offset=0.005, agent_trigger='odom',
                      hwcomm_on_cmd=True, camera=camera)
        assert tr.true_pose[-1].distance_to(goal) < 0.02
        over[name] = max(0.0, -min(p.x for p in tr.true_pose))
    assert over['dropout'] < 0.002 and over['none'] < 0.002, over
    assert simulation.FALLBACK_DELAY == 1.1
    fallback = [t for t, *_ in tr.predictions if 2.12 < t - AGENT['actuation_delay'] < 2.42]
    assert len(fallback) >= 6            # the 0.3 s gap is bridged by cycles of its own
