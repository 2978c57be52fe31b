"""fake_odometry's parameters (declared by :mod:`.fake_odometry`, listed in
docs/reference.md), their combination check and the simulated robot's and camera's
settings made from their values. No node here: tools and tests read the table without
starting one."""
from __future__ import annotations

import math

from ..core.dropouts import DropoutConfig
from ..core.plant import PlantConfig
from .lockstep import LOCKSTEP
from .params import (FRAME_PREFIX, MIDDLEWARE_PRIORITY, ROBOT_PARAMS, Param, check_geometry,
                     robot_from, robot_params)

SENSING_DELAY = ROBOT_PARAMS['sensing_delay']
#: s of ground_truth a late tick fills in at most (the topic's queue holds 2 s).
TRUTH_BACKFILL = 1.5

# The simulated robot is built once: the robot's quantities (the config's /** section:
# geometry, the motors' C, the delays) are fixed for the node's life.
PARAMS = robot_params('wheel_angles', 'robot_radius', 'wheel_radius', 'max_wheel_speed',
                      'actuation_delay', 'motor_timeout', 'motor_time_constant',
                      read_only=True) + \
    robot_params('sensing_delay') + (
    FRAME_PREFIX, MIDDLEWARE_PRIORITY, LOCKSTEP,
    Param('simulation_priority', 45, 'SCHED_FIFO priority (1-99) of the executor thread '
          '(the simulated motor boards and camera), between the agent\'s control_priority '
          'and hwcomm\'s thread_priority: motor boards do not pause when the computer is '
          'busy, but a simulated one acts on a setpoint only once it has taken it, and on '
          'the normal scheduler a busy machine held it up for 0.1-0.2 s, the robot driving '
          'on an old setpoint meanwhile. 0 = the normal scheduler. Needs root, CAP_SYS_NICE '
          'or an rtprio limit; without them a WARN and the normal scheduler; per computer',
          lo=0, hi=99, read_only=True, per_robot=True),
    Param('publish_tf', True, 'Publish odom -> base_link on /tf with each odom message (the '
          'simulated camera is the pose source)', read_only=True),
    Param('camera_rate', 25.0, 'odom publishing rate, Hz (the paper\'s 25 fps)',
          lo=1.0, hi=1000.0, read_only=True),
    Param('ground_truth_rate', 100.0, 'ground_truth publishing rate, Hz',
          lo=1.0, hi=1000.0, read_only=True),
    Param('stamp_mode', 'capture', 'odom stamp: capture = when the pose was true; '
          'receive = when it was published', choices=('capture', 'receive')),
    Param('traction_limit', 0.0, 'Largest linear acceleration the floor transmits, m/s^2; '
          'beyond it the wheels slip (0 = no slip)', lo=0.0, hi=1000.0, read_only=True),
    Param('sim_step', 0.001, 'Integration sub-step with lag or slip, s', lo=1e-5, hi=0.05,
          read_only=True),
    Param('initial_x', 0.0, 'Start pose x in odom, m', lo=-1000.0, hi=1000.0, read_only=True),
    Param('initial_y', 0.0, 'Start pose y in odom, m', lo=-1000.0, hi=1000.0, read_only=True),
    Param('initial_yaw', 0.0, 'Start yaw in odom, rad', lo=-2 * math.pi, hi=2 * math.pi,
          read_only=True),
    Param('noise_xy_std', 0.0, 'Standard deviation of the odom position noise, m',
          lo=0.0, hi=1.0),
    Param('noise_yaw_std', 0.0, 'Standard deviation of the odom yaw noise, rad',
          lo=0.0, hi=1.0),
    Param('noise_seed', 0, 'Seed of the odom noise and of the dropouts', lo=0, hi=2**31 - 1,
          read_only=True),
    Param('dropout_rate', 0.0, 'Camera dropouts per second (at random moments, a Poisson '
          'process; 0 = none): every odom frame (and its TF) inside one is lost',
          lo=0.0, hi=100.0, read_only=True),
    Param('dropout_min_duration', 0.1, 'Shortest camera dropout, s', lo=0.0, hi=10.0,
          read_only=True),
    Param('dropout_max_duration', 0.4, 'Longest camera dropout, s (each lasts a uniform '
          'random time between the two)', lo=0.0, hi=10.0, read_only=True),
)


def check_values(values: dict) -> str | None:
    """The combination check: usable wheel geometry, dropout durations in order."""
    if values['dropout_min_duration'] > values['dropout_max_duration']:
        return (f"dropout_min_duration {values['dropout_min_duration']} is above "
                f"dropout_max_duration {values['dropout_max_duration']}")
    return check_geometry(values)


def dropout_config(values: dict) -> DropoutConfig:
    """The simulated camera's dropouts from the node's parameter values."""
    return DropoutConfig(values['dropout_rate'], values['dropout_min_duration'],
                         values['dropout_max_duration'], values['noise_seed'])


def plant_config(values: dict) -> PlantConfig:
    """The simulated robot's settings from the node's parameter values."""
    robot = robot_from(values)
    return PlantConfig(actuation_delay=robot.actuation_delay,
                       motor_time_constant=robot.motor_time_constant,
                       max_wheel_speed=robot.max_wheel_speed,
                       traction_limit=values['traction_limit'], step=values['sim_step'],
                       motor_timeout=robot.motor_timeout)
