"""The agent: TF and a goal in map, the delay measured while driving, its worker processes.
Node-level tests: the real executables of the colcon install, as processes, with the
config YAML, over real topics (scripts/test.sh builds and sources them)."""
import math
import os
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

import msg_defs
from msg_defs.conversions import to_sec, yaw_to_quaternion
from cambada_motion.tools.harness.probe import Probe
from graph_support import (STARTUP, pose_of, yaw_error, start, start_sim, sim_probe, ready,
                           _call, _services_ready, _children, _idle_worker)


def test_tf_in_a_namespace_and_a_goal_in_map(graphs, tmp_path, domain_id):
    """/tf carries robot2/odom -> robot2/base_link at the camera rate (25 Hz) or faster,
    stamped as odom; a goal given in ``map``, with map -> robot2/odom on /tf_static, is
    taken into odom and reached; a goal in a frame /tf does not know is refused."""
    from geometry_msgs.msg import TransformStamped
    g = start_sim(graphs, tmp_path, domain_id, namespace='/robot2')
    probe = sim_probe('probe2', '/robot2', domain_id, graphs=[g],
                      topics=(msg_defs.GROUND_TRUTH, msg_defs.ODOM, msg_defs.TF,
                              msg_defs.DIAGNOSTICS, msg_defs.CMD_VEL_EXECUTED,
                              msg_defs.PREDICTED_POSE),
                      publishes=(msg_defs.GOAL_POSE, msg_defs.TF_STATIC))
    try:
        ready(probe)
        static = TransformStamped()          # map -> robot2/odom: 2 m ahead, turned 90 deg
        static.header.frame_id, static.child_frame_id = 'map', 'robot2/odom'
        static.transform.translation.x = 2.0
        static.transform.rotation = yaw_to_quaternion(math.pi / 2)
        probe.publish(msg_defs.TF_STATIC, msg_defs.TF_STATIC.type(transforms=[static]))
        def ours():
            return [(to_sec(t.header.stamp), t) for m in probe.get(msg_defs.TF)
                    for t in m.transforms if t.header.frame_id == 'robot2/odom'
                    and t.child_frame_id == 'robot2/base_link']
        t0 = probe.now()
        # stamped at the camera's exposure: up to the sensing delay (0.12 s) behind
        assert probe.wait_for(lambda: any(s >= t0 + 2.0 for s, _ in ours()), 2.2)
        recent = [s for s, _ in ours() if s >= t0]
        assert len(recent) / (max(recent) - min(recent)) >= 24.0       # >= the camera rate
        odom_stamps = {to_sec(m.header.stamp) for m in probe.get(msg_defs.ODOM)}
        assert all(s in odom_stamps for s, _ in ours()[-20:])      # stamped as the odom
        assert probe.last(msg_defs.ODOM).header.frame_id == 'robot2/odom'
        # map (0, 1) with yaw 0 is robot2/odom (1, 2) with yaw -90 deg
        assert probe.send_goal(0.0, 1.0, 0.0, frame='map', timeout=10.0)
        assert probe.wait_for(lambda: math.dist(pose_of(probe.last(msg_defs.GROUND_TRUTH))[:2],
                                                (1.0, 2.0)) < 0.02, 10.0)
        assert yaw_error(pose_of(probe.last(msg_defs.GROUND_TRUTH))[2], -math.pi / 2) < 0.05
        probe.send_goal(0.0, 0.0, 0.0, frame='nowhere', confirm=False)
        assert probe.wait_for(lambda: 'nowhere' in (probe.diagnostic('agent', 'last_rejection')
                                                    or ''), 3.0)
    finally:
        probe.close()


def test_the_agent_measures_its_delay_while_driving(graphs, tmp_path, domain_id):
    """A robot of 0.200 s whole delay, an agent configured for 0.165 s, a camera stamping
    on receipt: driving random goals, the agent's diagnostics report the measured delay
    within 3 ms (on the simulated clock no hop adds to it), with its interval and
    state; with adapt, the delay in use follows."""
    g = start_sim(graphs, tmp_path, domain_id,
                  fake_odometry={'sensing_delay': 0.155, 'stamp_mode': 'receive'},
                  agent={'delay_estimation': 'adapt', 'use_odom_stamps': False})
    probe = sim_probe(domain_id=domain_id, graphs=[g])
    try:
        ready(probe)

        def state():
            return {k: probe.diagnostic('agent', k) for k in (
                'estimated_delay_s', 'estimated_delay_ci_s', 'delay_estimate_state',
                'delay_in_use_s')}

        def adapted():
            s = state()
            return s['delay_estimate_state'] == 'locked' and s['delay_in_use_s'] and \
                abs(float(s['delay_in_use_s']) - 0.2) < 0.004
        drive_random_goals(probe, 40.0, adapted)
        s = state()
        assert s['delay_estimate_state'] in ('converging', 'locked'), s
        assert abs(float(s['estimated_delay_s']) - 0.2) <= 0.003 + 0.002, s
        assert 0.0 <= float(s['estimated_delay_ci_s']) <= 0.003, s
        assert abs(float(s['delay_in_use_s']) - 0.2) < 0.004, s     # adapted from 0.165
    finally:
        probe.close()


