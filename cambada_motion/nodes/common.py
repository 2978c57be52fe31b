"""What the three nodes share: declared-and-validated parameters, message helpers, a clean main."""
from __future__ import annotations

import array
import faulthandler
import math
import os
import signal
import threading
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Quaternion
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException,
                              InvalidParameterValueException)
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..core.kinematics import DEFAULT_WHEEL_ANGLES, OmniKinematics


@dataclass(frozen=True)
class Param:
    """A declared parameter: default (its type is the parameter's), description, limits."""

    name: str
    default: Any
    description: str
    lo: float | None = None          # inclusive range for numbers (each element of arrays)
    hi: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None        # required array length
    read_only: bool = False


def _descriptor(p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if p.lo is not None and p.hi is not None and not isinstance(p.default, (bool, list, str)):
        if isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo),
                                                         to_value=float(p.hi), step=0.0)]
    notes = []
    if p.choices:
        notes.append('one of: ' + ', '.join(p.choices))
    if p.length:
        notes.append(f'{p.length} elements')
    if p.lo is not None and isinstance(p.default, list):
        notes.append(f'each in [{p.lo}, {p.hi}]')
    d.additional_constraints = '; '.join(notes)
    return d


def _is_array(value: Any) -> bool:
    """Array parameters arrive as list, tuple or array.array (rclpy's double arrays)."""
    return isinstance(value, (list, tuple, array.array))


def check_value(p: Param, value: Any) -> str | None:
    """Why ``value`` is not acceptable for ``p``, or None."""
    items = list(value) if _is_array(value) else [value]
    if p.length is not None and len(items) != p.length:
        return f'needs {p.length} elements, got {len(items)}'
    if p.choices is not None and value not in p.choices:
        return f'{value!r} is not one of {", ".join(p.choices)}'
    for v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if not math.isfinite(v):
            return f'{v} is not a finite number'
        if p.lo is not None and v < p.lo:
            return f'{v} is below the minimum {p.lo}'
        if p.hi is not None and v > p.hi:
            return f'{v} is above the maximum {p.hi}'
    return None


class ParamSet:
    """Declares ``specs`` on ``node`` with a validation callback registered first.

    ``values`` always holds the last good set. A bad value (out of range, wrong choice,
    or failing the node's cross-parameter ``check``) is rejected with its reason and
    logged; at start-up a bad override falls back to the default. ``on_change`` is
    called with the names that changed after start-up.
    """

    def __init__(self, node: Node, specs: Sequence[Param],
                 check: Callable[[dict], str | None] | None = None,
                 on_change: Callable[[set], None] | None = None):
        self._node = node
        self._specs = {p.name: p for p in specs}
        self._check = check
        self._on_change = on_change
        self._ready = False
        self.values: dict[str, Any] = {}
        node.add_on_set_parameters_callback(self._validate)
        log = node.get_logger()
        for p in specs:
            try:
                node.declare_parameter(p.name, p.default, _descriptor(p))
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                log.error(f'parameter {p.name} rejected: {exc}; using the default {p.default!r}')
                node.declare_parameter(p.name, p.default, _descriptor(p), ignore_override=True)
        err = check(self.values) if check else None
        if err:
            log.error(f'parameters rejected together: {err}; using the defaults')
            self.values = {p.name: p.default for p in specs}
            node.set_parameters([rclpy.parameter.Parameter(p.name, value=p.default)
                                 for p in specs if not p.read_only])
        self._ready = True

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _validate(self, params) -> SetParametersResult:
        new = dict(self.values)
        for prm in params:
            spec = self._specs.get(prm.name)
            if spec is None:
                continue
            err = check_value(spec, prm.value)
            if err:
                return self._reject(f'{prm.name}: {err}')
            new[prm.name] = list(prm.value) if _is_array(prm.value) else prm.value
        if self._ready and self._check is not None:
            err = self._check(new)
            if err:
                return self._reject(err)
        changed = {k for k, v in new.items() if self.values.get(k) != v}
        self.values = new
        if self._ready and changed and self._on_change is not None:
            self._on_change(changed)
        return SetParametersResult(successful=True)

    def _reject(self, reason: str) -> SetParametersResult:
        self._node.get_logger().error(f'parameter rejected, keeping the last good value: {reason}')
        return SetParametersResult(successful=False, reason=reason)


