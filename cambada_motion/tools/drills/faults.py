"""Fault drills: each fault of the README's "Safety" section injected into the running graph.

    ros2 run cambada_motion fault_drill [--only NAME ...] [--json] [--out DIR]

Every drill starts the real executables (:class:`~cambada_motion.tools.harness.launcher.RobotGraph`),
drives the simulated robot toward a goal 6 m straight ahead, injects one fault once it is
moving at 1.5 m/s, and measures on the robot's true pose (``ground_truth``), the wheel
setpoints and the CAN frames (hwcomm's ``can_log_file``) how it stopped and whether it
recovered. Each drill returns a :class:`DrillResult`: its measurements, and named checks
that the node tests (``test/integration/test_faults.py``) assert and this command prints.
"""
from __future__ import annotations

import math
import os
import signal
import time

from geometry_msgs.msg import Quaternion as Q

import msg_defs
from msg_defs.conversions import to_sec, to_stamp

from ...core.cycle_monitor import latency_summary
from ..harness.launcher import node_values, robot
from .harness import (GOAL, INJECTED_STAMP, STARTUP, STOPPED, Drill, DrillResult, cpu_stolen,
                      cpu_ticks, executed_msg, frames_checks, goal_msg, odom_msg, rss_kib,
                      speed_of, stop_bounds, twist_msg)


# --- the drills ---------------------------------------------------------------------------

def drill_bad_messages(base: str, domain_id: int, params: str | None = None) -> DrillResult:
    """NaN, Inf, absurd values, unknown frames, bad quaternions and duplicated odom, on
    every input topic, while the robot drives to its goal."""
    r = DrillResult('bad_messages', 'bad messages on goal_pose, cmd_vel, odom, '
                    'cmd_vel_executed, wheel_setpoints while moving')
    nan, inf = float('nan'), float('inf')
    with Drill(r, base, domain_id, params=params) as d:
        d.go()
        d.wait_fast()
        p = d.probe
        bad_goals = [goal_msg(nan, 0.0), goal_msg(10_000.0, 0.0), goal_msg(1.0, 1.0, frame='map'),
                     goal_msg(1.0, 1.0, Q(x=0.0, y=0.0, z=0.0, w=0.0)),
                     goal_msg(1.0, 1.0, Q(x=0.0, y=0.0, z=0.0, w=2.0)),
                     goal_msg(1.0, 1.0, Q(x=0.7071, y=0.0, z=0.0, w=0.7071))]
        bad_cmd = [twist_msg(nan), twist_msg(inf), twist_msg(0.0, -inf), twist_msg(1e9), twist_msg(0.0, 0.0, 1e6)]
        last = p.last(msg_defs.ODOM)
        bad_odom = [odom_msg(nan, 0.0, stamp=d.now()), odom_msg(0.0, 0.0, Q(x=0.0, y=0.0, z=0.0, w=0.0), d.now()),
                    odom_msg(1e9, 0.0, stamp=d.now()), odom_msg(0.0, 0.0, stamp=d.now(), frame='map')]
        bad_exec = [executed_msg(nan, INJECTED_STAMP), executed_msg(1e9, INJECTED_STAMP)]
        bad_wheels = []
        for v in ([nan, 0.0, 0.0], [1e9, 0.0, 0.0], [1.0, 2.0]):
            js = msg_defs.WHEEL_SETPOINTS.type()
            js.header.stamp = to_stamp(INJECTED_STAMP)
            js.name, js.velocity = list(msg_defs.WHEEL_JOINTS)[:len(v)], v
            bad_wheels.append(js)
        injected = {'goal_pose': 0, 'cmd_vel': 0, 'odom': 0, 'cmd_vel_executed': 0,
                    'wheel_setpoints': 0}
        # Three rounds, 150 ms apart, 2 ms between messages: the readers keep the last 10
        # messages of a topic, and a node starved of CPU for a moment (2 cores, four
        # processes) must not lose injected messages to that, or the count would not tell.
        for _ in range(3):
            for topic, msgs in ((msg_defs.GOAL_POSE, bad_goals), (msg_defs.CMD_VEL, bad_cmd),
                                (msg_defs.ODOM, bad_odom), (msg_defs.CMD_VEL_EXECUTED, bad_exec),
                                (msg_defs.WHEEL_SETPOINTS, bad_wheels)):
                for m in msgs:
                    p.publish(topic, m)
                    injected[topic.name] += 1
                    time.sleep(0.002)
            p.publish(msg_defs.ODOM, last)      # a duplicate of a real odom (same stamp)
            time.sleep(0.15)
        r.measured['injected'] = dict(injected)
        r.checks['reaches_goal'] = d.reaches()
        truth = p.get(msg_defs.GROUND_TRUTH)
        r.measured['max_deviation_m'] = max(abs(m.pose.pose.position.y) for m in truth)
        r.checks['path_within_5cm_of_line'] = r.measured['max_deviation_m'] < 0.05
        r.checks['setpoints_finite'] = d.setpoints_finite()

        def counted():
            a, h, f = (d.diag('agent', k) for k in ('rejected_goal_pose', 'rejected_odom',
                                                    'rejected_cmd_vel_executed'))
            hw = d.diag('hwcomm', 'rejected_cmd_vel')
            fo = d.diag('fake_odometry', 'setpoints_rejected')
            got = {'goal_pose': a, 'odom': h, 'cmd_vel_executed': f, 'cmd_vel': hw,
                   'wheel_setpoints': fo}
            r.measured['rejected'] = {k: int(v or 0) for k, v in got.items()}
            return all(r.measured['rejected'][k] == injected[k] for k in injected)
        r.checks['every_bad_message_rejected_and_counted'] = p.wait_for(counted, 3.0)
        # exactly the three duplicates injected (real odom and feedback come in order)
        d.probe.wait_for(lambda: int(d.diag('agent', 'out_of_order') or 0) >= 3, 3.0)
        r.measured['out_of_order'] = int(d.diag('agent', 'out_of_order') or 0)
        r.checks['duplicated_odom_refused'] = r.measured['out_of_order'] == 3
        r.checks['nodes_alive'] = d.graph.alive()
    frames_checks(d, r)
    return r


