"""One robot description (core/robot.py): every consumer follows the params file's /**
section, and the core's defaults are the nodes' (no second copy of a value)."""
import dataclasses
import os
import types

import pytest
import yaml

from cambada_motion.analysis import cli as analyze
from cambada_motion.core.controller import ControllerConfig
from cambada_motion.core.hwcomm_cycle import HwcommConfig
from cambada_motion.core.plant import PlantConfig
from cambada_motion.core.robot import DEFAULT_ROBOT, FIELDS, RobotDescription
from cambada_motion.nodes import agent_params as agent
from cambada_motion.nodes import fake_odometry_params as fake_odometry
from cambada_motion.nodes import hwcomm_params as hwcomm
from cambada_motion.nodes.params import ROBOT_PARAMS
from cambada_motion.tools.drills import harness as faults
from cambada_motion.tools.experiment import spec as experiment
from cambada_motion.tools.harness.launcher import node_values

CONFIG = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'cambada_motion.yaml')
NODES = {'agent': agent, 'hwcomm': hwcomm, 'fake_odometry': fake_odometry}


def defaults(mod) -> dict:
    return {p.name: p.default for p in mod.PARAMS}


@pytest.fixture
def other_robot(tmp_path):
    """The package's config with a_max 5 m/s^2 and C 40 rad/s in its /** section."""
    with open(CONFIG) as f:
        doc = yaml.safe_load(f)
    doc['/**']['ros__parameters'].update(max_linear_accel=5.0, max_wheel_speed=40.0)
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def test_the_config_section_is_the_robot_description():
    section = node_values('none', CONFIG)
    assert set(section) == {f.name for f in FIELDS}
    assert RobotDescription.from_yaml(CONFIG) == DEFAULT_ROBOT     # the defaults are its values
    for node, mod in NODES.items():   # no node section repeats a robot quantity
        with open(CONFIG) as f:
            own = yaml.safe_load(f)[f'/**/{node}']['ros__parameters']
        assert not set(own) & {f.name for f in FIELDS}, node
        for p in mod.PARAMS:           # a node declares a robot field as the description does
            if p.name in ROBOT_PARAMS:
                ref = ROBOT_PARAMS[p.name]
                assert (p.default, p.description, p.lo, p.hi) == \
                    (ref.default, ref.description, ref.lo, ref.hi), (node, p.name)


def test_every_consumer_follows_a_max_and_c(other_robot):
    robot = RobotDescription.from_yaml(other_robot)
    assert (robot.max_linear_accel, robot.max_wheel_speed) == (5.0, 40.0)
    assert robot.rim_speed == pytest.approx(2.0)
    # the nodes, as they build their core objects from their parameter values
    ctl = agent.controller_config(node_values('agent', other_robot))
    assert (ctl.plan_linear_accel, ctl.rim_speed, ctl.max_speed) == (5.0, 2.0, 2.0)
    assert ctl.plan_linear_decel == pytest.approx(4.0) and ctl.approach_decel == pytest.approx(4.0)
    hw = hwcomm.hwcomm_config(node_values('hwcomm', other_robot))
    assert (hw.max_linear_accel, hw.max_wheel_speed) == (5.0, 40.0)
    assert fake_odometry.plant_config(node_values('fake_odometry', other_robot)) \
        .max_wheel_speed == 40.0
    # experiment: its settings, and what it gives every node
    cfg, _ = experiment.parse_settings([], other_robot)
    assert (cfg['a_max'], cfg['v_max']) == (5.0, pytest.approx(2.0))
    run = experiment.build_runs(cfg, ['fig8'])[0]
    for node in NODES:
        assert run.overrides[node]['max_wheel_speed'] == pytest.approx(40.0), node
    assert run.overrides['hwcomm']['max_linear_accel'] == 5.0
    lim = experiment.limits_of(cfg, cfg['a_max'])
    assert (lim.a_max, lim.v_max, lim.wheel_speed_limit) == (5.0, pytest.approx(2.0),
                                                            pytest.approx(40.0))
    # analyze
    args = types.SimpleNamespace(params_file=other_robot, v_max=None, a_max=None, w_max=None,
                                 alpha_max=None, delay=None, wheel_speed_limit=None)
    lim = analyze.limits(args)
    assert (lim.a_max, lim.v_max, lim.wheel_speed_limit) == (5.0, pytest.approx(2.0), 40.0)
    # the drills' stop bounds: braking v/a follows
    ours, theirs = faults.stop_bounds(CONFIG), faults.stop_bounds(other_robot)
    assert ours['dead_agent'] - theirs['dead_agent'] == pytest.approx(2.2 / 3.0 - 2.0 / 5.0)


