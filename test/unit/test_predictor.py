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
                                           predict_lockstep, predict_pose, sensed_pose)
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


def test_on_a_slippery_floor_the_base_follows_the_wheels_translation_the_slip_lag_late():
    """Below the traction the floor makes each of hwcomm's velocity steps late (the slip
    lag, 5 ms here): the base moves along the wheels' path 5 ms late, and turns as they
    do. The predictor gives the wheels' pose (where the base will be 5 ms later), from a
    sensed position that is where the wheels had it 5 ms before."""
    hist = CommandHistory()
    hist.add(ExecutedCommand(0.0, 1.0, 0.0, 0.0))        # 1 m/s ahead from the bus at 0
    hist.add(ExecutedCommand(0.1, 1.0, 0.0, 2.0))        # then on an arc, 2 rad/s
    # at 0.1 the wheels have driven 1 m/s since 0.045, the base since 0.05
    p = predict_pose(Pose2D(), 0.0, 0.1, hist, 0.045, slip_lag=0.005)
    assert (p.x, p.y, p.theta) == pytest.approx((0.055, 0.0, 0.0))
    p = sensed_pose(Pose2D(), 0.0, 0.1, hist, 0.045, slip_lag=0.005)
    assert (p.x, p.y, p.theta) == pytest.approx((0.05, 0.0, 0.0))
    # at 0.2: 0.1 m straight, then 0.055 s of the arc (radius 0.5 m); the base 5 ms of it
    # behind, with the wheels' heading
    p = predict_pose(Pose2D(), 0.0, 0.2, hist, 0.045, slip_lag=0.005)
    assert (p.x, p.y, p.theta) == pytest.approx(
        (0.1 + 0.5 * math.sin(0.11), 0.5 * (1 - math.cos(0.11)), 0.11))
    p = sensed_pose(Pose2D(), 0.0, 0.2, hist, 0.045, slip_lag=0.005)
    assert (p.x, p.y, p.theta) == pytest.approx(
        (0.1 + 0.5 * math.sin(0.1), 0.5 * (1 - math.cos(0.1)), 0.11))
    # sensed on the arc: the camera's heading is the wheels' (0.02 rad at 0.155), its
    # position theirs at 0.15 (heading 0.01), from where they drive 0.05 s of the arc
    p = predict_pose(Pose2D(1.0, 0.0, 0.02), 0.155, 0.2, hist, 0.045, slip_lag=0.005)
    a, b = 0.01, 0.11
    assert (p.x, p.y, p.theta) == pytest.approx(
        (1.0 + 0.5 * (math.sin(b) - math.sin(a)), 0.5 * (math.cos(a) - math.cos(b)), b))
    # no slip lag: the wheels' pose is the base's
    assert predict_pose(Pose2D(), 0.0, 0.2, hist, 0.045) == \
        sensed_pose(Pose2D(), 0.0, 0.2, hist, 0.045)
    assert predict_pose(Pose2D(), 0.0, 0.2, hist, 0.045).x == pytest.approx(
        0.1 + 0.5 * math.sin(0.11))


def test_history_refuses_the_past_and_keeps_what_is_in_effect():
    h = CommandHistory(horizon=0.1)
    assert h.add(ExecutedCommand(1.0, 1, 0, 0))
    assert not h.add(ExecutedCommand(0.5, 1, 0, 0))
    for i in range(1, 30):
        h.add(ExecutedCommand(1.0 + 0.01 * i, 1, 0, 0))
    assert len(h) == 11      # 0.1 s of commands plus the one in effect at its start
    # before any command: standing still
    assert predict_pose(Pose2D(), 0.0, 0.9, h, 0.0) == Pose2D()


