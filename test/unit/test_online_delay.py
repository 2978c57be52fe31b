"""core/online_delay.py: the delay measured while driving, on synthetic data (no ROS)."""
import numpy as np
import pytest

from cambada_motion.core.delay_estimation import command_trajectory, excitation
from cambada_motion.core.online_delay import (OnlineDelayConfig, OnlineDelayEstimator,
                                              WindowResult, estimate_window)

CFG = OnlineDelayConfig(window=10.0, bootstrap=50)


def feed(est, t0, t1, delay, motion):
    """Commands at 100 Hz, poses at 25 Hz received ``delay`` after the commands moved the
    robot, stamped on receipt - 0.1 (the sensing part the stamps tell)."""
    t_cmd = np.arange(t0, t1, 0.01)
    vx, vy, w = motion(t_cmd)
    for t, a, b, c in zip(t_cmd, vx, vy, w):
        est.add_command(float(t), float(a), float(b), float(c))
    return t_cmd, (vx, vy, w)


def poses_for(est, t_all, vel, t0, t1, delay):
    traj = command_trajectory(t_all, *vel)
    for t in np.arange(t0, t1, 0.04):
        x, y, th = traj.at(np.array([t - delay]))
        est.add_pose(float(t), float(t) - 0.1, float(x[0]), float(y[0]), float(th[0]))


def still(t):
    z = np.zeros_like(t)
    return z, z, z


def cruise(t):
    return np.full_like(t, 1.0), np.zeros_like(t), np.zeros_like(t)


def test_locks_on_an_excited_window_and_freezes_at_rest_and_cruising():
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    t, vel = feed(est, 0.0, 12.0, 0.2, excitation)
    poses_for(est, t, vel, 0.5, 12.0, 0.2)
    for _ in range(2):
        est.update(estimate_window(est.snapshot()))
    assert est.state == 'locked'
    assert est.estimate == pytest.approx(0.2, abs=1e-3)
    assert est.ci_half < 0.003 and est.sensing == pytest.approx(0.1)
    locked = est.estimate
    # 30 s at rest, then 20 s at constant velocity: no window excites the delay
    for motion, (a, b) in ((still, (12.0, 42.0)), (cruise, (42.0, 62.0))):
        t2, vel2 = feed(est, a, b, 0.2, motion)
        t_all = np.concatenate([t, t2])
        vel = tuple(np.concatenate([u, v]) for u, v in zip(vel, vel2))
        t = t_all
        poses_for(est, t, vel, a, b, 0.2)
        r = estimate_window(est.snapshot())
        est.update(r)
        assert not r.excited and est.state == 'no_excitation', r
        assert est.estimate == locked                 # frozen, not drifted


def test_adaptation_is_gradual_and_bounded():
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    est.update(WindowResult(0.200, 1e-3, 0.1, True, '', 100))
    assert est.step_applied(1.0, 0.0, 4.0) == pytest.approx(0.170)   # 5 ms per second
    assert est.step_applied(10.0, 0.0, 4.0) == pytest.approx(0.200)  # never past it
    est.update(WindowResult(9.0, 1e-3, 0.1, True, '', 100))          # a wild estimate
    assert est.step_applied(1000.0, 0.0, 0.25) == 0.25              # the range holds
    est.state = 'no_excitation'
    assert est.step_applied(100.0, 0.0, 4.0) == 0.25                # frozen


