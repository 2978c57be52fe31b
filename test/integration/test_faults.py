"""Fault injection into the running graph (the real executables, real topics), one test
per fault of the README's "Safety" section. Each runs a drill of
:mod:`cambada_motion.tools.drills.faults` (``fault_drill`` prints the same measurements) and
asserts its checks: the robot stops within the stated bound, nothing non-finite reaches
a wheel setpoint or a CAN frame, the nodes stay alive, recover, and exit 0."""
import warnings

import pytest

from cambada_motion.tools.drills import faults


@pytest.mark.parametrize('name', list(faults.DRILLS))
def test_fault_drill(name, tmp_path, domain_id):
    result = faults.DRILLS[name](str(tmp_path), domain_id)
    print(f'\n{name}: {result.measured}')
    failed = [k for k, ok in result.checks.items() if not ok]
    assert not failed, f'{name}: failed checks {failed}; measured {result.measured}'
    for check, why in result.unjudged.items():      # a timing tail on a withholding host
        warnings.warn(f'{name}: {check} not judged: {why}')
    assert result.exit_codes and all(c == 0 for c in result.exit_codes.values()), \
        result.exit_codes


def test_chaos_drill_for_half_a_minute(tmp_path, domain_id):
    """The short version of ``fault_drill --chaos 600``: 30 s of random goals with
    every fault of the table at random times (a new seed each run; the result names it),
    every invariant held throughout."""
    from cambada_motion.tools.drills.chaos import KINDS, run_chaos
    from cambada_motion.tools.drills.cli import chaos_table
    result = run_chaos(30.0, str(tmp_path), domain_id)
    print('\n' + chaos_table(result))
    failed = [k for k, ok in result.checks.items() if not ok]
    assert not failed, f'{result.fault}: failed {failed}; {result.measured}'
    assert result.ok
    # half a minute holds a third of the deck (each kind once before any repeats)
    assert result.measured['faults'] >= min(3, len(KINDS))


def test_a_short_soak(tmp_path, domain_id):
    """The short version of ``fault_drill --soak 3600``: 40 s of random goals through the
    action and the topic, a teleop burst and an emergency stop: every goal reached, memory
    steady, the bag holding every message the measuring probe got."""
    from cambada_motion.tools.drills.cli import chaos_table
    from cambada_motion.tools.drills.soak import run_soak
    result = run_soak(40.0, str(tmp_path), domain_id, seed=1)
    print('\n' + chaos_table(result))
    failed = [k for k, ok in result.checks.items() if not ok]
    assert not failed, f'{result.fault}: failed {failed}; {result.measured}'
    m = result.measured
    assert m['goals']['action'] >= 3 and m['goals']['topic'] >= 3
    assert m['teleop_bursts'] >= 1 and m['emergency_stops'] >= 1
    assert m['odom_to_can_first']['count'] > 500
