"""Fault injection into the running graph (the real executables, real topics), one test
per fault of the README's "Safety" section. Each runs a drill of
:mod:`cambada_motion.sim.faults` (``fault_drill`` prints the same measurements) and
asserts its checks: the robot stops within the stated bound, nothing non-finite reaches
a wheel setpoint or a CAN frame, the nodes stay alive, recover, and exit 0."""
import pytest

from cambada_motion.sim import faults


@pytest.mark.parametrize('name', list(faults.DRILLS))
def test_fault_drill(name, tmp_path, domain_id):
    result = faults.DRILLS[name](str(tmp_path), domain_id)
    print(f'\n{name}: {result.measured}')
    failed = [k for k, ok in result.checks.items() if not ok]
    assert not failed, f'{name}: failed checks {failed}; measured {result.measured}'
    assert result.exit_codes and all(c == 0 for c in result.exit_codes.values()), \
        result.exit_codes