def test_the_delay_in_use_moves_only_toward_a_significant_estimate():
    """adapt_significance = 4 standard errors: 0.160 +- 2 ms is 5 ms from the declared
    0.165, within 8 ms, and the declared delay is held; 0.150 +- 2 ms is 15 ms away and
    contradicts it: followed at 5 ms/s, and from then on every estimate (0.155)."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)

    def window(d):
        return WindowResult(d, 0.001, 0.1, True, '', 100, std_error_s=0.002)

    est.update(window(0.160))
    assert est.step_applied(1.0, 0.0, 4.0) == pytest.approx(0.165)
    est.update(window(0.150))
    for expected in (0.160, 0.155, 0.150, 0.150):
        assert est.step_applied(1.0, 0.0, 4.0) == pytest.approx(expected)
    est.update(window(0.155))
    assert est.step_applied(1.0, 0.0, 4.0) == pytest.approx(0.155)


def test_too_little_data_gives_no_snapshot():
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    est.add_pose(0.0, 0.0, 0.0, 0.0, 0.0)
    assert est.snapshot() is None


def test_commands_that_end_before_the_poses_window_give_no_snapshot():
    """Poses 60 s newer than every command (a clock that jumped; another graph's odom):
    no window, not an error."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    for k in range(30):
        est.add_command(0.01 * k, 0.5, 0.0, 0.0)
        est.add_pose(60.0 + 0.04 * k, 60.0 + 0.04 * k - 0.1, 0.0, 0.0, 0.0)
    assert est.snapshot() is None


def test_a_window_of_constant_commands_is_judged_without_the_estimate():
    from cambada_motion.core.online_delay import quick_verdict
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    t, vel = feed(est, 0.0, 12.0, 0.2, cruise)
    poses_for(est, t, vel, 0.5, 12.0, 0.2)
    v = quick_verdict(est.snapshot())
    assert v is not None and not v.excited and 'constant velocity' in v.reason
    est2 = OnlineDelayEstimator(CFG, initial_delay=0.165)
    t, vel = feed(est2, 0.0, 12.0, 0.2, excitation)
    poses_for(est2, t, vel, 0.5, 12.0, 0.2)
    assert quick_verdict(est2.snapshot()) is None       # varying: the estimate runs


def plant_window(est: OnlineDelayEstimator, *, led: float = 0.0, lag: float = 0.0,
                 traction: float = 0.0, gain: float = 1.0, actuation: float = 0.045,
                 noise: tuple[float, float] = (0.0, 0.0), seed: int = 0) -> None:
    """10 s of the excitation (scaled by ``gain``) through hwcomm (leading by ``led``, no
    limit to speak of) into a plant with motors lagging ``lag`` on a floor of
    ``traction`` (0 = no slip), the delay 0.12 s + ``actuation`` (0.165 s), the poses
    stamped 0.12 s back, with Gaussian camera noise of ``noise`` (m, rad) std."""
    rng = np.random.default_rng(seed)
    from cambada_motion.core.geometry import Pose2D
    from cambada_motion.core.hwcomm_cycle import HwcommConfig, HwcommCycle
    from cambada_motion.core.kinematics import OmniKinematics
    from cambada_motion.core.plant import OmniPlant, PlantConfig
    kin = OmniKinematics()
    hw = HwcommCycle(HwcommConfig(chord_arc=False, motor_time_constant=led,
                                  max_linear_accel=50.0, max_angular_accel=100.0,
                                  max_wheel_speed=1e3), kin)
    plant = OmniPlant(PlantConfig(actuation_delay=actuation, motor_time_constant=lag,
                                  traction_limit=traction, max_wheel_speed=1e3,
                                  motor_timeout=0.0), kin, Pose2D())
    for t in np.arange(0.0, 10.0, 0.01):
        hw.set_command(*(gain * float(v) for v in excitation(float(t))), float(t))
        out = hw.step(float(t))
        plant.command(float(t), out.setpoints)
        est.add_command(float(t), *out.executed)
    for t in np.arange(0.5, 10.0, 0.04):
        p = plant.advance_to(t - 0.12)
        dx, dy, dth = rng.standard_normal(3) * (noise[0], noise[0], noise[1])
        est.add_pose(float(t), float(t) - 0.12, p.x + dx, p.y + dy, p.theta + dth)


@pytest.mark.parametrize('led', [0.0, 0.05])
def test_learns_the_motors_lag_and_the_delay_beside_it(led):
    """Motors lagging 80 ms behind the setpoints (a plant, not the estimator's own model),
    the delay 0.165 s: the window gives both, whether hwcomm leads the setpoints by
    nothing or by a wrong 50 ms (its setpoints then are the executed commands led, which
    the lagging plant follows); the lag in use moves toward the estimate at lag_rate."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, initial_lag=led)
    plant_window(est, led=led, lag=0.08)
    est.update(estimate_window(est.snapshot()))
    assert est.lag == pytest.approx(0.08, abs=2e-3)
    assert est.estimate == pytest.approx(0.165, abs=2e-3)
    assert est.step_lag(1.0, 0.0, 0.25) == pytest.approx(led + CFG.lag_rate)


def test_a_lag_the_delay_in_use_has_taken_in_is_still_learned():
    """A 30 ms lag nobody declared: driving, the delay in use has moved to 0.195 s
    (0.165 s and about the lag), 30 ms from the delay the lag's fit gives beside the lag.
    That fit agrees with the declared 0.165 s, so the window still gives the lag."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    est.applied = 0.195
    plant_window(est, lag=0.03)
    est.update(estimate_window(est.snapshot()))
    assert est.lag == pytest.approx(0.03, abs=2e-3)
    assert est.estimate == pytest.approx(0.165, abs=2e-3)


@pytest.mark.parametrize('seed', [0, 3, 5])
def test_under_camera_noise_the_lag_is_fitted_at_the_declared_delay(seed):
    """Motors lagging 30 ms; a first noisy window gave 24 ms, which hwcomm leads and the
    delay in use (0.172 s) has taken the rest of. Under 1 cm and 1 deg of camera noise the
    joint fit of lag and delay wanders along the ridge on which more lag and less delay
    cancel (0 ms / 0.193 s, 15.7 ms / 0.178 s, 39.6 ms / 0.158 s for these seeds), and
    tells the lag apart too weakly to count. The declared 0.165 s explains the window
    about as well, and the lag fitted at it is within 3 ms of the 30 ms, with the delay
    beside it within 2 ms of 0.165 s."""
    from cambada_motion.core.lag_estimation import estimate_lag
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, initial_lag=0.024)
    est.lag, est.applied = 0.024, 0.172
    plant_window(est, led=0.024, lag=0.03, noise=(0.01, np.radians(1.0)), seed=seed)
    snap = est.snapshot()
    joint = estimate_lag(snap['t_cmd'], snap['vx'], snap['vy'], snap['w'], snap['t_recv'],
                         snap['x'], snap['y'], snap['yaw'], d_min=snap['d_min'],
                         d_max=snap['d_max'], led=snap['led'], delay=0.165)
    assert abs(joint.tau_s - 0.03) > 0.009
    assert joint.contrast < CFG.lag_update_contrast * joint.residual
    assert joint.cost <= CFG.lag_delay_cost * joint.residual
    r = estimate_window(snap)
    assert r.lag_s == pytest.approx(0.03, abs=3e-3)
    assert r.delay_s == pytest.approx(0.165, abs=2e-3)