def drill_stale_odom(base: str, domain_id: int, params: str | None = None) -> DrillResult:
    """The camera goes silent while moving; it comes back after the robot stopped."""
    r = DrillResult('stale_odom', 'odometry stops while moving at 1.5 m/s, returns 1 s later')
    with Drill(r, base, domain_id, relay_odom=True, params=params) as d:
        d.fault_at_speed(lambda: d.odom_relay(False), stop_bounds(params)['stale_odom'])
        r.checks['agent_reports_stale_odom'] = d.wait_diag(
            'agent', lambda st: st.level == b'\x02' and 'odom stale' in st.message)
        d.odom_relay(True)
        r.checks['resumes_and_reaches_goal'] = d.reaches()
        r.checks['agent_ok_again'] = d.wait_diag('agent', lambda st: st.level == b'\x00')
        r.checks['setpoints_finite'] = d.setpoints_finite()
    frames_checks(d, r)
    return r


def drill_dead_agent(base: str, domain_id: int, params: str | None = None) -> DrillResult:
    """The agent is killed (SIGKILL) while moving; hwcomm brakes through the limiter."""
    r = DrillResult('dead_agent', 'agent killed (SIGKILL) at 1.5 m/s; restarted')
    with Drill(r, base, domain_id, params=params) as d:
        # cmd_timeout 0.5 s + braking v_max/a_max + the actuation + margin
        t0 = d.fault_at_speed(lambda: d.graph.kill('agent'), stop_bounds(params)['dead_agent'])
        ex = [m for m in d.probe.get(msg_defs.CMD_VEL_EXECUTED) if to_sec(m.header.stamp) >= t0]
        steps = [(a.twist.linear.x - b.twist.linear.x,
                  to_sec(b.header.stamp) - to_sec(a.header.stamp)) for a, b in zip(ex, ex[1:])]
        worst = max((dv / max(dt, 1e-3) for dv, dt in steps if dv > 0), default=0.0)
        r.measured['max_deceleration_m_s2'] = worst
        a_max = robot(params).max_linear_accel   # at a_max: no step to zero, no crawl
        r.checks['brakes_through_the_limiter'] = 0.9 * a_max <= worst <= 1.01 * a_max
        r.checks['hwcomm_reports_stale_cmd_vel'] = d.wait_diag(
            'hwcomm', lambda st: 'no fresh cmd_vel' in st.message)
        d.graph.restart('agent')
        d.go(timeout=STARTUP)         # re-sent until the new agent answers
        r.checks['restarted_agent_reaches_goal'] = d.reaches()
        r.checks['setpoints_finite'] = d.setpoints_finite()
    frames_checks(d, r)
    return r


