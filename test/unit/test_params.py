"""Parameter validation rules and the config file (no ROS graph needed)."""
import os

import yaml

from cambada_motion.nodes import agent_params as agent
from cambada_motion.nodes import fake_odometry_params as fake_odometry
from cambada_motion.nodes import hwcomm_params as hwcomm
from cambada_motion.nodes.params import Param, check_value

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'cambada_motion.yaml')


def test_check_value():
    p = Param('x', 1.0, 'x', lo=0.0, hi=2.0)
    assert check_value(p, 1.5) is None
    assert 'above the maximum' in check_value(p, 2.5)
    assert 'finite' in check_value(p, float('nan'))
    c = Param('s', 'a', 's', choices=('a', 'b'))
    assert 'not one of' in check_value(c, 'z')
    arr = Param('v', [0.0, 1.0, 2.0], 'v', lo=-1.0, hi=3.0, length=3)
    assert 'needs 3' in check_value(arr, [1.0])
    assert 'below' in check_value(arr, [1.0, -2.0, 0.0])


def test_every_parameter_has_a_description_and_the_config_matches():
    with open(CONFIG) as f:
        cfg = yaml.safe_load(f)
    shared = cfg['/**']['ros__parameters']
    for node, mod in (('agent', agent), ('hwcomm', hwcomm), ('fake_odometry', fake_odometry)):
        section = dict(shared)
        section.update(cfg[f'/**/{node}']['ros__parameters'])
        for p in mod.PARAMS:
            assert p.description
            if p.per_robot:     # must stay out, or it would beat -p
                assert p.name not in section, f'{node}.{p.name} is per robot: not in config'
                continue
            assert p.name in section, f'{node}.{p.name} missing from config'
            assert check_value(p, section[p.name]) is None, p.name
            assert type(section[p.name]) is type(p.default), f'{node}.{p.name} type'
        names = {p.name for p in mod.PARAMS}
        extra = set(cfg[f'/**/{node}']['ros__parameters']) - names
        assert not extra, f'{node}: config has unknown parameters {extra}'


def test_the_reference_documents_every_parameter_and_topic():
    """docs/reference.md (the README links it) has a row for every parameter and topic."""
    import msg_defs
    with open(os.path.join(os.path.dirname(__file__), '..', '..', 'docs', 'reference.md')) as f:
        readme = f.read()
    for mod in (agent, hwcomm, fake_odometry):
        for p in mod.PARAMS:
            assert f'| `{p.name}` |' in readme, p.name
    for t in msg_defs.ALL_TOPICS:
        assert f'| `{t.name}` |' in readme, t.name
