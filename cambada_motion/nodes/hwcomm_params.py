"""hwcomm's parameters (declared by :mod:`.hwcomm`, listed in docs/reference.md), their
combination check and the cycle's settings made from their values. No node here: tools
and tests read the table without starting one."""
from __future__ import annotations

from ..core.hwcomm_cycle import HwcommConfig, config_error
from ..core.limiters import LIMITERS
from .lockstep import LOCKSTEP
from .params import FRAME_PREFIX, Param, check_geometry, robot_from, robot_params

#: The robot's quantities (the config's /** section) first, then hwcomm's own.
PARAMS = robot_params('wheel_angles', 'robot_radius', 'wheel_radius', 'max_wheel_speed',
                      'max_linear_accel', 'max_angular_accel', 'actuation_delay',
                      'motor_timeout', 'motor_time_constant', 'limiter_frame') + (
    FRAME_PREFIX, LOCKSTEP,
    Param('autostart', True, 'Configure and activate at start-up (lifecycle: '
          'hwcomm_lifecycle.py); false = wait in unconfigured for `ros2 lifecycle set`',
          read_only=True),
    Param('cycle_period', 0.01, 'HWcomm cycle, s; one CAN frame per cycle; also the dt '
          'of chord-arc compensation and of the acceleration limits', lo=0.001, hi=0.5),
    Param('cycle_on_cmd', True, 'Also run a cycle as soon as a fresh cmd_vel arrives and '
          'restart the period there (at most one such cycle per period), so a command '
          'reaches the bus without waiting for the next tick; false = the fixed-rate loop'),
    Param('limiter', 'direction_priority', 'Acceleration limiter: classic (paper §2.2, '
          'Fig. 5) or direction_priority (paper §3.1, Fig. 7)', choices=tuple(LIMITERS)),
    Param('chord_arc', True, 'Chord-arc compensation (paper §2.1)'),
    Param('saturation_scaling', True, 'Scale all setpoints by C/|S| on saturation (paper '
          '§2.3); false = each wheel clips on its own'),
    Param('cmd_timeout', 0.5, 'cmd_vel older than this is stale: decelerate to zero '
          'through the limiter (the dead-agent watchdog), s', lo=0.01, hi=10.0),
    Param('teleop_timeout', 0.5, 'A cmd_vel_teleop twist drives before cmd_vel and '
          'motion_plan for this long after it arrived (twist_mux\'s timeout), s',
          lo=0.01, hi=10.0),
    Param('max_cmd_linear_speed', 10.0, 'cmd_vel faster than this is absurd and refused '
          '(merely fast ones are limited and saturated), m/s', lo=0.1, hi=1000.0),
    Param('max_cmd_angular_speed', 50.0, 'cmd_vel turning faster than this is refused, rad/s',
          lo=0.1, hi=10000.0),
    Param('cmd_vel_stamped', False, 'Take cmd_vel as geometry_msgs/TwistStamped (Nav2 with '
          'enable_stamped_cmd_vel, teleop stamped:=true) instead of Twist', read_only=True),
    Param('thread_priority', 50, 'SCHED_FIFO priority (1-99) of this process\'s threads, '
          'so that other work on the computer cannot delay the 100 Hz cycle, as '
          'ros2_control\'s thread_priority; 0 = the normal scheduler. Needs root, '
          'CAP_SYS_NICE or an rtprio limit; without them a WARN and the normal scheduler; '
          'per computer (-p thread_priority:=0)', lo=0, hi=99, read_only=True, per_robot=True),
    Param('can_interface', 'virtual', 'python-can interface (socketcan on a robot); per '
          'robot: give it with -p or a robot params file (not in the package config)',
          read_only=True, per_robot=True),
    Param('can_channel', 'cambada_motion', 'python-can channel (can0 on a robot); per robot',
          read_only=True, per_robot=True),
    Param('can_bitrate', 500000, 'CAN bitrate, bit/s; per robot', lo=10000, hi=1000000,
          read_only=True, per_robot=True),
    Param('can_dbc', '', 'DBC file of the setpoint frame ("" = the installed '
          'config/cambada_wheels.dbc)', read_only=True),
    Param('can_log_file', '', 'Also write every frame sent to this file (.log candump, '
          '.asc, .blf, .csv); "" = off; per run', read_only=True, per_robot=True),
    Param('can_send_timeout', 0.005, 'Longest wait of one CAN send (in the writer thread, '
          'never in the cycle), s', lo=0.0, hi=0.1, read_only=True),
    Param('can_reopen_after', 10, 'Consecutive failed sends after which the bus is closed '
          'and reopened (once a second until it works)', lo=1, hi=10000, read_only=True),
)


def check_values(values: dict) -> str | None:
    """The combination check: usable wheel geometry, and settings the cycle can run."""
    return check_geometry(values) or config_error(hwcomm_config(values),
                                                  robot_from(values).kinematics())


def hwcomm_config(values: dict) -> HwcommConfig:
    """One HWcomm cycle's settings from the node's parameter values."""
    robot = robot_from(values)
    return HwcommConfig(
        cycle_period=values['cycle_period'], limiter=values['limiter'],
        limiter_frame=robot.limiter_frame, max_linear_accel=robot.max_linear_accel,
        max_angular_accel=robot.max_angular_accel, chord_arc=values['chord_arc'],
        saturation_scaling=values['saturation_scaling'],
        max_wheel_speed=robot.max_wheel_speed, cmd_timeout=values['cmd_timeout'],
        teleop_timeout=values['teleop_timeout'],
        actuation_delay=robot.actuation_delay, motor_timeout=robot.motor_timeout,
        motor_time_constant=robot.motor_time_constant)