def drill_emergency_stop(base: str, domain_id: int, params: str | None = None) -> DrillResult:
    """emergency_stop true while moving: zero setpoints at once, held; the agent drops its
    goal and refuses one sent during the stop; released, nothing moves until a new goal."""
    r = DrillResult('emergency_stop', 'emergency_stop true at 1.5 m/s, a goal sent during '
                    'the stop, released 1 s later, a new goal 1 s after the release')
    with Drill(r, base, domain_id, params=params) as d:
        p = d.probe
        d.go()
        d.wait_fast()
        # timed from before the publish, so that the publish itself counts (read after it,
        # once it gave 2.4e-07 s: hwcomm had answered while this process waited)
        t0 = d.now()
        p.publish(msg_defs.EMERGENCY_STOP, msg_defs.EMERGENCY_STOP.type(data=True))
        p.wait_for(lambda: any(to_sec(m.header.stamp) >= t0 and not any(m.velocity)
                               for m in p.get(msg_defs.WHEEL_SETPOINTS)), 2.0)
        zero = [to_sec(m.header.stamp) for m in p.get(msg_defs.WHEEL_SETPOINTS)
                if to_sec(m.header.stamp) >= t0 and not any(m.velocity)]
        r.measured['first_zero_setpoint_after_s'] = zero[0] - t0 if zero else None
        rest = d.wait_at_rest()
        stop, dist = d.stopping(t0)
        r.measured.update(stop_time_s=stop, stop_distance_m=dist)
        r.checks['zero_setpoints_within_50ms'] = bool(zero) and zero[0] - t0 <= 0.05
        bound = stop_bounds(params)['emergency_stop']
        r.measured['stop_bound_s'] = bound
        r.checks['robot_stopped'] = rest and stop is not None and stop <= bound
        r.checks['agent_drops_goal'] = d.wait_diag(
            'agent', lambda st: 'emergency stop' in st.message)
        # a goal during the stop: refused, exactly once, and never taken
        refused0 = int(d.diag('agent', 'rejected_goal_pose') or 0)
        taken0 = int(d.diag('agent', 'goals_received') or 0)
        p.send_goal(*GOAL[:2], 0.5, confirm=False)
        r.checks['goal_during_stop_refused'] = p.wait_for(
            lambda: int(d.diag('agent', 'rejected_goal_pose') or 0) == refused0 + 1, 3.0) \
            and int(d.diag('agent', 'goals_received') or 0) == taken0
        t_hold = d.now()
        p.wait_for(lambda: False, 1.0)       # held for a second
        held = [m for m in p.get(msg_defs.WHEEL_SETPOINTS) if to_sec(m.header.stamp) >= t_hold]
        r.checks['held_at_zero'] = bool(held) and all(not any(m.velocity) for m in held)
        r.checks['hwcomm_reports_emergency_stop'] = d.wait_diag(
            'hwcomm', lambda st: 'emergency stop' in st.message)
        p.publish(msg_defs.EMERGENCY_STOP, msg_defs.EMERGENCY_STOP.type(data=False))
        t_rel, mono_rel = d.now(), time.monotonic()
        r.checks['agent_idle_after_release'] = p.wait_for(lambda: any(
            'idle' in st.message for _, st in p.diagnostics('agent', since=mono_rel)), 3.0)
        p.wait_for(lambda: d.now() > t_rel + 1.0, 2.0)
        after = [m for m in p.get(msg_defs.GROUND_TRUTH) if to_sec(m.header.stamp) >= t_rel]
        cmds = [m for m in p.get(msg_defs.CMD_VEL_EXECUTED) if to_sec(m.header.stamp) >= t_rel]
        r.measured['moved_after_release_m'] = max(
            (math.dist((m.pose.pose.position.x, m.pose.pose.position.y),
                       (after[0].pose.pose.position.x, after[0].pose.pose.position.y))
             for m in after), default=None)
        r.checks['released_stays_at_rest'] = bool(after) and all(
            speed_of(m) < STOPPED for m in after) and all(
            not (m.twist.linear.x or m.twist.linear.y or m.twist.angular.z) for m in cmds)
        d.go()
        r.checks['new_goal_after_release_reached'] = d.reaches()
    frames_checks(d, r)
    return r