def test_a_second_command_of_the_same_instant_replaces_the_first():
    """Two hwcomm cycles at one instant (the simulated clock: a fresh command's cycle at a
    regular one's instant): the motors take the later frame, and so does the predictor;
    the same command again is a duplicate, refused."""
    h = CommandHistory(horizon=1.0)
    assert h.add(ExecutedCommand(1.0, 0.0, 0, 0))
    assert h.add(ExecutedCommand(1.0, 0.5, 0, 0))
    assert not h.add(ExecutedCommand(1.0, 0.5, 0, 0))
    assert len(h) == 1 and h.newest == ExecutedCommand(1.0, 0.5, 0, 0)
    moved = predict_pose(Pose2D(), 1.0, 1.2, h, 0.0)
    assert moved.x == pytest.approx(0.1)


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


def test_the_pose_filter_fuses_the_camera_with_the_prediction():
    """p = prior + K (z - prior), per axis and on the wrapped heading; a jump beyond
    max_innovation is taken as measured. K is the steady-state Kalman gain: q = 1 mm,
    r = 1 cm: (sqrt(1e-12 + 4e-10) - 1e-6) / 2e-4 = 0.0951; no camera noise: 1."""
    from cambada_motion.core.pose_filter import fuse, noise_factor, steady_gain
    p = fuse(Pose2D(1.0, 2.0, 3.1), Pose2D(1.04, 1.96, -3.13), 0.25, 0.5)
    assert (p.x, p.y) == pytest.approx((1.01, 1.99))
    # heading: -3.13 is 2 pi - 6.23 = 0.0532 past 3.1; half of it
    assert p.theta == pytest.approx(3.1 + 0.5 * (2 * math.pi - 6.23))
    assert fuse(Pose2D(0.0, 0.0, 0.0), Pose2D(0.5, 0.0, 0.0), 0.25, 0.5) == Pose2D(0.5, 0.0, 0.0)
    assert steady_gain(0.001, 0.01) == pytest.approx(0.0951, abs=1e-4)
    assert steady_gain(0.001, 0.0) == 1.0 and steady_gain(0.0, 0.01) == 1.0
    assert steady_gain(0.001, float('nan')) == 1.0
    assert noise_factor(1.0) == 1.0 and noise_factor(0.25) == pytest.approx(math.sqrt(1 / 7))


def test_the_filters_gain_starts_at_one_and_settles_to_the_steady_gain():
    """P_prior = P + q^2, K = P_prior / (P_prior + r^2), P = K r^2: the first frame as it
    is (P = r^2), the second about halved (q = 1 mm, r = 1 cm: 1.01e-4 / 2.01e-4 =
    0.5025), then down to the steady state's 0.0951; no camera noise or no model: 1."""
    from cambada_motion.core.pose_filter import kalman_step, steady_gain
    k, var = kalman_step(math.inf, 0.001, 0.01)
    assert (k, var) == (1.0, pytest.approx(1e-4))
    k, var = kalman_step(var, 0.001, 0.01)
    assert k == pytest.approx(1.01e-4 / 2.01e-4) and var == pytest.approx(k * 1e-4)
    for _ in range(200):
        k, var = kalman_step(var, 0.001, 0.01)
    assert k == pytest.approx(steady_gain(0.001, 0.01), rel=1e-9)
    assert kalman_step(1e-4, 0.001, 0.0) == (1.0, 0.0)
    assert kalman_step(1e-4, 0.0, 0.01) == (1.0, pytest.approx(1e-4))
    assert kalman_step(1e-4, 0.001, float('nan')) == (1.0, 0.0)


