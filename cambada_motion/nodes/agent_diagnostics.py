"""The agent's status on /diagnostics, once a second: what it does (level and message)
and every counter, as key-value pairs (docs/reference.md lists them)."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus

import msg_defs

from ..core.geometry import wrap_angle


def _latency_values(prefix: str, w: dict) -> dict:
    return {f'{prefix}_median_ms': f"{w['median_ms']:.3f}", f'{prefix}_p99_ms': f"{w['p99_ms']:.3f}"}


def delay_values(agent) -> dict:
    """The delay measured while driving, and the delay in use."""
    d, p = agent.delay, agent.params
    sensing = agent.sensing_in_use if not p['use_odom_stamps'] or d.sensing is None \
        else d.sensing
    return {'delay_estimate_state': d.state if p['delay_estimation'] != 'off' else 'off',
            'estimated_delay_s': '' if d.estimate is None else f'{d.estimate:.4f}',
            'estimated_delay_ci_s': '' if d.ci_half is None else f'{d.ci_half:.4f}',
            'delay_in_use_s': f'{agent.core.actuation_delay + sensing:.4f}',
            'estimated_motor_lag_s': '' if d.lag is None else f'{d.lag:.4f}',
            'motor_lag_in_use_s': f'{agent.hwcomm_lag.sent:.4f}',
            'estimated_traction_ms2': '' if d.traction is None else f'{d.traction:.2f}',
            'accel_limit_in_use_ms2': f'{agent.hwcomm_accel.sent:.2f}',
            'slip_lag_in_use_s': f'{agent.core.slip_lag:.4f}',
            'delay_windows': d.windows, 'delay_windows_used': d.used,
            'delay_estimate_note': d.reason}


def agent_status(agent, now: float) -> tuple[bytes, str, dict]:
    """(level, message, values) of the AgentNode ``agent`` at ``now``."""
    core, p = agent.core, agent.params
    timing = agent.monitor.window()
    rej = agent.rejections.counts
    counts = agent.counts_seen
    values = {'cycle_rate_hz': f"{timing['rate_hz']:.1f}",
              'cycle_max_interval_ms': f"{timing['max_interval_ms']:.1f}",
              'cycle_max_work_ms': f"{timing['max_work_ms']:.2f}",
              'cycles': timing['cycles'], 'overruns': timing['overruns'],
              'scheduling': agent.scheduling,
              'odom_received': counts['odom'], 'goals_received': counts['goal'],
              'executed_commands_received': counts['executed'],
              'rejected_odom': rej[msg_defs.ODOM.name],
              'rejected_goal_pose': rej[msg_defs.GOAL_POSE.name],
              'rejected_cmd_vel_executed': rej[msg_defs.CMD_VEL_EXECUTED.name],
              'rejected_tf': rej[msg_defs.TF.name], 'tf_frames': agent.tf.frame_count(),
              'odom_frame': agent.frames.odom,
              'out_of_order': counts['out_of_order'],
              'last_rejection': '; '.join(agent.rejections.last.values()),
              'odom_watchdog': 'fresh' if agent.odom_fresh(now) else 'stale',
              'cycles_on_prediction': counts['predicted_cycles'],
              'executed_buffer': len(core.history),
              'executed_feedback': 'stale' if core.feedback_stale(now) else 'fresh',
              'predictor_resets': core.resets,
              **_latency_values('executed_latency', agent.executed_latency.window()),
              'strategy': p['strategy'],
              'output': 'motion_plan' if core.controller.plans else 'cmd_vel',
              'plans_sent': counts['plans_sent'], 'plans_made': core.replans,
              **agent.optimizer.values(core.refiner),
              'control_trigger': p['control_trigger'], 'use_predictor': p['use_predictor'],
              'emergency_stop': core.emergency_stop, **delay_values(agent)}
    if core.emergency_stop:
        level, text = DiagnosticStatus.WARN, 'emergency stop: goal dropped, goals refused'
    elif core.goal is None:
        level, text = DiagnosticStatus.OK, 'idle: no goal'
    elif not agent.odom_fresh(now):
        level, text = DiagnosticStatus.ERROR, 'odom stale: commanding zero'
    elif core.feedback_stale(now):
        level, text = DiagnosticStatus.WARN, 'no cmd_vel_executed: hwcomm down? ' \
            'predicting from the sensed pose'
    else:
        d = core.sensed.distance_to(core.goal)
        e = abs(wrap_angle(core.goal.theta - core.sensed.theta))
        values.update(distance_to_goal=f'{d:.4f}', heading_error=f'{e:.4f}')
        reached = d <= p['goal_tolerance_xy'] and (
            e <= p['goal_tolerance_yaw'] or p['constant_angular_speed'])
        level, text = DiagnosticStatus.OK, 'goal reached' if reached else 'moving to goal'
    if level == DiagnosticStatus.OK and timing['late']:
        level, text = DiagnosticStatus.WARN, text + f"; {timing['late']} late control cycles"
    return level, text, values