def test_a_delay_longer_than_declared_is_no_lag():
    """Motors without lag, the delay 0.185 s where the description declares 0.165 s (the
    delay in use has learned it). The declared delay would need a lag of about 20 ms, but
    fits the noise-free window far worse than the joint fit: the window shows no lag."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    est.applied = 0.185
    plant_window(est, actuation=0.065)
    r = estimate_window(est.snapshot())
    assert np.isnan(r.lag_s)
    assert r.delay_s == pytest.approx(0.185, abs=2e-3)


def test_a_delay_longer_than_declared_on_a_known_floor_is_no_lag():
    """The same 0.185 s on a floor of 1.5 known: at the declared delay the window shows a
    lag, which the joint fit, far better, does not: the window shows no lag and gives
    the delay."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, a_max=3.0)
    est.traction, est.traction_applied, est.applied = 1.5, 0.97 * 1.5, 0.185
    plant_window(est, actuation=0.065, traction=1.5, gain=1.5)
    r = estimate_window(est.snapshot())
    assert np.isnan(r.lag_s)
    assert r.delay_s == pytest.approx(0.185, abs=2e-3)


def test_a_window_that_does_not_show_the_lag_is_fitted_with_the_one_known():
    """The 30 ms lag known from an earlier window; this window's own lag fit is refused
    (its delay, 0.165 s, is 85 ms from both the delay in use and the declared one, set
    to 0.25 s here). The delay is still fitted on the commands as the known lag makes
    them: 0.165 s, not the 0.195 s the lag would add to a fit without it."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.25)
    est.lag = 0.03
    plant_window(est, lag=0.03)
    r = estimate_window(est.snapshot())
    assert np.isnan(r.lag_s)
    assert r.delay_s == pytest.approx(0.165, abs=2e-3)


def test_the_delay_in_use_keeps_the_part_of_a_known_lag_hwcomm_does_not_lead():
    """0.19 s in use, taking in a lag nobody declared. A window gives the lag, 30 ms, and
    beside it a delay of 0.16 s: with hwcomm leading nothing yet the predictor still needs
    0.16 + 0.03 = 0.19 s. A second later hwcomm leads 20 ms (lag_rate) of it, so the
    robot answers 20 ms sooner: 0.17 s, at once, not at adapt_rate."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.19)
    est.update(WindowResult(0.16, 1e-3, 0.12, True, '', 200, lag_s=0.03, model_lag_s=0.03))
    assert est.target() == pytest.approx(0.19)
    assert est.step_lag(1.0, 0.0, 0.25) == pytest.approx(0.02)
    assert est.applied == pytest.approx(0.17)
    assert est.step_applied(1.0, 0.02, 0.5) == pytest.approx(0.17)
    assert est.step_lag(1.0, 0.0, 0.25) == pytest.approx(0.03)
    assert est.step_applied(1.0, 0.02, 0.5) == pytest.approx(0.16)
    # learned before the delay in use took it in (still the declared 0.165 s): the lead
    # leaves it be, short of the 0.16 + 0.03 - 0.02 = 0.17 s now needed, and it moves up
    fresh = OnlineDelayEstimator(CFG, initial_delay=0.165)
    fresh.update(WindowResult(0.16, 1e-3, 0.12, True, '', 200, lag_s=0.03, model_lag_s=0.03))
    fresh.step_lag(1.0, 0.0, 0.25)
    assert fresh.applied == pytest.approx(0.165)
    assert fresh.step_applied(1.0, 0.02, 0.5) == pytest.approx(0.17)