def test_the_first_frames_error_is_averaged_away_not_carried():
    """A robot at rest whose first frame is 1 deg and 1 cm off, the frames after it exact
    (the camera says 1 deg and 1 cm of noise): 32 frames later the heading is within
    0.05 deg (the steady gain alone, K = 0.028 from the first frame, would still carry
    (1 - 0.028)^32 = 0.4 deg of it). After a jump beyond max_innovation the filter starts
    again from the new frame."""
    from cambada_motion.core.agent_cycle import AgentCycle
    from cambada_motion.core.controller import ControllerConfig, PidGains, PoseController
    ctl = PoseController(ControllerConfig(linear=PidGains(4.0), angular=PidGains(6.0)))
    core = AgentCycle(ctl, 0.045)
    std = (0.01, math.radians(1.0))
    core.on_pose(Pose2D(0.01, 0.0, math.radians(1.0)), 0.04, *std)
    for k in range(2, 34):
        core.on_pose(Pose2D(0.0, 0.0, 0.0), 0.04 * k, *std)
    assert abs(math.degrees(core.sensed.theta)) < 0.05
    assert abs(core.sensed.x) < 0.0005
    assert core.pose_noise[1] < 0.25 * std[1]
    core.on_pose(Pose2D(1.0, 0.0, 0.0), 0.04 * 34, *std)      # moved by hand
    assert core.sensed == Pose2D(1.0, 0.0, 0.0) and core.pose_noise == pytest.approx(std)
    core.on_pose(Pose2D(1.0, 0.0, 0.0), 0.04 * 35, *std)
    assert core.pose_noise[0] == pytest.approx(0.01 * math.sqrt(0.5025), rel=1e-3)


def test_the_agent_filters_camera_noise_through_the_executed_commands():
    """A robot driving at 1 m/s, its camera 1 cm noisy (and saying so): the filtered pose's
    error is about 0.3 of the camera's; a camera that reports no noise is taken as it is."""
    import random
    from cambada_motion.core.agent_cycle import AgentCycle
    from cambada_motion.core.controller import ControllerConfig, PidGains, PoseController
    ctl = PoseController(ControllerConfig(linear=PidGains(4.0), angular=PidGains(6.0)))
    errors = {}
    for sigma, said in ((0.0, 0.0), (0.01, 0.01), (0.01, 0.0)):
        core = AgentCycle(ctl, 0.045)
        rng = random.Random(1)
        err = []
        for k in range(1, 90):
            t = k * 0.04
            for j in range(4 * k - 4, 4 * k):      # hwcomm's cycles until the frame
                core.on_executed(ExecutedCommand(j * 0.01, 1.0, 0.0, 0.0))
            true_x = max(0.0, t - 0.045)
            core.on_pose(Pose2D(true_x + rng.gauss(0, sigma), rng.gauss(0, sigma), 0.0), t,
                         std_xy=said)
            if k > 20:
                err.append(math.hypot(core.sensed.x - true_x, core.sensed.y))
        errors[(sigma, said)] = math.sqrt(sum(e * e for e in err) / len(err))
    camera = 0.01 * math.sqrt(2)
    assert errors[(0.0, 0.0)] < 1e-9
    assert 0.15 * camera < errors[(0.01, 0.01)] < 0.5 * camera
    assert errors[(0.01, 0.0)] == pytest.approx(camera, rel=0.3)     # unfiltered


def test_after_lost_frames_the_prior_counts_the_periods_it_was_carried_over():
    """Frames every 40 ms, then 400 ms without one: the prior's variance grows by 10 q^2,
    not q^2 (q = 1 mm, r = 1 cm: from the steady P = 0.0951 r^2 to 0.195 r^2), so the
    frame after the gap has the gain 0.195 / 1.195 = 0.163, not the steady 0.095."""
    from cambada_motion.core.agent_cycle import AgentCycle
    from cambada_motion.core.controller import ControllerConfig, PidGains, PoseController
    from cambada_motion.core.pose_filter import kalman_step
    ctl = PoseController(ControllerConfig(linear=PidGains(4.0), angular=PidGains(6.0)))
    core = AgentCycle(ctl, 0.045)
    for k in range(1, 101):
        core.on_pose(Pose2D(), 0.04 * k, 0.01, 0.0)
    var = core.pose_noise[0] ** 2
    k10, _ = kalman_step(var, 0.001, 0.01, frames=10.0)
    k1, _ = kalman_step(var, 0.001, 0.01)
    core.on_pose(Pose2D(0.01, 0.0, 0.0), 0.04 * 110, 0.01, 0.0)
    assert core.sensed.x == pytest.approx(0.01 * k10)
    assert (k10, k1) == (pytest.approx(0.163, abs=1e-3), pytest.approx(0.0951, abs=1e-4))