def test_new_values_wait_until_the_base_is_slow(graphs, tmp_path, domain_id):
    """The robot of the test above with adapt_below_speed 0.2 m/s, driven on cmd_vel in
    circles that never come below 0.6 m/s: the agent measures the robot's 0.2 s (in
    smooth circles a lag is hard to tell from delay, so as a delay, or as a shorter
    delay and a lag beside it that sum to it), but for 3 s more of driving the delay in
    use stays the description's 0.165 s and no lag is led. Stopped, the values come in
    use: the delay in use and the lag hwcomm leads sum to 0.2 s within 5 s."""
    g = start_sim(graphs, tmp_path, domain_id,
                  fake_odometry={'sensing_delay': 0.155, 'stamp_mode': 'receive'},
                  agent={'delay_estimation': 'adapt', 'use_odom_stamps': False,
                         'adapt_below_speed': 0.2})
    probe = sim_probe(domain_id=domain_id, graphs=[g])
    try:
        ready(probe)

        def value(key):
            v = probe.diagnostic('agent', key)
            return float(v) if v else None

        def measured():               # the delay, and the lag estimated beside it
            e = value('estimated_delay_s')
            return e is not None and abs(e + (value('estimated_motor_lag_s') or 0.0)
                                         - 0.2) <= 0.005

        def answer():                 # the delay in use and the lag hwcomm leads
            return value('delay_in_use_s') + value('motor_lag_in_use_s')
        t0, in_use, until = probe.now(), [], None
        while probe.now() - t0 < 30.0 and (until is None or probe.now() < until):
            t = probe.now() - t0             # 0.6-1.0 m/s, turning at up to 1.5 rad/s
            probe.send_twist(0.8 + 0.2 * math.sin(1.3 * t), 0.0, 1.5 * math.sin(0.7 * t))
            in_use.append((value('delay_in_use_s'), value('motor_lag_in_use_s')))
            if until is None and measured():
                until = probe.now() + 3.0    # driving on 3 s after it is measured
            probe.sleep(0.02)
        assert until is not None and measured(), {k: probe.diagnostic('agent', k) for k in (
            'estimated_delay_s', 'estimated_motor_lag_s', 'estimated_traction_ms2')}
        assert {v for v in in_use if v[0] is not None} <= {(0.165, 0.0)}, set(in_use)
        assert value('delay_in_use_s') == pytest.approx(0.165)
        probe.send_twist(0.0, 0.0, 0.0)
        assert probe.wait_for(lambda: abs(answer() - 0.2) < 0.004, 5.0), \
            {k: probe.diagnostic('agent', k) for k in ('delay_in_use_s', 'motor_lag_in_use_s')}
    finally:
        probe.close()


def drive_random_goals(probe, seconds: float, done, seed: int = 3) -> None:
    """Random goals 2 m away (simulated time) until ``done()`` or ``seconds`` have passed."""
    import random
    rng = random.Random(seed)
    deadline = probe.now() + seconds
    while probe.now() < deadline and not done():
        x, y, _ = pose_of(probe.last(msg_defs.GROUND_TRUTH))
        a = rng.uniform(-math.pi, math.pi)
        goal = (max(-3, min(3, x + 2 * math.cos(a))), max(-3, min(3, y + 2 * math.sin(a))),
                rng.uniform(-math.pi, math.pi))
        probe.send_goal(*goal)
        probe.wait_for(lambda: math.dist(pose_of(probe.last(msg_defs.GROUND_TRUTH))[:2],
                                         goal[:2]) < 0.03, 6.0)


