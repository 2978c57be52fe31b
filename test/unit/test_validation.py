"""Message validation, the cycle monitor, and fuzzing of validation and the HWcomm cycle
with random and non-finite input (hypothesis)."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cambada_motion.core.agent_cycle import AgentCycle
from cambada_motion.core.controller import ControllerConfig, PidGains, PoseController
from cambada_motion.core.cycle_monitor import CycleMonitor
from cambada_motion.core.geometry import Pose2D
from cambada_motion.core.hwcomm_cycle import HwcommConfig, HwcommCycle
from cambada_motion.core.kinematics import OmniKinematics
from cambada_motion.core.predictor import ExecutedCommand
from cambada_motion.core.validation import (Rejections, check_frame, check_goal_distance,
                                            check_position, check_quaternion, check_twist,
                                            check_wheels)

#: Examples per fuzz test (the closing note counts them).
FUZZ_EXAMPLES = 1000

any_float = st.floats(allow_nan=True, allow_infinity=True)
wild = st.one_of(any_float, st.sampled_from([0.0, -0.0, 1e300, -1e300, 5e-324, 1e9]))


def test_twist_names_the_field():
    assert check_twist('cmd_vel', 1.0, 0.0, 0.5, 10, 50) is None
    assert check_twist('cmd_vel', float('nan'), 0, 0, 10, 50) == \
        'cmd_vel.linear.x is nan, not a finite number'
    assert 'cmd_vel.linear.y' in check_twist('cmd_vel', 0, float('-inf'), 0, 10, 50)
    assert 'speed 1e+09 m/s is above' in check_twist('cmd_vel', 1e9, 0, 0, 10, 50)
    assert 'cmd_vel.angular.z' in check_twist('cmd_vel', 0, 0, -60, 10, 50)
    assert check_twist('cmd_vel', 6.0, 8.0, 0, 10, 50) is None          # |v| = 10: the bound


def test_quaternions():
    h = math.sqrt(0.5)
    assert check_quaternion('q', 0, 0, h, h) is None
    assert 'zero quaternion' in check_quaternion('q', 0, 0, 0, 0)
    assert 'norm 2 is not 1' in check_quaternion('q', 0, 0, 0, 2)
    assert 'q.w is nan' in check_quaternion('q', 0, 0, 0, float('nan'))
    assert 'tilts' in check_quaternion('q', h, 0, 0, h)
    assert check_quaternion('q', 0, 0, 0, 1.005) is None                # within tolerance


def test_positions_frames_distances_wheels():
    assert check_position('p', 3.0, -4.0, 100) is None
    assert 'beyond' in check_position('p', 1e4, 0, 100)
    assert check_frame('goal.header', 'map', ('', 'odom')) == \
        "goal.header: frame 'map' is not known here (accepted: '', 'odom')"
    assert check_goal_distance('g', 3, 4, (0, 0), 5) is None
    assert '10000 m away' in check_goal_distance('g', 10_000, 0, None, 100)
    assert check_goal_distance('g', 103, 0, (100, 0), 5) is None        # from the robot
    assert check_wheels('w', [1, 2, 3], 3, 50) is None
    assert '2 values' in check_wheels('w', [1, 2], 3, 50)
    assert 'w.[1] is inf' in check_wheels('w', [1, float('inf'), 3], 3, 50)
    r = Rejections()
    r.add('odom', 'x'), r.add('odom', 'y'), r.add('goal_pose', 'z')
    assert r.counts['odom'] == 2 and r.total == 3 and r.last['odom'] == 'y'


def test_cycle_monitor_by_hand():
    m = CycleMonitor(0.01)
    for k in range(11):                       # 10 cycles of 10 ms, 1 ms of work each
        m.record(k * 0.01, k * 0.01 + 0.001)
    m.record(0.13, 0.131)                     # 30 ms late: an overrun
    m.record(0.14, 0.155)                     # 15 ms of work: an overrun
    w = m.window()
    assert w['overruns'] == 2 and w['cycles'] == 13
    assert w['max_interval_ms'] == pytest.approx(30.0)
    assert w['max_work_ms'] == pytest.approx(15.0)
    assert w['rate_hz'] == pytest.approx(12 / 0.14)
    assert m.window()['rate_hz'] == 0.0       # a new, empty window


def _cycle(**kw):
    return HwcommCycle(HwcommConfig(**kw), OmniKinematics())


def test_emergency_stop_is_immediate_and_latched():
    c = _cycle()
    for k in range(100):
        c.set_command(2.0, 0.0, 1.0, k * 0.01)
        out = c.step(k * 0.01)
    assert out.executed[0] > 1.5
    c.set_emergency_stop(True)
    out = c.step(1.0)
    assert out.setpoints == (0.0, 0.0, 0.0) and out.stopped
    assert not c.set_command(2.0, 0.0, 0.0, 1.005)   # commands during the stop: refused
    assert c.step(1.01).setpoints == (0.0, 0.0, 0.0)
    c.set_emergency_stop(False)
    out = c.step(1.02)                        # the old command was forgotten
    assert out.setpoints == (0.0, 0.0, 0.0) and out.stale
    c.set_command(2.0, 0.0, 0.0, 1.025)
    out = c.step(1.03)                        # from rest, through the limiter
    assert 0.0 < out.executed[0] <= 3.0 * 0.01 + 1e-9


def test_hold_zero_restarts_from_rest():
    c = _cycle()
    for k in range(100):
        c.set_command(2.0, 0.0, 0.0, k * 0.01)
        c.step(k * 0.01)
    assert c.step(1.0, hold_zero=True).setpoints == (0.0, 0.0, 0.0)
    c.set_command(2.0, 0.0, 0.0, 1.005)
    assert c.step(1.01).executed[0] == pytest.approx(0.03)


def test_agent_refuses_stale_and_duplicated_input_and_resets_after_a_gap():
    a = AgentCycle(PoseController(ControllerConfig(PidGains(4.0), PidGains(6.0))), 0.05,
                   feedback_timeout=0.5)
    assert a.on_pose(Pose2D(), 1.0) and not a.on_pose(Pose2D(1, 0, 0), 1.0)
    assert not a.on_pose(Pose2D(1, 0, 0), 0.5) and a.sensed == Pose2D()
    assert a.on_executed(ExecutedCommand(1.0, 1, 0, 0))
    assert not a.on_executed(ExecutedCommand(1.0, 1, 0, 0))            # duplicated
    assert not a.on_executed(ExecutedCommand(0.99, 1, 0, 0))           # out of order
    assert a.on_executed(ExecutedCommand(1.01, 1, 0, 0)) and len(a.history) == 2
    assert a.on_executed(ExecutedCommand(2.0, 0, 0, 0))                # hwcomm restarted
    assert len(a.history) == 1 and a.resets == 1
    a.set_goal(Pose2D(5, 0, 0))
    assert not a.feedback_stale(2.1)
    a.step(3.0, 0.04)                                                   # hwcomm silent
    assert len(a.history) == 0 and a.resets == 2


@settings(max_examples=FUZZ_EXAMPLES, deadline=None)
@given(vx=wild, vy=wild, w=wild, q=st.tuples(wild, wild, wild, wild), x=wild, y=wild)
def test_fuzz_validation_never_raises_and_passes_only_finite(vx, vy, w, q, x, y):
    err = check_twist('t', vx, vy, w, 10.0, 50.0)
    if err is None:
        assert all(math.isfinite(v) for v in (vx, vy, w))
        assert math.hypot(vx, vy) <= 10.0 and abs(w) <= 50.0
    qe = check_quaternion('q', *q)
    if qe is None:
        assert all(math.isfinite(v) for v in q)
        assert abs(math.sqrt(sum(v * v for v in q)) - 1.0) <= 0.01
    pe = check_position('p', x, y, 1e4)
    if pe is None:
        assert math.isfinite(x) and math.isfinite(y)
        assert max(abs(x), abs(y)) <= 1e4
    if check_wheels('w', [vx, vy, w], 3, 100.0) is None:
        assert all(math.isfinite(v) and abs(v) <= 100.0 for v in (vx, vy, w))
    # a goal passes only when it is a finite distance within the bound (NaN never passes)
    if check_goal_distance('g', x, y, (vx, vy), 100.0) is None:
        assert math.hypot(x - vx, y - vy) <= 100.0


@settings(max_examples=FUZZ_EXAMPLES, deadline=None)
@given(cmds=st.lists(st.tuples(wild, wild, wild, st.floats(0.0, 0.05), st.booleans()),
                     min_size=1, max_size=60),
       limiter=st.sampled_from(['classic', 'direction_priority']),
       frame=st.sampled_from(['body', 'world']))
def test_fuzz_hwcomm_cycle_outputs_only_finite_bounded_setpoints(cmds, limiter, frame):
    """Whatever reaches the core (the nodes validate first), the setpoints and the
    executed twist stay finite and within C. (The limiters' budget: test_limiters.)"""
    c = _cycle(limiter=limiter, limiter_frame=frame, max_wheel_speed=44.0)
    t = 0.0
    for vx, vy, w, dt, estop in cmds:
        c.set_command(vx, vy, w, t)
        c.set_emergency_stop(estop and dt < 0.002)
        t += dt
        out = c.step(t)
        assert all(math.isfinite(v) and abs(v) <= 44.0 + 1e-9 for v in out.setpoints)
        assert all(math.isfinite(v) for v in out.executed)


# --- the HWcomm cycle over the parameter ranges the node accepts ---------------------------

def _hwcomm_specs():
    from cambada_motion.nodes import hwcomm_params as node   # the declared ranges (imports rclpy)
    return node, {p.name: p for p in node.PARAMS}


@st.composite
def accepted_hwcomm_values(draw):
    """A parameter set hwcomm accepts: every number drawn from its declared range (the
    ends included), the choices and switches at random, then the node's combination
    check (which refuses what the cycle cannot run)."""
    from hypothesis import assume
    node, spec = _hwcomm_specs()
    values = {p.name: p.default for p in spec.values()}
    for name in ('cycle_period', 'max_linear_accel', 'max_angular_accel', 'max_wheel_speed',
                 'robot_radius', 'wheel_radius', 'cmd_timeout'):
        p = spec[name]
        values[name] = draw(st.floats(p.lo, p.hi))
    p = spec['wheel_angles']
    values['wheel_angles'] = draw(st.lists(st.floats(p.lo, p.hi), min_size=3, max_size=3))
    for name in ('limiter', 'limiter_frame'):
        values[name] = draw(st.sampled_from(spec[name].choices))
    for name in ('chord_arc', 'saturation_scaling'):
        values[name] = draw(st.booleans())
    assume(node.check_values(values) is None)
    return values


finite_cmd = st.floats(-1e4, 1e4)   # beyond every accepted max_cmd_*_speed


@settings(max_examples=FUZZ_EXAMPLES, deadline=None)
@given(values=accepted_hwcomm_values(),
       cmds=st.lists(st.tuples(finite_cmd, finite_cmd, finite_cmd, st.floats(0.0, 1.0),
                               st.booleans()), min_size=1, max_size=30))
def test_fuzz_hwcomm_cycle_never_raises_over_the_accepted_parameters(values, cmds):
    """Any accepted parameter set, any finite input, any timing (late cycles, extra
    cycles): no exception, setpoints finite and within C."""
    from cambada_motion.nodes.params import robot_from
    node, _ = _hwcomm_specs()
    cfg = node.hwcomm_config(values)
    cycle = HwcommCycle(cfg, robot_from(values).kinematics())
    bound = cfg.max_wheel_speed * (1.0 + 1e-9)
    t = 0.0
    for vx, vy, w, gap, fresh in cmds:
        if fresh:
            cycle.set_command(vx, vy, w, t)
        t += gap * cfg.cycle_period * 3.0
        out = cycle.step(t)
        assert all(math.isfinite(v) and abs(v) <= bound for v in out.setpoints), out
        assert all(math.isfinite(v) for v in out.executed)


def test_a_long_cycle_with_a_large_angular_budget_stays_defined():
    """The review's reproducer: cycle_period 0.1 and max_angular_accel 1000 are accepted;
    the limiter then allows w = 40 rad/s, alpha would be 2.0. The rotation is scaled back to
    what the wheels can make (C r / R = 11 rad/s) with the whole command."""
    node, _ = _hwcomm_specs()
    values = {p.name: p.default for p in node.PARAMS}
    values.update(cycle_period=0.1, max_angular_accel=1000.0)
    assert node.check_values(values) is None
    c = HwcommCycle(node.hwcomm_config(values), OmniKinematics())
    c.set_command(0.0, 0.0, 40.0, 0.0)
    out = c.step(0.0)
    assert out.executed[2] == pytest.approx(44.0 * 0.05 / 0.2)
    assert out.saturation_factor == pytest.approx(11.0 / 40.0)
    c.set_command(1.0, 0.0, 40.0, 0.05)   # with translation: scaled together, within C
    out = c.step(0.1)
    assert max(abs(v) for v in out.setpoints) <= 44.0 + 1e-9
    # a period the compensation cannot take is refused by the core and by the node alike
    values['cycle_period'] = 0.3
    assert 'chord-arc' in node.check_values(values)
    with pytest.raises(ValueError, match='chord-arc'):
        HwcommCycle(node.hwcomm_config(values), OmniKinematics())


def test_the_agent_drops_its_goal_on_an_emergency_stop_and_refuses_goals_until_the_release():
    a = AgentCycle(PoseController(ControllerConfig(PidGains(4.0), PidGains(6.0))), 0.045)
    a.on_pose(Pose2D(), 1.0)
    assert a.set_goal(Pose2D(9.0, 0.0, 0.0))
    assert a.step(1.01, 0.04).command[0] > 0.0
    assert a.set_emergency_stop(True) == Pose2D(9.0, 0.0, 0.0)   # dropped, and said which
    assert a.goal is None and a.step(1.05, 0.04) is None
    assert not a.set_goal(Pose2D(5.0, 0.0, 0.0)) and a.goal is None
    assert a.set_emergency_stop(False) is None
    assert a.step(1.1, 0.04) is None          # released: idle, the old goal does not return
    assert a.set_goal(Pose2D(5.0, 0.0, 0.0)) and a.step(1.15, 0.04).command[0] > 0.0
