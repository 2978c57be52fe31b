"""The true time optimum (analysis/optimum.py) against the closed-form bang-bang times."""
import math

import pytest

from cambada_motion.analysis.metrics import bang_bang_time
from cambada_motion.analysis.optimum import cached_minimum_time, minimum_time, move_optimum
from cambada_motion.core.robot import DEFAULT_ROBOT as R

TIGHT = dict(tol_xy=1e-6, tol_yaw=1e-6)   # arrival exactly at rest: the closed forms' case


def test_pure_rotation_is_the_angular_bang_bang():
    """A quarter turn on the spot: the wheels allow R*w <= C*r, i.e. 11 rad/s, so
    max_angular_speed (4 rad/s) and max_angular_accel bind."""
    o = minimum_time((0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2), R, **TIGHT)
    assert o.motion_s == pytest.approx(bang_bang_time(math.pi / 2, R.max_angular_speed,
                                                       R.max_angular_accel), rel=2e-3)
    assert o.time_s == pytest.approx(o.motion_s + R.actuation_delay)
    assert max(abs(w) for w in o.omega) <= R.max_angular_speed + 1e-6


@pytest.mark.parametrize('frame', ['world', 'body'])
def test_translation_along_an_idle_wheel_direction_runs_at_c_r_over_cos_30(frame):
    """Along body x the wheel at 180 deg is idle: the base reaches C*r / cos 30 deg
    (2.54 m/s with the config's wheels), not the rim speed C*r."""
    assert R.wheel_angles[1] == pytest.approx(math.pi)
    v = R.rim_speed / math.cos(math.radians(30.0))
    o = minimum_time((4.0, 0.0, math.pi), (0.0, 0.0, math.pi), R, frame=frame, **TIGHT)
    assert max(o.speed) == pytest.approx(v, rel=1e-3)
    assert o.motion_s == pytest.approx(bang_bang_time(4.0, v, R.max_linear_accel), rel=2e-3)


def test_sideways_is_slower_along_the_line_without_rotation():
    """Along body y no wheel is idle: held on the line and without rotating
    (max_angular_speed 0.01 rad/s) the base reaches only C*r there, against C*r / cos 30 deg
    along body x. (Free, the path and the wheels' common R*w term can use faster
    directions, which the free optimum does.) Holding the line never helps."""
    still = R.replace(max_angular_speed=0.01)
    tight = dict(tol_xy=1e-4, tol_yaw=1e-4, line_tolerance=1e-3)
    sideways = minimum_time((3.0, 0.0, math.pi / 2), (0.0, 0.0, math.pi / 2), still, **tight)
    along_x = minimum_time((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), still, **tight)
    assert max(sideways.speed) == pytest.approx(R.rim_speed, rel=0.01)
    assert sideways.motion_s == pytest.approx(bang_bang_time(3.0, R.rim_speed,
                                                             R.max_linear_accel), rel=0.01)
    assert sideways.motion_s > along_x.motion_s + 0.05
    free = minimum_time((3.0, 0.0, math.pi / 2), (0.0, 0.0, math.pi / 2), R, tol_xy=1e-4,
                        tol_yaw=1e-4)
    assert free.motion_s < sideways.motion_s
    m = move_optimum((3.0, 0.0, 0.0), (0.0, 0.0, math.radians(170)), R, 'world', 0.01)
    assert m['line_optimum_s'] >= m['optimum_s'] > R.actuation_delay


def test_the_cache_returns_the_same_solve(tmp_path, monkeypatch):
    monkeypatch.setenv('CAMBADA_MOTION_CACHE', str(tmp_path))
    a = cached_minimum_time((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), R)
    assert len(list(tmp_path.iterdir())) == 1
    b = cached_minimum_time((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), R)
    assert a == b
