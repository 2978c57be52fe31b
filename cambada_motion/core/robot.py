"""The robot description: every physical quantity of the robot, declared once.

Geometry, wheel saturation C, the acceleration and angular limits, the delay split and
the motor boards' setpoint watchdog are read once, from the config's shared ``/**``
section (``config/cambada_motion.yaml``), and everything else derives from them: the
nodes' parameters (each node declares the fields it uses, with the description and range
given here), the planner's limits, the simulated robot, and the tools (``experiment``,
``analyze``, ``fault_drill``, ``benchmark``) and the drills' stop bounds. No second copy of a value is typed anywhere;
``test/unit/test_robot.py`` changes a_max and C in a params file and checks that every
consumer follows.

The limiter frame (where a_max holds: over the floor or in base_link) is a fact about
the robot too: hwcomm's limiter enforces it and the agent's plans are made for it, so it is
declared here once and both read it.

Derived quantities: the rim speed C·r (the largest wheel surface speed, the speed limit
of a translation in the wheels' slowest direction), the whole delay d_a + d_s, and the
kinematics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from .kinematics import DEFAULT_WHEEL_ANGLES, OmniKinematics

#: The frames an acceleration limit can hold in (:data:`RobotDescription.limiter_frame`).
LIMITER_FRAMES = ('body', 'world')


@dataclass(frozen=True)
class RobotField:
    """A robot quantity: its name (the parameter's), default, description and range."""

    name: str
    default: Any
    description: str
    lo: float | None
    hi: float | None
    length: int | None = None
    choices: tuple[str, ...] | None = None


#: The robot's quantities, in the order of the config's ``/**`` section.
FIELDS = (
    RobotField('wheel_angles', list(DEFAULT_WHEEL_ANGLES), 'Angular position of each wheel '
               'around the robot centre, rad (REP 103, from +x)', -2 * math.pi, 2 * math.pi,
               length=3),
    RobotField('robot_radius', 0.2, 'Distance from the robot centre to each wheel contact, m',
               0.01, 2.0),
    RobotField('wheel_radius', 0.05, 'Wheel radius, m', 0.005, 0.5),
    RobotField('max_wheel_speed', 44.0, 'Saturation value C of the wheel speeds, rad/s '
               '(hwcomm scales its setpoints to it, the motors clip there; C x wheel_radius '
               'is the rim speed)', 0.1, 1000.0),
    RobotField('max_linear_accel', 3.0, 'a_max, m/s^2: hwcomm\'s acceleration limiter; the '
               'time-optimal plan speeds up at it', 0.01, 100.0),
    RobotField('max_angular_speed', 4.0, 'Largest angular speed the agent commands, rad/s',
               0.01, 30.0),
    RobotField('max_angular_accel', 10.0, 'Angular acceleration limit, rad/s^2 (hwcomm\'s '
               'limiter; the plan speeds the rotation up at it)', 0.01, 1000.0),
    RobotField('actuation_delay', 0.045, 'd_a: from setpoints put on the CAN bus (the stamp '
               'of cmd_vel_executed and wheel_setpoints) to the wheels moving, s: the motor '
               'path alone; the wait for hwcomm\'s cycle is not part of it', 0.0, 2.0),
    RobotField('sensing_delay', 0.12, 'd_s: from a pose being true to it being published on '
               'odom, s (d_a + d_s = the paper\'s 0.165 s); the agent uses it only without '
               'trustworthy odom stamps', 0.0, 2.0),
    RobotField('motor_timeout', 0.2, 'The motor boards stop the wheels when no setpoint has '
               'taken effect for this long, s (0 = never); after a pause of its cycle this '
               'long, hwcomm starts again from rest', 0.0, 10.0),
    RobotField('motor_time_constant', 0.0, 'First-order lag of the wheel speeds behind their '
               'setpoints, s (0 = none): hwcomm leads the setpoints by it, so that the wheels '
               'make the motion asked for as if they had no lag (the agent predicts and plans '
               'without it); the simulated robot\'s motors lag this much', 0.0, 5.0),
    RobotField('limiter_frame', 'world', 'The frame in which a_max holds: world = the '
               'acceleration over the floor (hwcomm turns the previous velocity by the '
               'executed rotation; the straightest paths); body = the change of the '
               'base_link velocity, as the paper. hwcomm\'s acceleration limiter applies it '
               'and the time-optimal plans are made for it', None, None,
               choices=LIMITER_FRAMES),
)
FIELD_NAMES = tuple(f.name for f in FIELDS)
_D = {f.name: f.default for f in FIELDS}


@dataclass(frozen=True)
class RobotDescription:
    """The robot; the defaults are :data:`FIELDS`'."""

    wheel_angles: tuple[float, float, float] = tuple(_D['wheel_angles'])
    robot_radius: float = _D['robot_radius']
    wheel_radius: float = _D['wheel_radius']
    max_wheel_speed: float = _D['max_wheel_speed']
    max_linear_accel: float = _D['max_linear_accel']
    max_angular_speed: float = _D['max_angular_speed']
    max_angular_accel: float = _D['max_angular_accel']
    actuation_delay: float = _D['actuation_delay']
    sensing_delay: float = _D['sensing_delay']
    motor_timeout: float = _D['motor_timeout']
    motor_time_constant: float = _D['motor_time_constant']
    limiter_frame: str = _D['limiter_frame']

    @property
    def rim_speed(self) -> float:
        """C·r, m/s: the wheels' largest surface speed."""
        return self.max_wheel_speed * self.wheel_radius

    @property
    def plan_wheel_speed(self) -> float:
        """rad/s: the wheel speed up to which plans may go: C less the lead hwcomm needs
        to bring lagging wheels up at a_max (a_max tau / wheel radius; none without lag)."""
        lead = self.max_linear_accel * self.motor_time_constant / self.wheel_radius
        return max(0.5 * self.max_wheel_speed, self.max_wheel_speed - lead)

    @property
    def delay(self) -> float:
        """The whole sensor-to-actuator delay d_a + d_s, s (the paper's D)."""
        return self.actuation_delay + self.sensing_delay

    def kinematics(self) -> OmniKinematics:
        return OmniKinematics(self.wheel_angles, self.robot_radius, self.wheel_radius)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> 'RobotDescription':
        """From parameter values (a node's, or a params file's ``/**`` section); the
        fields missing there keep their defaults."""
        kw = {f: values[f] for f in FIELD_NAMES if f in values}
        if 'wheel_angles' in kw:
            kw['wheel_angles'] = tuple(float(a) for a in kw['wheel_angles'])
        for k, v in kw.items():
            if k == 'limiter_frame':
                if v not in LIMITER_FRAMES:
                    raise ValueError(f'limiter_frame {v!r} is not one of {LIMITER_FRAMES}')
            elif k != 'wheel_angles':
                kw[k] = float(v)
        return cls(**kw)

    @classmethod
    def from_yaml(cls, path: str) -> 'RobotDescription':
        """From the ``/**`` section of a ROS 2 params file."""
        from ..params_file import shared_values
        return cls.from_values(shared_values(path))

    def replace(self, **changes) -> 'RobotDescription':
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return RobotDescription.from_values(values)


#: The defaults, from which the core's dataclasses take theirs.
DEFAULT_ROBOT = RobotDescription()