def test_core_defaults_are_the_nodes_defaults():
    """Each core config built from the declared node defaults equals the core's own
    defaults (the PID gains have no core default worth the name and are taken from the
    node)."""
    a = agent.controller_config(defaults(agent))
    assert a == ControllerConfig(linear=a.linear, angular=a.angular)
    assert hwcomm.hwcomm_config(defaults(hwcomm)) == HwcommConfig()
    assert fake_odometry.plant_config(defaults(fake_odometry)) == PlantConfig()
    robot = RobotDescription()
    for f in FIELDS:
        value = getattr(robot, f.name)
        assert (list(value) if f.length else value) == f.default, f.name


def test_robot_description_reads_partial_sections_and_derives():
    r = RobotDescription.from_values({'wheel_radius': 0.04})
    assert r.wheel_radius == 0.04 and r.max_wheel_speed == DEFAULT_ROBOT.max_wheel_speed
    assert r.rim_speed == pytest.approx(0.04 * DEFAULT_ROBOT.max_wheel_speed)
    assert r.delay == pytest.approx(r.actuation_delay + r.sensing_delay)
    assert r.replace(max_linear_accel=7.0).max_linear_accel == 7.0
    assert dataclasses.asdict(r)['wheel_angles'] == DEFAULT_ROBOT.wheel_angles


def test_the_limiter_frame_is_one_fact_of_the_robot(tmp_path):
    """hwcomm's limiter, the agent's plans, the experiment's runs and analyze's optimum all
    take the limiter frame from the robot description: a params file that says body gives
    body to each of them, and no node declares a frame parameter of its own."""
    assert DEFAULT_ROBOT.limiter_frame == 'world'
    with open(CONFIG) as f:
        doc = yaml.safe_load(f)
    doc['/**']['ros__parameters']['limiter_frame'] = 'body'
    path = tmp_path / 'body.yaml'
    path.write_text(yaml.safe_dump(doc))
    assert hwcomm.hwcomm_config(node_values('hwcomm', str(path))).limiter_frame == 'body'
    assert agent.controller_config(node_values('agent', str(path))).plan_frame == 'body'
    for mod in NODES.values():
        assert not any('frame' in p.name and p.name != 'frame_prefix' and
                       p.name not in ROBOT_PARAMS for p in mod.PARAMS), mod.__name__
    cfg, _ = experiment.parse_settings([], str(path))
    moves = experiment.build_runs(cfg, ['moves'])
    assert {r.overrides[n]['limiter_frame'] for r in moves for n in NODES} == {'body'}
    cfg, _ = experiment.parse_settings([], CONFIG)
    moves = experiment.build_runs(cfg, ['moves'])
    assert {r.overrides[n]['limiter_frame'] for r in moves for n in NODES} == {'world'}
    with pytest.raises(ValueError):
        RobotDescription.from_values({'limiter_frame': 'map'})


def test_the_pose_filter_defaults_are_the_agents():
    from cambada_motion.core.pose_filter import PoseFilterConfig
    d = defaults(agent)
    assert (d['pose_filter_model_error'], d['pose_filter_model_error_yaw']) == \
        (PoseFilterConfig().model_error_xy, PoseFilterConfig().model_error_yaw)


def test_the_online_delay_defaults_are_the_agents():
    from cambada_motion.core.online_delay import OnlineDelayConfig
    d = defaults(agent)
    c = OnlineDelayConfig()
    assert (d['delay_window'], d['delay_adapt_rate'], d['delay_adapt_significance']) == \
        (c.window, c.adapt_rate, c.adapt_significance)
