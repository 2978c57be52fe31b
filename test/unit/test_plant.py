"""The simulated robot of fake_odometry."""
import math

import pytest

from cambada_motion.core.geometry import Pose2D
from cambada_motion.core.kinematics import OmniKinematics
from cambada_motion.core.plant import OmniPlant, PlantConfig

KIN = OmniKinematics()


def test_actuation_delay_and_exact_motion():
    plant = OmniPlant(PlantConfig(actuation_delay=0.1, motor_timeout=0.0), KIN)
    plant.command(0.0, KIN.inverse(1.0, 0.0, 0.0))
    assert plant.advance_to(0.1) == Pose2D()              # nothing before the delay
    assert plant.advance_to(1.1).x == pytest.approx(1.0)
    plant.command(1.0, KIN.inverse(0.0, 0.0, 2.0))           # effective at 1.1
    p = plant.advance_to(1.6)
    assert (p.x, p.theta) == pytest.approx((1.0, 1.0))


def test_motors_clip():
    plant = OmniPlant(PlantConfig(actuation_delay=0.0, max_wheel_speed=10.0, motor_timeout=0.0), KIN)
    plant.command(0.0, KIN.inverse(0.0, 0.0, 5.0))           # 20 rad/s per wheel
    assert plant.advance_to(1.0).theta == pytest.approx(2.5)   # 10 rad/s * 0.05 / 0.2


def test_first_order_lag():
    plant = OmniPlant(PlantConfig(actuation_delay=0.0, motor_time_constant=0.1, motor_timeout=0.0), KIN)
    plant.command(0.0, KIN.inverse(1.0, 0.0, 0.0))
    plant.advance_to(0.1)
    assert plant.body_twist[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-6)
    # x(t) = t - tau (1 - e^(-t/tau))
    assert plant.pose.x == pytest.approx(0.1 - 0.1 * (1.0 - math.exp(-1.0)), abs=1e-6)


def test_traction_limit_slips():
    plant = OmniPlant(PlantConfig(actuation_delay=0.0, traction_limit=2.0, motor_timeout=0.0), KIN)
    plant.command(0.0, KIN.inverse(2.0, 0.0, 0.0))
    plant.advance_to(0.5)
    # the floor gives 2 m/s^2: after 0.5 s the robot does 1 m/s and covered 0.25 m
    assert plant.pose.x == pytest.approx(0.25, abs=2e-3)


def test_motor_boards_stop_without_setpoints():
    from cambada_motion.core.geometry import Pose2D
    from cambada_motion.core.kinematics import OmniKinematics
    from cambada_motion.core.plant import OmniPlant, PlantConfig
    kin = OmniKinematics()
    plant = OmniPlant(PlantConfig(actuation_delay=0.05, motor_timeout=0.2), kin, Pose2D(), 0.0)
    plant.command(0.0, kin.inverse(1.0, 0.0, 0.0))     # in effect 0.05 .. 0.25, then dropped
    p = plant.advance_to(1.0)
    assert p.x == pytest.approx(0.2, abs=1e-9) and plant.body_twist == pytest.approx((0, 0, 0))
    plant.command(1.0, kin.inverse(1.0, 0.0, 0.0))     # a new one moves it again
    plant.command(1.1, kin.inverse(1.0, 0.0, 0.0))     # and keeps it moving past 1.25
    assert plant.advance_to(1.3).x == pytest.approx(0.2 + 0.25, abs=1e-9)


def test_a_late_setpoint_acts_on_receipt_in_both_of_fake_odometrys_plants():
    """fake_odometry runs the robot twice: at now (truth) and sensing_delay behind (camera).
    A setpoint received later than its stamp + actuation delay acts on receipt in both, so
    the camera sees exactly what the truth did (before, the truth plant, already past the
    effect time, started it late: the camera then saw the robot 4 cm further than it was)."""
    k = OmniKinematics()
    cfg = PlantConfig(actuation_delay=0.045, motor_timeout=0.0)
    truth, camera = OmniPlant(cfg, k, t0=10.0), OmniPlant(cfg, k, t0=10.0 - 0.12)
    wheels = k.inverse(1.0, 0.0, 0.0)
    truth.advance_to(10.1)
    camera.advance_to(10.1 - 0.12)
    # stamped 10.0, due at 10.045, received at 10.1 (55 ms late)
    for p in (truth, camera):
        p.command(10.0, wheels, t_received=10.1)
    assert truth.advance_to(11.0).x == pytest.approx(0.9)
    assert camera.advance_to(11.0).x == pytest.approx(truth.pose.x, abs=1e-12)


def test_history_gives_the_exact_past_pose():
    """The camera of fake_odometry looks into the plant's past: pose_at is exact (constant
    twist pieces integrated), also across setpoint changes and when the delay changes."""
    k = OmniKinematics()
    cfg = PlantConfig(actuation_delay=0.0, motor_timeout=0.0)
    p = OmniPlant(cfg, k, t0=0.0, history=0.5)
    ref = OmniPlant(cfg, k, t0=0.0)
    for plant in (p, ref):
        plant.command(0.0, k.inverse(1.0, 0.0, 2.0))
        plant.command(0.3, k.inverse(0.0, 1.0, -1.0))
    p.advance_to(1.0)
    for t in (0.55, 0.7, 0.95, 1.0):
        want = ref.advance_to(t)
        got, _ = p.pose_at(t)
        assert (got.x, got.y, got.theta) == pytest.approx((want.x, want.y, want.theta), abs=1e-12)
    assert p.pose_at(-1.0)[0] == Pose2D()          # before the start: at the start
    for k_ in range(1, 5):                          # more pieces: the oldest ones go
        p.command(1.0 + 0.1 * k_, k.inverse(0.5, 0.0, 0.0))
    p.advance_to(2.0)
    with pytest.raises(ValueError):
        p.pose_at(0.2)                              # older than the history kept