def test_the_lag_is_the_median_of_the_last_windows_that_showed_it():
    """Noisy windows fit 30, 8, 29, 12 and 28 ms: the lag is their median, 28 ms, not the
    last one; a sixth window's 31 ms pushes the first out (8, 12, 28, 29, 31: 28 ms)."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    for lag in (0.03, 0.008, 0.029, 0.012, 0.028):
        est.update(WindowResult(0.165, 1e-3, 0.12, True, '', 200, lag_s=lag, model_lag_s=lag))
    assert est.lag == pytest.approx(0.028)
    est.update(WindowResult(0.165, 1e-3, 0.12, True, '', 200, lag_s=0.031, model_lag_s=0.031))
    assert est.lag == pytest.approx(0.028)


def test_motors_without_lag_show_none():
    """The same window from motors without lag: the lag's fit lies below LAG_MIN, so the
    window shows no lag, and the delay is the whole 0.165 s."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165)
    plant_window(est)
    r = estimate_window(est.snapshot())
    est.update(r)
    assert np.isnan(r.lag_s) and est.lag is None
    assert r.delay_s == pytest.approx(0.165, abs=2e-3)


def test_learns_the_floors_traction_where_the_wheels_slip():
    """The excitation at 1.5 times its size asks up to about 3 m/s^2 of the base over the
    floor; a floor that transmits 1.5 slips: the window gives 1.5 (the plant's own slip,
    1 ms steps, not the estimator's model) and the delay beside it, and the limit in use
    moves from the robot's 3.0 toward 0.97 * 1.5 at 1 m/s^2 per second (no camera
    noise, no lag learned: traction_margin). A floor that holds gives none, and the
    limit stays a_max."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, a_max=3.0)
    plant_window(est, traction=1.5, gain=1.5)
    est.update(estimate_window(est.snapshot()))
    assert est.traction == pytest.approx(1.5, abs=0.05)
    assert est.estimate == pytest.approx(0.165, abs=2e-3)
    assert est.step_traction(1.0) == pytest.approx(2.0)
    assert est.step_traction(10.0) == pytest.approx(0.97 * est.traction)
    firm = OnlineDelayEstimator(CFG, initial_delay=0.165, a_max=3.0)
    plant_window(firm, gain=1.5)
    firm.update(estimate_window(firm.snapshot()))
    assert firm.traction is None and firm.step_traction(10.0) == 3.0
    assert firm.estimate == pytest.approx(0.165, abs=2e-3)
    # the predictor's share: the window's 10 ms holds at the limit in use on that floor
    # (slip_lag: hold / 2 * limit / traction); none on the floor that holds
    assert est.slip_lag(est.traction_applied) == pytest.approx(0.005 * 0.97, rel=1e-6)
    assert firm.slip_lag(3.0) == 0.0


def test_slip_beside_a_lag_a_little_off_is_still_learned():
    """Motors lagging 30 ms, hwcomm leading a learned 40 ms, the delay in use 0.17 s, and
    a floor of 1.5 under commands asking about 3 m/s^2: without the slip the window's
    error hardly changes with the delay, and the slip's own fit puts the delay more than
    lag_delay_agreement from the one in use. The window is a slipping one all the same:
    it gives the traction, and the delay fitted on what the floor makes."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, initial_lag=0.04, a_max=3.0)
    est.lag, est.applied = 0.04, 0.17
    plant_window(est, led=0.04, lag=0.03, traction=1.5, gain=1.5, noise=(0.01, 0.0175))
    r = estimate_window(est.snapshot())
    assert r.excited, r.reason
    assert r.traction == pytest.approx(1.5, abs=0.1)
    # hwcomm leads 10 ms more than the motors lag: the robot answers 0.155 s after
    assert r.delay_s == pytest.approx(0.155, abs=0.005)