#: Robot geometry, declared by every node that needs the kinematics (config: ``/**``).
GEOMETRY_PARAMS = (
    Param('wheel_angles', list(DEFAULT_WHEEL_ANGLES),
          'Angular position of each wheel around the robot centre, rad (REP 103, from +x)',
          lo=-2 * math.pi, hi=2 * math.pi, length=3),
    Param('robot_radius', 0.2, 'Distance from the robot centre to each wheel contact, m',
          lo=0.01, hi=2.0),
    Param('wheel_radius', 0.05, 'Wheel radius, m', lo=0.005, hi=0.5),
)


#: The bus-to-wheel delay d_a, declared by the agent (its predictor) and by fake_odometry
#: (the simulated motors) from the config's shared ``/**`` section: one quantity, one
#: value (README, "Where the delay lives").
ACTUATION_DELAY_PARAM = Param(
    'actuation_delay', 0.045, 'From setpoints put on the CAN bus (the stamp of '
    'cmd_vel_executed and wheel_setpoints) to the wheels moving, s: the motor path alone; '
    'the wait for hwcomm\'s cycle is not part of it', lo=0.0, hi=2.0)


def check_geometry(values: dict) -> str | None:
    try:
        kinematics_from(values)
    except ValueError as exc:
        return str(exc)
    return None


def kinematics_from(values: dict) -> OmniKinematics:
    return OmniKinematics(values['wheel_angles'], values['robot_radius'], values['wheel_radius'])


def to_sec(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def to_stamp(t: float) -> Time:
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(999_999_999, int(round((t - sec) * 1e9))))


def yaw_to_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_to_yaw(q: Quaternion) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def diagnostic(node: Node, level: int, message: str, values: dict) -> DiagnosticArray:
    status = DiagnosticStatus(level=level, name=f'{node.get_fully_qualified_name()}',
                              message=message, hardware_id=node.get_namespace())
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = node.get_clock().now().to_msg()
    return arr


def package_share_file(*parts: str) -> str:
    """A file of the installed share/cambada_motion, or of the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory('cambada_motion'), *parts)
        if os.path.exists(path):
            return path
    except (LookupError, OSError, ValueError):
        pass
    return os.path.join(os.path.dirname(__file__), '..', '..', *parts)


#: Environment variable choosing the nodes' executor: ``events``
#: (rclpy.experimental.EventsExecutor, the default) or ``single`` (SingleThreadedExecutor).
#: ``benchmark`` compares the two: EventsExecutor took about half the CPU, with smaller
#: hop latencies and timer jitter, in two of three runs here (README, Performance).
EXECUTOR_ENV = 'CAMBADA_MOTION_EXECUTOR'


def make_executor():
    kind = os.environ.get(EXECUTOR_ENV, 'events')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind != 'single':
        raise SystemExit(f'{EXECUTOR_ENV}={kind!r}: expected single or events')
    return SingleThreadedExecutor()


def main_for(node_factory: Callable[[], Node], args=None) -> int:
    """Runs a node until Ctrl-C / SIGTERM, then closes it and exits 0.

    The signals only set a flag, checked between callbacks (within 0.1 s): a shutdown
    never interrupts a callback or rclpy's C++ code half-way (rclpy's own handlers can, and
    then a message take or publish fails with an unrelated error and exit code 1).
    ``node.close()`` is called if present. An exception escaping a callback is logged
    and the node goes on. SIGUSR1 dumps every thread's stack to stderr
    (the launcher sends it to a node that does not exit in time, before killing it).
    """
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = make_executor()
    try:
        node = node_factory()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:   # a bug in one callback must not take the node down:
                # log it and go on; the watchdogs keep the robot safe meanwhile
                node.get_logger().error('callback failed, node goes on:\n'
                                        + traceback.format_exc(), throttle_duration_sec=1.0)
    finally:
        # A C-level watchdog: rarely (about one stop in a hundred here) rcl's node teardown
        # spins inside the middleware holding the GIL; then dump the stacks to the log and
        # exit (status 1) after 3 s instead of hanging until someone kills the process.
        faulthandler.dump_traceback_later(3.0, exit=True)
        # The executor first: a node it still holds is "in use", and destroy_node then
        # waits for it for ever.
        executor.shutdown(timeout_sec=2.0)
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
