"""One HWcomm cycle: order of operations, limits, feedback, stale commands."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cambada_motion.core.geometry import Pose2D
from cambada_motion.core.hwcomm_cycle import HwcommConfig, HwcommCycle
from cambada_motion.core.kinematics import OmniKinematics
from cambada_motion.core.plant import OmniPlant, PlantConfig

KIN = OmniKinematics()


def drive(cfg, cmd, cycles, pose=Pose2D()):
    """Holds ``cmd`` on hwcomm for ``cycles`` and moves an ideal plant (no delay)."""
    hw = HwcommCycle(cfg, KIN)
    plant = OmniPlant(PlantConfig(actuation_delay=0.0, max_wheel_speed=1e9), KIN, pose)
    hw.set_command(*cmd, 0.0)
    path, outs = [pose], []
    for i in range(cycles):
        t = i * cfg.cycle_period
        out = hw.step(t)
        plant.command(t, out.setpoints)
        path.append(plant.advance_to(t + cfg.cycle_period))
        outs.append(out)
    return path, outs


@pytest.mark.parametrize('limiter', ['direction_priority', 'classic'])
def test_straight_line_while_rotating_needs_chord_arc(limiter):
    cfg = HwcommConfig(cycle_period=0.04, limiter=limiter, limiter_frame='world',
                       cmd_timeout=100.0)
    path, _ = drive(cfg, (1.0, 0.0, 3.0), 50)
    assert max(abs(p.y) for p in path) < 1e-9
    assert path[-1].x > 1.0
    cfg.chord_arc = False
    path, _ = drive(cfg, (1.0, 0.0, 3.0), 50)
    assert max(abs(p.y) for p in path) > 0.01


def test_direction_priority_slows_down_to_turn_in_the_body_frame():
    # Holding a straight line at w costs w*|v| of the budget in base_link: a_max = 3 at
    # w = 3 rad/s allows about 1 m/s; the direction-priority limiter keeps the line.
    cfg = HwcommConfig(cycle_period=0.01, limiter='direction_priority', limiter_frame='body',
                       cmd_timeout=100.0, max_angular_accel=1000.0)
    path, outs = drive(cfg, (2.0, 0.0, 3.0), 300)
    assert max(abs(p.y) for p in path) < 0.02
    speed = math.hypot(*outs[-1].executed[:2])
    assert 0.7 < speed < 1.3
    cfg.limiter = 'classic'
    path, _ = drive(cfg, (2.0, 0.0, 3.0), 300)
    assert max(abs(p.y) for p in path) > 0.1


cmds = st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-8, 8))


@settings(max_examples=60, deadline=None)
@given(st.lists(cmds, min_size=1, max_size=20), st.booleans(), st.booleans(),
       st.sampled_from(['direction_priority', 'classic']))
def test_setpoints_never_exceed_the_saturation_value(seq, chord, scaling, limiter):
    cfg = HwcommConfig(cycle_period=0.01, limiter=limiter, chord_arc=chord,
                       saturation_scaling=scaling, max_linear_accel=50.0,
                       max_angular_accel=500.0, max_wheel_speed=30.0)
    hw = HwcommCycle(cfg, KIN)
    for i, c in enumerate(seq):
        hw.set_command(*c, i * 0.05)
        for k in range(5):
            out = hw.step(i * 0.05 + k * 0.01)
            assert max(abs(v) for v in out.setpoints) <= 30.0 * (1 + 1e-9)
            assert KIN.inverse(*out.executed) == pytest.approx(out.setpoints, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(cmds, min_size=1, max_size=10))
def test_each_cycle_changes_velocity_by_at_most_a_max_dt(seq):
    # the body-frame limiter: the base_link velocity changes by at most a_max dt a cycle
    cfg = HwcommConfig(cycle_period=0.01, limiter_frame='body', chord_arc=False,
                       max_wheel_speed=1e6)
    hw = HwcommCycle(cfg, KIN)
    prev = (0.0, 0.0, 0.0)
    for i, c in enumerate(seq):
        hw.set_command(*c, i * 0.1)
        for k in range(10):
            out = hw.step(i * 0.1 + k * 0.01)
            dv = math.hypot(out.executed[0] - prev[0], out.executed[1] - prev[1])
            assert dv <= 3.0 * 0.01 * (1 + 1e-9)
            assert abs(out.executed[2] - prev[2]) <= 10.0 * 0.01 * (1 + 1e-9)
            prev = out.executed


def test_saturation_keeps_the_path_and_the_executed_twist_is_what_the_wheels_do():
    cfg = HwcommConfig(cycle_period=0.04, limiter_frame='world', max_linear_accel=1e3,
                       max_angular_accel=1e4, max_wheel_speed=20.0, cmd_timeout=100.0)
    path, outs = drive(cfg, (3.0, 0.0, 4.0), 30)
    assert outs[-1].saturation_factor < 0.6
    assert max(abs(v) for v in outs[-1].setpoints) == pytest.approx(20.0)
    vx, vy, w = outs[-1].executed
    assert w / 4.0 == pytest.approx(outs[-1].saturation_factor, rel=1e-6)   # same scale on w
    assert max(abs(p.y) for p in path) < 1e-9                              # still straight
    cfg.saturation_scaling = False
    path, _ = drive(cfg, (3.0, 0.0, 4.0), 30)
    assert max(abs(p.y) for p in path) > 0.01                              # clipping bends


def test_stale_command_decelerates_to_zero_through_the_limiter():
    cfg = HwcommConfig(cycle_period=0.01, cmd_timeout=0.2)
    hw = HwcommCycle(cfg, KIN)
    hw.set_command(1.5, 0.0, 0.0, 0.0)
    for i in range(21):                 # 0 .. 0.2 s: fresh (timeout: older than 0.2 s)
        out = hw.step(i * 0.01)
    v_before = out.executed[0]
    assert v_before == pytest.approx(0.63) and not out.stale
    speeds = []
    for i in range(21, 61):             # from 0.21 s: stale
        out = hw.step(i * 0.01)
        speeds.append(out.executed[0])
    assert out.stale
    assert all(b <= a + 1e-12 and a - b <= 0.03 + 1e-9 for a, b in zip([v_before] + speeds, speeds))
    assert speeds[-1] == pytest.approx(0.0, abs=1e-12)


def test_reconfigure_keeps_the_motion_state_and_rejects_unknown_names():
    hw = HwcommCycle(HwcommConfig(), KIN)
    hw.set_command(1.0, 0.0, 0.0, 0.0)
    for i in range(10):
        hw.step(i * 0.01)
    hw.reconfigure(HwcommConfig(limiter='classic'), KIN)
    assert hw.step(0.1).executed[0] == pytest.approx(0.33)
    with pytest.raises(ValueError):
        hw.reconfigure(HwcommConfig(limiter='magic'), KIN)
    with pytest.raises(ValueError):
        HwcommCycle(HwcommConfig(limiter_frame='map'), KIN)


def test_a_late_cycle_gets_the_budget_of_the_time_that_passed():
    cfg = HwcommConfig(cycle_period=0.01, chord_arc=False, cmd_timeout=10.0)
    hw = HwcommCycle(cfg, KIN)
    hw.set_command(2.0, 0.0, 0.0, 0.0)
    assert hw.step(0.0).executed[0] == pytest.approx(0.03)
    assert hw.step(0.01).executed[0] == pytest.approx(0.06)
    assert hw.step(0.04).executed[0] == pytest.approx(0.15)     # 30 ms late: 3 * a * dt
    assert hw.step(0.19).executed[0] == pytest.approx(0.30)     # bounded at 5 cycles
    assert hw.step(1.0).executed[0] == pytest.approx(0.03)      # a pause: from rest


def test_a_pause_of_the_cycle_longer_than_the_motor_watchdog_starts_again_from_rest():
    """hwcomm paused (e.g. 1 s inside the middleware when its agent was killed): the motor
    boards' watchdog stopped the wheels after motor_timeout, so the next cycle starts from
    rest, not from the velocity of before the pause (which it would ramp down from for
    another v / a_max while the robot drives again)."""
    cfg = HwcommConfig(cycle_period=0.01, chord_arc=False, cmd_timeout=0.5, motor_timeout=0.2)
    hw = HwcommCycle(cfg, KIN)
    t = 0.0
    for k in range(100):                    # 1 s at 1.5 m/s requested: up to speed
        t = k * 0.01
        hw.set_command(1.5, 0.0, 0.0, t)
        out = hw.step(t)
    assert out.executed[0] == pytest.approx(1.5)
    # a short pause (below the watchdog) keeps the velocity: the wheels still turn
    out = hw.step(t + 0.15)
    assert out.executed[0] == pytest.approx(1.5) and hw.pauses == 0
    t += 0.15
    # a long one, with the command stale meanwhile: zero at once, and it stays at rest
    out = hw.step(t + 1.0)
    assert hw.pauses == 1 and out.stale
    assert out.executed == pytest.approx((0.0, 0.0, 0.0)) and out.setpoints == pytest.approx((0.0, 0.0, 0.0))
    # a fresh command after a pause: from rest through the limiter (a_max dt per cycle)
    hw.set_command(1.5, 0.0, 0.0, t + 2.0)
    out = hw.step(t + 2.0)
    assert hw.pauses == 2 and out.executed[0] == pytest.approx(3.0 * 0.01)


def test_a_known_motor_lag_is_led_so_the_wheels_make_the_limited_ramp():
    """Step 6 by hand: from rest, the first cycle asks r = a_max dt forwards. Led towards
    its trend half a cycle on (1.5 r) and divided by the part of a step a first-order lag
    makes in dt (1 - exp(-dt/tau)), the setpoints are 1.5 r / (1 - exp(-0.125)) = 12.77 r.
    Lagging wheels given them make, in the mean over each cycle, the ramp that wheels
    without lag make (0.3 mm/s short), and the executed twist stays that ramp."""
    tau, dt = 0.08, 0.01
    cfg = HwcommConfig(cycle_period=dt, chord_arc=False, motor_time_constant=tau)
    hw = HwcommCycle(cfg, KIN)
    plain = HwcommCycle(HwcommConfig(cycle_period=dt, chord_arc=False), KIN)
    lagging = OmniPlant(PlantConfig(actuation_delay=0.0, motor_time_constant=tau,
                                    max_wheel_speed=1e9, motor_timeout=0.0), KIN)
    for h in (hw, plain):
        h.set_command(1.0, 0.0, 0.0, 0.0)
    r = KIN.inverse(3.0 * dt, 0.0, 0.0)
    out = hw.step(0.0)
    plain.step(0.0)
    assert out.setpoints == pytest.approx([1.5 * v / (1.0 - math.exp(-dt / tau)) for v in r])
    assert out.executed == pytest.approx((3.0 * dt, 0.0, 0.0))
    lagging.command(0.0, out.setpoints)
    errors, x_prev = [], 0.0
    for k in range(1, 45):                  # up to 1 m/s in 0.33 s, then held
        t = k * dt
        x = lagging.advance_to(t).x         # the mean over the cycle just held ...
        errors.append((x - x_prev) / dt - out.executed[0])   # ... against what it reported
        x_prev = x
        out = hw.step(t)
        assert out.executed == pytest.approx(plain.step(t).executed)
        lagging.command(t, out.setpoints)
    assert out.executed[0] == pytest.approx(1.0)
    # the first cycle starts from rest (7 mm/s short); on the ramp 0.3 mm/s; where the
    # ramp ends the trend led past it (5 mm/s for a cycle); held speed exactly
    assert max(map(abs, errors[1:32])) < 5e-4 and max(map(abs, errors)) < 0.01
    assert max(map(abs, errors[-6:])) < 1e-9


def test_a_teleop_twist_has_priority_over_the_agent_for_teleop_timeout():
    """The agent holds 1 m/s forward; teleop asks 0.5 m/s sideways: teleop drives (through
    the limiter, which takes 0.5 s to turn the velocity) while its newest twist is at most
    teleop_timeout old, then the agent's fresh command again. An emergency stop forgets the teleop twist."""
    cfg = HwcommConfig(cycle_period=0.01, chord_arc=False, teleop_timeout=0.3)
    hw = HwcommCycle(cfg, KIN)
    out = None
    for k in range(100):                    # 1 s: the agent up to speed
        hw.set_command(1.0, 0.0, 0.0, k * 0.01)
        out = hw.step(k * 0.01)
    assert out.executed[:2] == pytest.approx((1.0, 0.0))
    t = 1.0
    hw.set_teleop(0.0, 0.5, 0.0, t)
    for k in range(150):                    # 1.5 s, the agent still publishing
        t = 1.0 + k * 0.01
        hw.set_command(1.0, 0.0, 0.0, t)
        if k < 60:
            hw.set_teleop(0.0, 0.5, 0.0, t)     # teleop for 0.6 s, then silent
        out = hw.step(t)
        if k == 59:                             # the limiter has turned the robot to it
            assert hw.teleop_active(t) and out.executed[:2] == pytest.approx((0.0, 0.5))
    assert not hw.teleop_active(t)          # 0.3 s after its last twist: the agent again
    assert out.executed[0] > 0.5 and not out.stale
    hw.set_teleop(0.0, 0.5, 0.0, t)
    hw.set_emergency_stop(True)
    hw.set_emergency_stop(False)
    assert not hw.teleop_active(t) and not hw.set_teleop(math.nan, 0.0, 0.0, t)