def drill_dead_hwcomm(base: str, domain_id: int, params: str | None = None) -> DrillResult:
    """hwcomm is killed while moving: the motor boards stop; restarted, the agent's
    predictor starts from a clean buffer and the robot goes on."""
    r = DrillResult('dead_hwcomm', 'hwcomm killed (SIGKILL) at 1.5 m/s; restarted 1 s later')
    with Drill(r, base, domain_id, params=params) as d:
        d.fault_at_speed(lambda: d.graph.kill('hwcomm'), stop_bounds(params)['dead_hwcomm'],
                         'motor_boards_stop_within_bound')
        r.checks['agent_sees_no_feedback'] = d.wait_diag(
            'agent', lambda st: 'hwcomm down' in st.message)
        r.checks['fake_robot_reports_no_setpoints'] = d.wait_diag(
            'fake_odometry', lambda st: 'no wheel setpoints' in st.message)
        # the status that first says so may come before the next cycle has cleared it
        d.wait_diag('agent', lambda st: any(kv.key == 'predictor_resets' and kv.value != '0'
                                            for kv in st.values))
        resets = int(d.diag('agent', 'predictor_resets') or 0)
        d.graph.restart('hwcomm')
        r.checks['restarted_hwcomm_reaches_goal'] = d.reaches(timeout=STARTUP)
        r.measured['predictor_resets'] = resets
        r.checks['predictor_buffer_cleared'] = resets == 1   # one kill, one reset
        r.checks['setpoints_finite'] = d.setpoints_finite()
    frames_checks(d, r)
    return r