def _known_slip_window(known: float, applied: float, seed: int):
    """(snapshot, joint lag fit at the declared 0.165 s) of a window on a floor of 1.5
    known as ``known``, motors without lag, 2 mm and 0.2 deg of camera noise, the delay
    in use ``applied``."""
    from cambada_motion.core.lag_estimation import estimate_lag
    from cambada_motion.core.traction_estimation import slip_response
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, a_max=3.0)
    est.traction, est.traction_applied, est.applied = known, 0.97 * known, applied
    plant_window(est, traction=1.5, gain=1.5, noise=(0.002, np.radians(0.2)), seed=seed)
    snap = est.snapshot()
    made = slip_response(snap['t_cmd'], np.column_stack([snap['vx'], snap['vy'], snap['w']]),
                         known)
    joint = estimate_lag(snap['t_cmd'], made[:, 0], made[:, 1], made[:, 2], snap['t_recv'],
                         snap['x'], snap['y'], snap['yaw'], d_min=snap['d_min'],
                         d_max=snap['d_max'], led=snap['led'], delay=0.165)
    return snap, joint


def test_a_known_slip_the_declared_delay_explains_fits_no_lag():
    """A floor of 1.5 known, the delay in use 0.16 s. Along the ridge on which lag and
    delay cancel, the joint fit of the slipping window puts 17.5 ms of lag beside 0.147 s,
    within lag_delay_agreement of the delay in use. The declared 0.165 s explains the
    window about as well (within lag_delay_cost of the residual) with a lag below
    LAG_MIN: the window shows none, and the delay beside the known slip is the whole
    0.165 s."""
    from cambada_motion.core.online_delay import LAG_MIN
    snap, joint = _known_slip_window(1.5, 0.16, seed=2)
    assert joint.tau_s >= LAG_MIN and abs(joint.delay_s - 0.16) <= CFG.lag_delay_agreement
    assert joint.cost <= CFG.lag_delay_cost * joint.residual
    assert joint.at_delay.tau_s < LAG_MIN
    r = estimate_window(snap)
    assert r.excited, r.reason
    assert np.isnan(r.lag_s)
    assert r.delay_s == pytest.approx(0.165, abs=2e-3)


