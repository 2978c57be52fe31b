"""hwcomm's status on /diagnostics, once a second: what it does (level and message) and
every counter, as key-value pairs (docs/reference.md lists them)."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus

import msg_defs


def publishing_stats(publishers) -> dict:
    """hwcomm's topics over the last window: the longest middleware write (ms; the cycle
    did not wait for it), the most messages queued, and messages dropped."""
    st = [p.stats() for p in publishers]
    return {'publish_in_background': publishers[0].in_background,
            'publish_max_write_ms': f"{max(s['max_write_ms'] for s in st):.1f}",
            'publish_max_queued': max(s['max_queued'] for s in st),
            'publish_dropped': sum(s['dropped'] for s in st),
            'publish_failed': sum(s['failed'] for s in st)}


def hwcomm_status(hw) -> tuple[bytes, str, dict]:
    """(level, message, values) of the HwcommNode ``hw``."""
    out, bus, p, cycle = hw.last_output, hw.bus, hw.params, hw.cycle
    timing = hw.monitor.window()
    rej = hw.rejections
    values = {'lifecycle_state': hw.lifecycle, 'cycle_rate_hz': f"{timing['rate_hz']:.1f}",
              'cycle_period_s': p['cycle_period'], 'cycle_on_cmd': p['cycle_on_cmd'],
              'cycle_max_interval_ms': f"{timing['max_interval_ms']:.1f}",
              'cycle_max_work_ms': f"{timing['max_work_ms']:.2f}",
              'cycles': timing['cycles'], 'overruns': timing['overruns'],
              'scheduling': hw.scheduling, **publishing_stats(hw.topic_writers),
              'cmd_vel_received': hw.counts_seen['cmd_vel'],
              'cmd_vel_teleop_received': hw.counts_seen['cmd_vel_teleop'],
              'teleop_active': hw.cycle.teleop_active(hw._now()),
              'motion_plans_received': hw.counts_seen['plans'],
              'rejected_motion_plan': rej.counts[msg_defs.MOTION_PLAN.name],
              'command_source': cycle.source,
              'rejected_cmd_vel': rej.counts[msg_defs.CMD_VEL.name],
              'last_rejection': rej.last.get(msg_defs.CMD_VEL.name, ''),
              'watchdog': ('emergency_stop' if cycle.emergency_stop
                           else 'can_fault_hold_zero' if out is not None and out.stopped
                           else 'stale' if out is None or out.stale else 'fresh'),
              'limiter': p['limiter'], 'limited_cycles': hw.counts_seen['limited'],
              'saturated_cycles': hw.counts_seen['saturated'],
              'can_frames_sent': bus.frames_sent if bus else 0,
              'can_frames_dropped': bus.frames_dropped if bus else 0,
              'can_send_errors': bus.send_errors if bus else 0,
              'can_reopens': bus.reopens if bus else 0,
              'can_frames_clamped': bus.clamped if bus else 0,
              'can_interface': p['can_interface'], 'can_channel': p['can_channel']}
    lat = hw.cmd_latency.window()
    if lat['count']:     # stamped cmd_vel only
        values.update(cmd_vel_latency_median_ms=f"{lat['median_ms']:.3f}",
                      cmd_vel_latency_p99_ms=f"{lat['p99_ms']:.3f}")
    if out is not None:
        values['saturation_factor'] = f'{out.saturation_factor:.3f}'
    if hw.bus_error:
        level, text = DiagnosticStatus.ERROR, f'CAN: {hw.bus_error}'
    elif bus is not None and not bus.healthy:
        level, text = DiagnosticStatus.ERROR, f'CAN: {bus.last_error}'
    elif cycle.emergency_stop:
        level, text = DiagnosticStatus.WARN, 'emergency stop: holding zero'
    elif hw.lifecycle != 'active':
        level, text = DiagnosticStatus.WARN, (
            f'{hw.lifecycle} (lifecycle): commands refused'
            + (', holding zero' if hw.lifecycle == 'inactive' else ', no setpoints sent'))
    elif (others := hw.other_type_publishers()):
        level, text = DiagnosticStatus.WARN, (
            f'cmd_vel of the other type ignored: {", ".join(others)}; hwcomm takes '
            f'{hw.cmd_type}')
    elif p['can_interface'] == 'virtual' and not simulated_robot(hw):
        level, text = DiagnosticStatus.WARN, (
            'CAN interface virtual and no simulated robot (fake_odometry) listening: '
            'nothing moves; set can_interface and can_channel for the robot')
    elif out is None or out.stale:
        level, text = DiagnosticStatus.WARN, 'no fresh cmd_vel: braking to / holding zero'
    elif timing['late']:
        level, text = DiagnosticStatus.WARN, f"{timing['late']} late control cycles"
    elif out.saturation_factor < 1.0:
        level, text = DiagnosticStatus.OK, 'saturated: scaled'
    elif not any(out.executed):
        level, text = DiagnosticStatus.OK, 'at rest: commanded zero'
    else:
        level, text = DiagnosticStatus.OK, 'driving'
    return level, text, values


def simulated_robot(hw) -> bool:
    """A simulated robot (fake_odometry) subscribes to this hwcomm's wheel setpoints."""
    return any(i.node_name == 'fake_odometry' for i in
               hw.get_subscriptions_info_by_topic(hw._wheel_pub.publisher.topic_name))


def log_can_state(hw, bus) -> None:
    """Logs each change of hwcomm's CAN state (checked once a second)."""
    err = '' if bus.healthy else bus.last_error or 'bus not open'
    if err != hw._can_state:
        if err:
            hw.get_logger().error(f'{err} (send errors so far: {bus.send_errors}; '
                                  'retrying, the cycle goes on)')
        else:
            hw.get_logger().info(f'CAN bus {bus.describe} working')
        hw._can_state = err