def drill_can_faults(base: str, domain_id: int, params: str | None = None) -> DrillResult:
    """A full transmit buffer (sends time out), then the interface vanishes, then returns."""
    r = DrillResult('can_faults', 'CAN sends time out (1 s), interface gone (1.5 s), back')
    control = os.path.join(base, 'can_faults_control')
    os.makedirs(base, exist_ok=True)
    with open(control, 'w') as f:
        f.write('ok')
    ov = {'hwcomm': {'can_interface': 'fault_injection', 'can_channel': control}}

    def mode(word):
        with open(control, 'w') as f:
            f.write(word)
    with Drill(r, base, domain_id, overrides=ov, params=params) as d:
        p = d.probe
        t0 = d.fault_at_speed(lambda: mode('full'), stop_bounds(params)['can_fault'],
                              'robot_stops')
        host = cpu_ticks()
        r.checks['hwcomm_reports_can_error'] = d.wait_diag(
            'hwcomm', lambda st: st.level == b'\x02' and 'CAN' in st.message)
        p.wait_for(lambda: d.now() > t0 + 1.0, 2.0)
        mode('gone')
        t_gone = d.now()
        p.wait_for(lambda: d.now() > t_gone + 1.5, 2.5)
        ex = [to_sec(m.header.stamp) for m in p.get(msg_defs.CMD_VEL_EXECUTED)
              if to_sec(m.header.stamp) >= t0]
        gaps = latency_summary(b - a for a, b in zip(ex, ex[1:]))
        r.measured['cycle_interval_during_fault'] = gaps
        r.measured['cpu_stolen_by_host'] = stolen = cpu_stolen(host)
        # A cycle that waited for its sends (5 ms timeout each) would run every 15 ms or
        # slower: the median says so. The p99 allows two or three stalls of this shared
        # machine (one CI run: a 77 ms stall, p99 20.1 ms, median 10.0 ms).
        period_ms = 1e3 * node_values('hwcomm', params)['cycle_period']
        r.checks['control_cycle_not_blocked'] = gaps['median_ms'] <= 1.1 * period_ms
        r.judge_tail('control_cycle_tail_within_2.5_periods', gaps['p99_ms'] < 2.5 * period_ms,
                     stolen)
        mode('ok')
        t_ok = d.now()
        sent0 = int(d.diag('hwcomm', 'can_frames_sent') or 0)
        # the CAN error gone and frames sent again (a status of late cycles is no CAN fault)
        r.checks['frames_flow_again'] = p.wait_for(
            lambda: d.diag('hwcomm', 'watchdog') == 'fresh'
            and d.diag('hwcomm').level != b'\x02'
            and int(d.diag('hwcomm', 'can_frames_sent') or 0) > sent0, 5.0)
        r.measured['recovery_s'] = d.now() - t_ok
        r.measured['send_errors'] = int(d.diag('hwcomm', 'can_send_errors') or 0)
        r.measured['reopens'] = int(d.diag('hwcomm', 'can_reopens') or 0)
        # the bus is reopened after can_reopen_after failed sends in a row: so many at least
        r.checks['errors_counted_and_bus_reopened'] = r.measured['send_errors'] >= \
            node_values('hwcomm', params)['can_reopen_after'] and r.measured['reopens'] >= 1
        r.checks['reaches_goal'] = d.reaches()
        r.checks['nodes_alive'] = d.graph.alive()
    frames_checks(d, r)
    return r