def test_a_known_slip_fits_no_lag_where_the_joint_fit_trades_delay_for_lag():
    """The floor known as 1.51, the delay in use 0.155 s. The joint fit of the window
    puts 23.8 ms of lag beside 0.142 s (delay and lag summing to the declared 0.165 s),
    within lag_delay_agreement of the delay in use and better than the declared delay by
    more than lag_delay_cost of the residual. With the slip known the declared delay
    decides all the same: the lag fitted there is below LAG_MIN, the window shows none,
    and the delay is the whole."""
    from cambada_motion.core.online_delay import LAG_MIN, _shows_lag
    snap, joint = _known_slip_window(1.51, 0.155, seed=1)
    assert _shows_lag(joint, CFG.lag_contrast)
    assert abs(joint.delay_s - 0.155) <= CFG.lag_delay_agreement
    assert joint.delay_s + joint.tau_s == pytest.approx(0.165, abs=2e-3)
    assert joint.cost > CFG.lag_delay_cost * joint.residual
    assert joint.at_delay.tau_s < LAG_MIN
    r = estimate_window(snap)
    assert r.excited, r.reason
    assert np.isnan(r.lag_s)
    assert r.delay_s == pytest.approx(0.165, abs=2e-3)


def test_the_share_of_the_traction_in_use_falls_with_camera_noise_and_a_learned_lag():
    """0.97 of the estimate with nothing uncertain; 1 cm of camera noise takes 5 % per
    cm off it (0.92), 2 mm 1 % (0.96); a learned lag caps it at 0.92, noise or not; the
    limit in use moves to that share of the estimate."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, a_max=3.0)
    assert est.traction_share() == pytest.approx(0.97)
    assert est.traction_share(0.01) == pytest.approx(0.92)
    assert est.traction_share(0.002) == pytest.approx(0.96)
    est.traction = 2.0
    assert est.step_traction(10.0, 0.01) == pytest.approx(0.92 * 2.0)
    est.lag = 0.03
    assert est.traction_share() == pytest.approx(0.92)
    assert est.traction_share(0.02) == pytest.approx(0.87)


def test_a_traction_not_below_the_limit_in_use_is_not_taken():
    """The same slipping window with the limit already at 1.4 (below the floor's 1.5):
    an estimate of 1.5 is no slip the limit let through, so none is taken and the limit
    stays."""
    est = OnlineDelayEstimator(CFG, initial_delay=0.165, a_max=3.0)
    est.traction_applied = 1.4
    plant_window(est, traction=1.5, gain=1.5)
    r = estimate_window(est.snapshot())
    est.update(r)
    assert np.isnan(r.traction) and est.traction is None
    assert est.step_traction(10.0) == 1.4


def test_new_values_wait_for_a_slow_base_where_asked():
    """adapt_below_speed 0.2 m/s: the base's fastest point, |v| + r |w|, must be slower.
    0.1 m/s and 0.5 rad/s at r = 0.2 m: 0.2, not slower; at 0.4 rad/s: 0.18. 0: any speed."""
    from cambada_motion.core.online_delay import slow_enough
    assert not slow_enough(0.06, 0.08, 0.5, 0.2, 0.2)
    assert slow_enough(0.06, 0.08, -0.4, 0.2, 0.2)
    assert not slow_enough(2.5, 0.0, 0.0, 0.2, 0.2)
    assert slow_enough(2.5, 0.0, 4.0, 0.2, 0.0)
