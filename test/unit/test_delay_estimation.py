"""The delay estimator on synthetic recordings with a known delay.

The truth comes from the simulated robot (:class:`OmniPlant`, integrated on its own),
not from the estimator's dead reckoning, so the two are checked against each other.
"""
import math

import numpy as np
import pytest

from cambada_motion.core.delay_estimation import (arc, command_trajectory, estimate_delay,
                                                   excitation)
from cambada_motion.core.geometry import Pose2D, integrate_twist
from cambada_motion.core.kinematics import OmniKinematics
from cambada_motion.core.plant import OmniPlant, PlantConfig


def recording(actuation, sensing, *, duration=8.0, cmd_rate=100.0, fps=25.0, noise_xy=0.0,
              noise_yaw=0.0, seed=0, motion=excitation, tau=0.0):
    """Executed commands and the poses a camera delivers (stamped on arrival)."""
    kin = OmniKinematics()
    plant = OmniPlant(PlantConfig(actuation_delay=actuation, motor_time_constant=tau,
                                  max_wheel_speed=1e3), kin, Pose2D(1.0, -2.0, 0.3), 0.0)
    t_cmd = np.arange(0.0, duration, 1.0 / cmd_rate)
    vx, vy, w = motion(t_cmd)
    for tc, a, b, c in zip(t_cmd, vx, vy, w):
        plant.command(tc, kin.inverse(a, b, c))
    t_arr = np.arange(0.5, duration, 1.0 / fps)     # arrival times of the frames
    rng = np.random.default_rng(seed)
    poses = []
    for ta in t_arr:
        p = plant.advance_to(ta - sensing)
        poses.append((p.x, p.y, p.theta))
    poses = np.array(poses)
    poses[:, :2] += rng.normal(0.0, noise_xy, size=(len(t_arr), 2)) if noise_xy else 0.0
    poses[:, 2] += rng.normal(0.0, noise_yaw, size=len(t_arr)) if noise_yaw else 0.0
    poses[:, 2] = (poses[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return (t_cmd, vx, vy, w), (t_arr, poses[:, 0], poses[:, 1], poses[:, 2])


def test_arc_matches_integrate_twist():
    for vx, vy, w, dt in ((1.0, 0.0, 0.0, 0.1), (0.4, -0.3, 2.0, 0.25), (0.0, 0.0, -3.0, 0.5)):
        dx, dy, dth = arc(np.array(vx), np.array(vy), np.array(w), np.array(dt))
        p = integrate_twist(Pose2D(), vx, vy, w, dt)
        assert (float(dx), float(dy)) == pytest.approx((p.x, p.y), abs=1e-12)
        assert float(dth) == pytest.approx(w * dt)


def test_command_trajectory_by_hand():
    # 1 m/s forward for 1 s, then a quarter turn on the spot in 1 s, then 1 m/s forward:
    # at t = 2.5 the robot is at (1, 0.5) facing +y.
    traj = command_trajectory([0.0, 1.0, 2.0], [1.0, 0.0, 1.0], [0.0, 0.0, 0.0],
                              [0.0, math.pi / 2, 0.0])
    x, y, th = traj.at(np.array([-1.0, 0.5, 1.5, 2.5]))
    assert x == pytest.approx([0.0, 0.5, 1.0, 1.0], abs=1e-12)
    assert y == pytest.approx([0.0, 0.0, 0.0, 0.5], abs=1e-12)
    assert th == pytest.approx([0.0, 0.0, math.pi / 4, math.pi / 2], abs=1e-12)


@pytest.mark.parametrize('actuation,sensing', [(0.045, 0.12), (0.1, 0.1), (0.2, 0.05),
                                               (0.013, 0.0)])
def test_noise_free_within_a_millisecond(actuation, sensing):
    cmds, poses = recording(actuation, sensing)
    est = estimate_delay(*cmds, *poses, bootstrap=50)
    assert est.delay_s == pytest.approx(actuation + sensing, abs=1e-3)
    assert est.ci_low_s <= est.delay_s <= est.ci_high_s
    assert est.residual < 1e-4 and est.ok, est.warnings


def test_sub_frame_resolution_not_whole_frames():
    # 0.1234 s is 3.085 frames at 25 fps: the estimate is not rounded to frames.
    cmds, poses = recording(0.05, 0.0734)
    est = estimate_delay(*cmds, *poses, bootstrap=0)
    assert abs(est.delay_s - 0.1234) < 2e-4


def test_noisy_within_five_ms_and_interval_covers_truth():
    errors = []
    for seed, delay in enumerate((0.08, 0.165, 0.25)):
        cmds, poses = recording(0.045, delay - 0.045, noise_xy=0.002, noise_yaw=0.003,
                                seed=seed)
        est = estimate_delay(*cmds, *poses)
        errors.append(est.delay_s - delay)
        assert est.ci_low_s - 1e-3 <= delay <= est.ci_high_s + 1e-3
        assert est.ci_high_s - est.ci_low_s < 0.02
        assert 0.001 < est.residual_xy_m < 0.01      # the noise floor is seen
    assert max(abs(e) for e in errors) < 0.005, errors


def test_standing_still_warns():
    cmds, poses = recording(0.05, 0.1, noise_xy=0.002, motion=lambda t: (0 * t, 0 * t, 0 * t))
    est = estimate_delay(*cmds, *poses, bootstrap=50)
    assert not est.ok
    assert any('standing still' in w for w in est.warnings)


def test_constant_velocity_warns():
    cmds, poses = recording(0.05, 0.1, noise_xy=0.002,
                            motion=lambda t: (0 * t + 0.5, 0 * t, 0 * t))
    est = estimate_delay(*cmds, *poses, bootstrap=50)
    assert not est.ok and any('excite' in w for w in est.warnings), est.warnings


def test_capture_stamps_give_the_actuation_part():
    cmds, (t_arr, x, y, yaw) = recording(0.06, 0.1)
    est = estimate_delay(*cmds, t_arr - 0.1, x, y, yaw, bootstrap=0)
    assert est.delay_s == pytest.approx(0.06, abs=1e-3)


def test_bad_input_is_rejected_clearly():
    cmds, poses = recording(0.05, 0.1, duration=3.0)
    bad = list(poses)
    bad[1] = bad[1].copy()
    bad[1][3] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        estimate_delay(*cmds, *bad)
    with pytest.raises(ValueError, match='too little'):
        estimate_delay(cmds[0][:1], cmds[1][:1], cmds[2][:1], cmds[3][:1], *poses)
    with pytest.raises(ValueError, match='d_min'):
        estimate_delay(*cmds, *poses, d_min=0.3, d_max=0.2)


def _user_bag(path, storage, actuation=0.06, sensing=0.1):
    """A bag as a user's ``ros2 bag record`` writes it: receive times as log times, a pose
    topic of the user's (PoseWithCovarianceStamped, capture-stamped), in a namespace."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    Header, Time = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    g = ts.types
    (t_cmd, vx, vy, w), (t_arr, x, y, yaw) = recording(actuation, sensing, duration=6.0,
                                                       noise_xy=0.001, noise_yaw=0.002)
    t0 = 1_700_000_000.0

    def header(t, frame):
        sec = int(t)
        return Header(stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=frame)

    def vec(a=0.0, b=0.0, c=0.0):
        return g['geometry_msgs/msg/Vector3'](x=a, y=b, z=c)

    with Writer(path, version=9, storage_plugin=storage) as wr:
        cc = wr.add_connection('/robot1/cmd_vel_executed', 'geometry_msgs/msg/TwistStamped',
                               typestore=ts)
        pc = wr.add_connection('/robot1/tracker/pose', 'geometry_msgs/msg/PoseWithCovarianceStamped',
                               typestore=ts)
        rows = []
        for t, a, b, c in zip(t_cmd, vx, vy, w):
            m = g['geometry_msgs/msg/TwistStamped'](
                header=header(t0 + t, 'base_link'),
                twist=g['geometry_msgs/msg/Twist'](linear=vec(a, b), angular=vec(c=c)))
            rows.append((t0 + t + 0.0003, cc, ts.serialize_cdr(m, 'geometry_msgs/msg/TwistStamped')))
        for t, px, py, th in zip(t_arr, x, y, yaw):
            pose = g['geometry_msgs/msg/Pose'](
                position=g['geometry_msgs/msg/Point'](x=px, y=py, z=0.0),
                orientation=g['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(th / 2),
                                                              w=math.cos(th / 2)))
            m = g['geometry_msgs/msg/PoseWithCovarianceStamped'](
                header=header(t0 + t - sensing, 'odom'),
                pose=g['geometry_msgs/msg/PoseWithCovariance'](pose=pose,
                                                               covariance=np.zeros(36)))
            rows.append((t0 + t, pc, ts.serialize_cdr(
                m, 'geometry_msgs/msg/PoseWithCovarianceStamped')))
        for t, conn, raw in sorted(rows, key=lambda r: r[0]):
            wr.write(conn, int(round(t * 1e9)), raw)


@pytest.mark.parametrize('storage', ['MCAP', 'SQLITE3'])
def test_cli_on_a_users_bag(tmp_path, storage):
    import json
    import subprocess

    from rosbags.rosbag2 import StoragePlugin

    from cambada_motion.tools.harness.launcher import executable
    bag = tmp_path / f'user_{storage.lower()}'
    _user_bag(bag, getattr(StoragePlugin, storage))
    plot = tmp_path / 'cost.png'
    cmd = [executable('estimate_delay'), str(bag), '--namespace', '/robot1',
           '--pose-topic', 'tracker/pose', '--json', '--plot', str(plot)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    for k in ('delay_s', 'ci_low_s', 'ci_high_s', 'residual'):
        assert math.isfinite(out[k])
    assert out['delay_s'] == pytest.approx(0.16, abs=0.002)
    assert out['ci_low_s'] <= out['delay_s'] <= out['ci_high_s']
    assert out['stamp_lag_s'] == pytest.approx(0.1, abs=1e-6)
    assert out['pose_topic'] == '/robot1/tracker/pose' and out['ok']
    assert plot.stat().st_size > 10_000
    # with the header stamps: the actuation part; human-readable output
    proc = subprocess.run(cmd[:-3] + ['--pose-time', 'stamp', '--no-plot'], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and 'delay to the pose stamps: 60.' in proc.stdout, proc.stdout
    # a topic the bag lacks: a clear error, exit 2
    proc = subprocess.run(cmd[:2] + ['--pose-topic', 'nothing', '--no-plot'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and 'has no topic /nothing' in proc.stderr


def test_the_standard_error_is_the_sandwich_of_the_pairs_scores():
    """Two pairs whose x prediction moves 1 and 2 m per s of delay, off by +1 cm and
    -2 cm: scores 0.01 and -0.04, information 1 + 4 = 5, so
    se = sqrt(0.01^2 + 0.04^2) / 5 = 0.0082462 s; no motion: no information, inf."""
    from types import SimpleNamespace
    from cambada_motion.core.delay_estimation import _std_error
    zero = np.zeros(2)
    prob = SimpleNamespace(yaw_weight=0.25, pj=np.array([[0.0, 0, 0], [0.0, 0, 0]]),
                           predict=lambda d: (np.array([0.01, -0.02]), zero, zero))
    g = (np.array([1.0, 2.0]), zero, zero)
    assert _std_error(prob, 0.1, g) == pytest.approx(math.sqrt(0.0017) / 5)
    assert _std_error(prob, 0.1, (zero, zero, zero)) == math.inf


def test_the_standard_error_grows_with_the_cameras_noise():
    """The same excited motion: without noise the error is a few microseconds; with 1 cm
    of noise on the poses it is a millisecond or more, and the estimate lies within a few
    of them of the truth."""
    t = np.arange(0.0, 12.0, 0.01)
    vx, vy, w = excitation(t)
    traj = command_trajectory(t, vx, vy, w)
    tp = np.arange(0.5, 12.0, 0.04)
    x, y, th = traj.at(tp - 0.165)
    clean = estimate_delay(t, vx, vy, w, tp, x, y, th, d_min=0.1, d_max=0.25, bootstrap=20)
    rng = np.random.default_rng(0)
    noisy = estimate_delay(t, vx, vy, w, tp, x + rng.normal(0, 0.01, len(tp)),
                           y + rng.normal(0, 0.01, len(tp)), th, d_min=0.1, d_max=0.25,
                           bootstrap=20)
    assert clean.std_error_s < 1e-4
    assert noisy.std_error_s > 10 * clean.std_error_s
    assert abs(noisy.delay_s - 0.165) < 5 * noisy.std_error_s