def test_the_agent_learns_the_motors_lag_and_hwcomm_leads_by_it(graphs, tmp_path, domain_id):
    """Motors that lag 80 ms behind their setpoints, unknown to the robot's nodes: with
    adapt, within 15 s of driving the agent's estimate and the lag in use come within
    8 ms of the truth, and so does hwcomm's motor_time_constant parameter (it leads by it)."""
    g = start_sim(graphs, tmp_path, domain_id, fake_odometry={'motor_time_constant': 0.08},
                  agent={'delay_estimation': 'adapt'})
    probe = sim_probe(domain_id=domain_id, graphs=[g])
    try:
        ready(probe)

        def in_use():
            v = probe.diagnostic('agent', 'motor_lag_in_use_s')
            return float(v) if v else 0.0
        drive_random_goals(probe, 15.0, lambda: abs(in_use() - 0.08) < 0.008)
        est = probe.diagnostic('agent', 'estimated_motor_lag_s')
        assert est and abs(float(est) - 0.08) < 0.008, est
        assert abs(in_use() - 0.08) < 0.008
        client = AsyncParameterClient(probe.node, 'hwcomm')
        assert client.wait_for_services(timeout_sec=5.0)
        got = _call(probe, client.get_parameters(['motor_time_constant']))
        assert got.values[0].double_value == pytest.approx(0.08, abs=0.008)   # hwcomm leads
    finally:
        probe.close()


def test_the_agent_learns_the_floors_traction_and_hwcomm_limits_to_it(graphs, tmp_path,
                                                                      domain_id):
    """A floor that transmits 2.4 of the robot's 3.0 m/s^2, unknown to the robot's nodes:
    with adapt, within 15 s of driving the agent's estimate comes within 0.1 of 2.4, and
    the acceleration limit in use, and hwcomm's max_linear_accel parameter with it, to
    traction_margin (0.97: no camera noise, no lag learned) of the estimate; the
    predictor holds the floor's lag of hwcomm's 10 ms steps, 0.005 * 0.97 = 4.85 ms
    (traction_estimation.slip_lag)."""
    from cambada_motion.core.online_delay import OnlineDelayConfig
    margin = OnlineDelayConfig().traction_margin
    g = start_sim(graphs, tmp_path, domain_id, fake_odometry={'traction_limit': 2.4},
                  agent={'delay_estimation': 'adapt'})
    probe = sim_probe(domain_id=domain_id, graphs=[g])
    try:
        ready(probe)

        def in_use():
            v = probe.diagnostic('agent', 'accel_limit_in_use_ms2')
            return float(v) if v else 3.0
        drive_random_goals(probe, 15.0, lambda: in_use() < margin * 2.5)
        est = probe.diagnostic('agent', 'estimated_traction_ms2')
        assert est and abs(float(est) - 2.4) < 0.1, est
        assert probe.wait_for(lambda: in_use() == pytest.approx(margin * float(est), abs=0.02),
                              2.0), (in_use(), est)
        client = AsyncParameterClient(probe.node, 'hwcomm')
        assert client.wait_for_services(timeout_sec=5.0)
        got = _call(probe, client.get_parameters(['max_linear_accel']))
        assert got.values[0].double_value == pytest.approx(in_use(), abs=0.02)

        def slip_lag():
            return float(probe.diagnostic('agent', 'slip_lag_in_use_s') or 0.0)
        assert probe.wait_for(lambda: slip_lag() > 0.0, 3.0)
        assert slip_lag() == pytest.approx(0.005 * in_use() / float(est), abs=3e-4)
    finally:
        probe.close()


