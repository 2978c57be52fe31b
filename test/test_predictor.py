"""The predictor (paper §3): the floor-plus-remainder window, the formula, the stamps."""
import math

import pytest

from cambada_motion.core.agent_cycle import AgentCycle
from cambada_motion.core.controller import ControllerConfig, PidGains, PoseController
from cambada_motion.core.geometry import Pose2D, wrap_angle
from cambada_motion.core.hwcomm_cycle import HwcommConfig, HwcommCycle
from cambada_motion.core.kinematics import OmniKinematics
from cambada_motion.core.plant import OmniPlant, PlantConfig
from cambada_motion.core.predictor import (CommandHistory, ExecutedCommand, paper_window,
                                           predict_lockstep, predict_pose)
from cambada_motion.core.simulation import simulate


def test_window_by_hand():
    n, rem = paper_window(0.165, 0.04)
    assert n == 4 and rem == pytest.approx(0.005)
    # an exact multiple: 0.12 / 0.04 = 2.9999999999999996 in floating point
    n, rem = paper_window(0.12, 0.04)
    assert n == 3 and rem == pytest.approx(0.0, abs=1e-12)
    assert paper_window(0.03, 0.04) == (0, pytest.approx(0.03))


def test_lockstep_formula_by_hand():
    # oldest command (1, 0) is in effect when the pose was sensed; the 4 newest are (0, 1).
    cmds = [ExecutedCommand(0.0, 5.0, 0.0, 0.0), ExecutedCommand(0.0, 1.0, 0.0, 0.0)] + \
        [ExecutedCommand(0.0, 0.0, 1.0, 0.0)] * 4
    p = predict_lockstep(Pose2D(), cmds, 0.165, 0.04)
    assert (p.x, p.y) == pytest.approx((0.005, 0.16))   # rem*1 and 4*0.04*1
    p = predict_lockstep(Pose2D(1.0, 2.0, 0.5), [ExecutedCommand(0, 0, 0, 1.0)] * 6, 0.165, 0.04)
    assert p.theta == pytest.approx(0.665) and (p.x, p.y) == (1.0, 2.0)


def test_exact_multiple_keeps_every_cycle():
    cmds = [ExecutedCommand(0.0, 1.0, 0.0, 0.0)] * 3
    assert predict_lockstep(Pose2D(), cmds, 0.12, 0.04).x == pytest.approx(0.12)


def test_stamps_reduce_to_the_paper_formula():
    dt, lag = 0.04, 0.045
    hist = CommandHistory()
    cmds = [ExecutedCommand(i * dt, 0.5 + 0.1 * i, -0.2 * i, 0.3 * (-1) ** i) for i in range(12)]
    for c in cmds:
        hist.add(c)
    now = 12 * dt                      # a new command is issued now, effective now + lag
    t_sensed = now + lag - 0.165       # the paper's single delay D = 0.165
    start = Pose2D(0.3, -0.1, 0.7)
    p_stamp = predict_pose(start, t_sensed, now + lag, hist, lag)
    p_paper = predict_lockstep(start, cmds, 0.165, dt)
    assert (p_stamp.x, p_stamp.y, p_stamp.theta) == pytest.approx(
        (p_paper.x, p_paper.y, p_paper.theta), abs=1e-12)


def test_history_refuses_the_past_and_keeps_what_is_in_effect():
    h = CommandHistory(horizon=0.1)
    assert h.add(ExecutedCommand(1.0, 1, 0, 0))
    assert not h.add(ExecutedCommand(0.5, 1, 0, 0))
    for i in range(1, 30):
        h.add(ExecutedCommand(1.0 + 0.01 * i, 1, 0, 0))
    assert len(h) == 11      # 0.1 s of commands plus the one in effect at its start
    # before any command: standing still
    assert predict_pose(Pose2D(), 0.0, 0.9, h, 0.0) == Pose2D()


def _loop(agent_period, hw_period, lag, sensing, goal, start, duration=4.0):
    kin = OmniKinematics()
    ctl = PoseController(ControllerConfig(PidGains(4.0), PidGains(6.0), max_angular_speed=4.0,
                                          approach_angular_decel=8.0))
    agent = AgentCycle(ctl, actuation_delay=lag)
    hw = HwcommCycle(HwcommConfig(cycle_period=hw_period), kin)
    plant = OmniPlant(PlantConfig(actuation_delay=lag), kin, start)
    return simulate(agent, hw, plant, agent_period=agent_period, camera_period=0.04,
                    sensing_delay=sensing, duration=duration, goal=goal)


@pytest.mark.parametrize('agent_period,hw_period', [(0.04, 0.04), (0.04, 0.01), (0.03, 0.02)])
def test_prediction_equals_the_true_pose_when_the_command_takes_effect(agent_period, hw_period):
    """Noise-free plant, matching delay: within 1 mm and 0.1 deg at every cycle."""
    tr = _loop(agent_period, hw_period, 0.045, 0.12, Pose2D(0.0, 0.0, math.pi),
               Pose2D(3.0, 0.0, 0.0))
    moving = [(tt, p, q) for tt, p, q in tr.predictions if tt > 0.3]
    assert len(moving) > 50
    assert any(q.distance_to(Pose2D(3.0, 0.0)) > 1.0 for _, _, q in moving)   # it moved
    for _, pred, true in moving:
        assert pred.distance_to(true) < 1e-3
        assert abs(wrap_angle(pred.theta - true.theta)) < math.radians(0.1)
