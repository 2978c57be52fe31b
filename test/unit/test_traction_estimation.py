"""core/traction_estimation.py: the slip model by hand, and the plant's slip recovered."""
import numpy as np
import pytest

from cambada_motion.core.traction_estimation import slip_lag, slip_response


def test_a_step_the_floor_can_follow_is_caught_up_within_the_hold():
    """10 ms holds along x, a floor of 2.4 m/s^2 (0.024 m/s per hold). A step of 0.0216
    (hwcomm's staircase at a_max 2.16) is caught up after 0.0216 / 2.4 = 9 ms: the mean
    over the hold is 0.0216 (1 - 9 / 20) = 0.01188, and the wheels' own after it."""
    t = np.array([0.0, 0.01, 0.02, 0.03])
    twist = np.array([[0.0, 0.0, 0.0], [0.0216, 0.0, 0.0], [0.0216, 0.0, 0.0],
                      [0.0216, 0.0, 0.0]])
    made = slip_response(t, twist, 2.4)
    assert made[1, 0] == pytest.approx(0.0216 * 0.55)
    assert made[2, 0] == pytest.approx(0.0216)
    assert np.allclose(made[:, 1:], 0.0)


def test_a_step_beyond_the_floor_ramps_over_holds_and_no_slip_is_the_wheels():
    """A step of 0.05 m/s: 0.024 in the first hold (mean 0.012), the remaining 0.026 in
    the second (0.024 of it by its end: mean 0.036), the rest in the third (0.002 left,
    caught up in 0.83 ms: mean 0.05 - 0.002 * 0.0417). Without slip (inf) the wheels'."""
    t = np.arange(4) * 0.01
    twist = np.array([[0.0, 0.0, 0.0]] + [[0.05, 0.0, 0.0]] * 3)
    made = slip_response(t, twist, np.array([2.4, np.inf]))
    assert made[0, 1:, 0] == pytest.approx([0.012, 0.036, 0.05 - 0.002 * (0.5 * 0.002 / 0.024)])
    assert made[1, :, 0] == pytest.approx(twist[:, 0])


def test_below_the_traction_the_base_makes_the_staircase_late_by_the_slip_lag():
    """hwcomm's staircase at 2.16 m/s^2 in 10 ms holds on a floor of 2.4: each step of
    0.0216 m/s is made 0.55 of it in its hold (above), so the base runs 0.45 * 0.0216 =
    0.00972 m/s behind the wheels, which is 0.00972 / 2.16 = 4.5 ms of the ramp:
    hold / 2 * 2.16 / 2.4. Beyond the traction it is hold / 2 (a ramp at the traction);
    on a floor that holds, none."""
    assert slip_lag(0.01, 2.16, 2.4) == pytest.approx(0.0045)
    t = np.arange(20) * 0.01
    ramp = np.column_stack([2.16 * t, np.zeros(20), np.zeros(20)])
    made = slip_response(t, ramp, 2.4)
    assert ramp[10:, 0] - made[10:, 0] == pytest.approx(np.full(10, 2.16 * 0.0045))
    assert slip_lag(0.01, 3.0, 2.4) == pytest.approx(0.005)
    assert slip_lag(0.01, 2.16, 0.0) == 0.0