def test_a_killed_agent_leaves_no_worker_behind(graphs, tmp_path, domain_id):
    """The agent's delay estimation and time_optimal's plan optimiser run in worker
    processes. An agent killed with SIGKILL (a crash) takes them along instead of leaving
    orphans (66 MB each for the estimation's). The optimiser reports itself ready in the
    agent's diagnostics, runs at PLAN_WORKER_NICE, and its plans drive the robot
    (optimizer_taken)."""
    g = start(graphs, tmp_path, domain_id,
              agent={'delay_window': 2.0, 'strategy': 'time_optimal'},
              hwcomm={}, fake_odometry={})
    probe = Probe(domain_id=domain_id)
    try:
        ready(probe)
        assert probe.wait_for(lambda: probe.diagnostic('agent', 'plan_optimizer_state')
                              == 'ready', 20.0), probe.diagnostic('agent')
        agent = g.process('agent').proc.pid
        workers: list[int] = []
        goals = [0]

        def workers_up():
            if len(workers) < 2:
                goals[0] += 1
                probe.send_goal(3.0 if goals[0] % 2 else 0.0, 0.0, 0.0, confirm=False)
            workers[:] = _children(agent)
            return len(workers) >= 2
        deadline = time.monotonic() + 30.0
        while not workers_up() and time.monotonic() < deadline:
            probe.wait_for(lambda: False, 2.0)    # drive back and forth meanwhile
        assert len(workers) >= 2, f'the agent started workers {workers}, not both'
        # the optimiser's worker: nice -5 beside an agent under SCHED_FIFO, 5 beside one
        # on the normal scheduler (PLAN_WORKER_NICE)
        nice = -5 if os.geteuid() == 0 else 5

        def spawned(pid):
            try:
                with open(f'/proc/{pid}/cmdline') as f:
                    return 'spawn_main' in f.read()    # not multiprocessing's tracker
            except OSError:
                return False

        def optimiser_niced():
            idle = _idle_worker(agent)
            others = [w for w in workers if w != idle and spawned(w)]
            return idle is not None and len(others) == 1 and \
                os.getpriority(os.PRIO_PROCESS, others[0]) == nice
        assert probe.wait_for(optimiser_niced, 10.0), \
            [(w, os.getpriority(os.PRIO_PROCESS, w)) for w in workers]
        assert probe.wait_for(lambda: int(probe.diagnostic('agent', 'optimizer_taken') or 0)
                              >= 1, 10.0), probe.diagnostic('agent')
        g.kill('agent')
        assert probe.wait_for(lambda: not any(os.path.exists(f'/proc/{w}') for w in workers),
                              5.0), f'orphaned worker(s) {workers}'
        restarted = time.monotonic()
        g.restart('agent')
        # up again (its diagnostics) before the fixture stops it: a SIGINT during its
        # imports would end it with KeyboardInterrupt, not a clean exit
        assert probe.wait_for(lambda: probe.diagnostics('agent', restarted), 30.0)
    finally:
        probe.close()


def test_the_delay_worker_starts_with_the_agent_and_runs_on_idle_time(graphs, tmp_path,
                                                                      domain_id):
    """The delay estimation's worker is started with the agent, before any goal: its own
    start (its imports, before it can lower its priority) must not fall on the first
    motion. Then every thread of it runs SCHED_IDLE: in the team benchmark the lazily
    started worker took the CPU from the agents. (Its one BLAS thread: test_process.py.)"""
    g = start(graphs, tmp_path, domain_id, agent={'delay_estimation': 'monitor'}, only=True)
    agent = g.process('agent').proc.pid
    probe = Probe(domain_id=domain_id)
    try:
        assert probe.wait_for(lambda: _idle_worker(agent), STARTUP), \
            f'no SCHED_IDLE worker among {_children(agent)}'
    finally:
        probe.close()


def test_turning_the_delay_estimation_on_starts_its_worker_at_once(graphs, tmp_path,
                                                                   domain_id):
    """Off at start: no worker. Turned on by the parameter: the worker starts then, not at
    the first estimate of a motion, and runs SCHED_IDLE."""
    g = start(graphs, tmp_path, domain_id, agent={'delay_estimation': 'off'}, only=True)
    agent = g.process('agent').proc.pid
    probe = Probe(domain_id=domain_id)
    try:
        client = AsyncParameterClient(probe.node, 'agent')
        assert _services_ready(probe, client)
        assert _idle_worker(agent) is None, 'a worker with the estimation off'
        res = _call(probe, client.set_parameters([Parameter('delay_estimation',
                                                            value='monitor')]))
        assert res.results[0].successful, res.results[0].reason
        assert probe.wait_for(lambda: _idle_worker(agent), STARTUP), \
            f'no SCHED_IDLE worker among {_children(agent)}'
    finally:
        probe.close()


def test_a_goal_without_odometry_is_said_on_the_console_once(graphs, tmp_path, domain_id):
    g = start(graphs, tmp_path, domain_id, agent={}, only=True)
    probe = Probe(domain_id=domain_id)
    try:
        assert probe.wait_for(probe.goal_subscribed, STARTUP)
        said = 'no odom has come yet'

        def log():
            return g.process('agent').log()
        for _ in range(3):          # until the reader has matched; then twice more
            probe.send_goal(1.0, 0.0, 0.0, confirm=False)
            probe.wait_for(lambda: said in log(), 1.0)
        probe.send_goal(2.0, 0.0, 0.0, confirm=False)
        assert probe.wait_for(lambda: log().count('new goal') >= 2, 5.0), log()
        assert log().count(said) == 1, log()
    finally:
        probe.close()