def drill_load(base: str, domain_id: int, seconds: float = 5.0, params: str | None = None) -> DrillResult:
    """cmd_vel at 1 kHz, every tenth message garbage: the cycle keeps its period, every bad
    message that reached hwcomm is refused, memory flat."""
    r = DrillResult('load', f'cmd_vel at 1 kHz, one in ten garbage, for {seconds:g} s')
    with Drill(r, base, domain_id, nodes=('hwcomm', 'fake_odometry'), params=params) as d:
        p = d.probe
        pid = d.graph.process('hwcomm').proc.pid
        for _ in range(100):                 # warm up: 1 s of normal teleop
            p.send_twist(0.5, 0.0, 0.5)
            time.sleep(0.01)

        def counts():
            return (int(d.diag('hwcomm', 'cmd_vel_received') or 0),
                    int(d.diag('hwcomm', 'rejected_cmd_vel') or 0))
        # the warm-up fully counted before the baseline (diagnostics come once a second)
        p.wait_for(lambda: counts()[0] >= 100, 3.0)
        good0, bad0 = counts()
        rss0 = rss_kib(pid)
        cycles0 = int(d.diag('hwcomm', 'cycles') or 0)
        over0 = int(d.diag('hwcomm', 'overruns') or 0)
        t0 = d.now()
        good = garbage = 0
        nan = float('nan')
        junk = [twist_msg(nan), twist_msg(1e300), twist_msg(0.0, float('inf')), twist_msg(1e9),
                twist_msg(0.0, 0.0, 1e6)]
        host = cpu_ticks()
        start = time.monotonic()
        while (elapsed := time.monotonic() - start) < seconds:
            due = int(elapsed * 1000.0) + 1          # messages due at 1 kHz
            while good + garbage < due:
                if (good + garbage) % 10 == 9:
                    p.publish(msg_defs.CMD_VEL, junk[garbage % len(junk)])
                    garbage += 1
                else:
                    p.send_twist(0.5 + 0.1 * math.sin(good * 0.01), 0.0, 0.5)
                    good += 1
            time.sleep(0.002)
        t1 = d.now()
        stolen = cpu_stolen(host)
        sent = good + garbage
        # every message hwcomm took is counted, as accepted or refused: wait for the count
        p.wait_for(lambda: sum(counts()) - good0 - bad0 >= sent, 2.5)
        p.wait_for(lambda: False, 1.2)       # one more diagnostics period (nothing more)
        rss1 = rss_kib(pid)
        accepted, refused = counts()[0] - good0, counts()[1] - bad0
        lost = sent - accepted - refused     # overwritten in the KEEP_LAST reader queue
        ex = [to_sec(m.header.stamp) for m in p.get(msg_defs.CMD_VEL_EXECUTED)
              if t0 <= to_sec(m.header.stamp) <= t1]
        r.measured.update(
            cmd_vel_rate_hz=sent / (t1 - t0), good_messages=good, garbage_messages=garbage,
            accepted=accepted, rejected=refused, lost_in_queue=lost,
            cycle_rate_hz=(len(ex) - 1) / (ex[-1] - ex[0]),
            cycle_interval=latency_summary(b - a for a, b in zip(ex, ex[1:])),
            overruns=int(d.diag('hwcomm', 'overruns') or 0) - over0,
            cycles=int(d.diag('hwcomm', 'cycles') or 0) - cycles0,
            rss_kib_before=rss0, rss_kib_after=rss1, cpu_stolen_by_host=stolen)
        r.checks['cmd_vel_at_1khz'] = r.measured['cmd_vel_rate_hz'] >= 900
        # the cycle keeps its period on average (rate), and no cycle comes two periods late
        # but in the rarest 1 % (2 cores shared by five processes and the flood; judged
        # when the host gave the machine its CPU)
        r.checks['cycle_keeps_its_period'] = r.measured['cycle_rate_hz'] >= 98.0
        r.judge_tail('cycle_tail_within_two_periods',
                     r.measured['cycle_interval']['p99_ms'] <= 20.0, stolen)
        # Exact: of what reached hwcomm, every garbage message refused and every good one
        # taken. A message the reader queue overwrote (lost) reached nobody; the counts
        # are exact when none was lost, and within the lost count otherwise.
        r.checks['every_garbage_message_refused'] = lost >= 0 and \
            garbage - lost <= refused <= garbage and good - lost <= accepted <= good
        r.checks['garbage_never_executed'] = d.setpoints_finite() and all(
            abs(m.twist.linear.x) <= 0.6 + 1e-3 and abs(m.twist.angular.z) <= 0.5 + 1e-3
            for m in p.get(msg_defs.CMD_VEL_EXECUTED) if t0 <= to_sec(m.header.stamp))
        r.checks['memory_flat'] = rss1 - rss0 < 2048
        r.checks['nodes_alive'] = d.graph.alive()
    frames_checks(d, r)
    return r


def drill_shutdown(base: str, domain_id: int, params: str | None = None) -> DrillResult:
    """SIGTERM while moving: hwcomm sends zero setpoints (motors off) and all exit 0."""
    r = DrillResult('shutdown', 'SIGTERM to every node while moving at 1.5 m/s')
    with Drill(r, base, domain_id, params=params) as d:
        d.go()
        d.wait_fast()
        d.stop_signal = signal.SIGTERM
    frames_checks(d, r)
    frames = d.can_frames()
    r.measured['last_frame'] = {'wheels': frames[-1][1], 'enable': frames[-1][2]} if frames \
        else None
    r.checks['all_exit_0'] = bool(r.exit_codes) and all(c == 0 for c in r.exit_codes.values())
    return r


DRILLS = {
    'bad_messages': drill_bad_messages,
    'stale_odom': drill_stale_odom,
    'dead_agent': drill_dead_agent,
    'emergency_stop': drill_emergency_stop,
    'dead_hwcomm': drill_dead_hwcomm,
    'can_faults': drill_can_faults,
    'load': drill_load,
    'shutdown': drill_shutdown,
}
