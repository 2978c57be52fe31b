"""Declared-and-validated parameters: the Param table of each node, and the robot's.

Every parameter is declared with its description, range and read-only flag
(``ros2 param describe``), validated by a callback registered before the declarations, and
loaded from ``config/*.yaml``. The robot's quantities (:mod:`cambada_motion.core.robot`)
are declared by each node that uses them, from one definition, and read from the
config's shared ``/**`` section.
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException,
                              InvalidParameterValueException)
from rclpy.node import Node

from ..core.robot import FIELDS, RobotDescription
from ..process import StartupError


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
    #: Set per robot or per run (``-p``, a robot's own params file), never in the package's
    #: config: a node-specific section of a params file beats ``-p`` (rcl applies the
    #: more specific section last), so a value there would silently win over the command line.
    per_robot: bool = False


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
    want = p.default[0] if isinstance(p.default, list) and p.default else p.default
    if isinstance(p.default, list) != _is_array(value) or not all(
            _same_kind(want, v) for v in items):
        return _type_reason(p, value)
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
            return f'{v} is below the minimum {p.lo} (range [{p.lo}, {p.hi}])'
        if p.hi is not None and v > p.hi:
            return f'{v} is above the maximum {p.hi} (range [{p.lo}, {p.hi}])'
    return None


class ParameterError(StartupError):
    """A value given at start-up (params file, ``-p``) that the node cannot accept: the
    node does not start (:func:`cambada_motion.process.main_for` exits non-zero with it)."""


class ParamSet:
    """Declares ``specs`` on ``node`` with a validation callback registered first.

    ``values`` always holds the last good set. At start-up a bad value (out of range, wrong
    type or choice, or failing the node's cross-parameter ``check``) raises
    :class:`ParameterError` with the field, the value and the reason: a robot never runs
    on defaults nobody chose for it. Later (``ros2 param set``) a bad value is refused with
    its reason and logged, and the last good one stays. ``on_change`` is called with the
    names that changed after start-up.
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
        for p in specs:
            try:
                node.declare_parameter(p.name, p.default, _descriptor(p))
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                given = _override(node, p.name)
                reason = (check_value(p, given) if given is not None else None) or str(exc)
                raise ParameterError(f'parameter {p.name} = {given!r} refused: {reason}',
                                     node.get_name()) from None
        err = check(self.values) if check else None
        if err:
            raise ParameterError(f'parameters refused together: {err}', node.get_name())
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
        if self._ready:   # at start-up the ParameterError says it
            self._node.get_logger().error(
                f'parameter rejected, keeping the last good value: {reason}')
        return SetParametersResult(successful=False, reason=reason)


def _override(node: Node, name: str) -> Any:
    """The value given for ``name`` at start-up (params file, ``-p``), or None."""
    prm = node._parameter_overrides.get(name)   # rclpy keeps them here (no public API)
    return None if prm is None else prm.value


def _same_kind(default: Any, v: Any) -> bool:
    """``v`` is of the default's type (an integer where a float is expected is fine)."""
    if isinstance(default, bool) or isinstance(v, bool):
        return isinstance(default, bool) and isinstance(v, bool)
    if isinstance(default, float):
        return isinstance(v, (int, float))
    return isinstance(v, type(default))


def _type_reason(p: Param, given: Any) -> str:
    want = type(p.default).__name__
    if isinstance(p.default, list):
        want = f'a list of {type(p.default[0]).__name__}' if p.default else 'a list'
    return f'expected {want} (as the default {p.default!r}), got {type(given).__name__}'


def check_geometry(values: dict) -> str | None:
    """Why the wheel geometry in ``values`` is unusable (singular, non-positive), or None."""
    try:
        robot_from(values).kinematics()
    except ValueError as exc:
        return str(exc)
    return None


#: The robot's quantities as parameters, by name (:data:`cambada_motion.core.robot.FIELDS`).
ROBOT_PARAMS = {f.name: Param(f.name, f.default, f.description, lo=f.lo, hi=f.hi,
                              length=f.length, choices=f.choices) for f in FIELDS}


#: The TF frame prefix, declared by every node (per robot: -p or the launch argument).
FRAME_PREFIX = Param('frame_prefix', '', 'Prefix of this robot\'s frame ids (odom, base_link) '
                     'in its messages and on /tf: "" = from the namespace (/robot2 -> '
                     'robot2/), "/" = none; per robot', read_only=True, per_robot=True)


MIDDLEWARE_PRIORITY = Param(
    'middleware_priority', 1, 'SCHED_FIFO priority (1-99) of this process\'s middleware '
    '(Fast DDS) threads only, so that other work on the computer cannot hold up the '
    'delivery of messages from and to this node (without it, in the team benchmark, '
    'publishes, hwcomm\'s in its cycle among them, now and then took tens of ms); 0 = the '
    'normal scheduler. Needs root, '
    'CAP_SYS_NICE or an rtprio limit, as hwcomm\'s thread_priority; without them a WARN '
    'and the normal scheduler; per computer (-p middleware_priority:=0)',
    lo=0, hi=99, read_only=True, per_robot=True)


def apply_scheduling(node: Node, param: str, priority: int, setter: Callable[[int], str | None],
                     threads: str, label: str = '') -> str:
    """Applies a SCHED_FIFO parameter with ``setter`` (:mod:`cambada_motion.process`):
    hwcomm's ``thread_priority`` (every thread), the other nodes' ``middleware_priority``
    (their middleware threads). Refused: a WARN and the normal scheduler. Returns the
    scheduling got, for the node's diagnostics."""
    if priority <= 0:
        return 'normal'
    from .. import fastpaths
    if not fastpaths.enabled('scheduling'):
        fastpaths.fall_back('scheduling', fastpaths.ENV)
        return 'normal (fast path scheduling off)'
    err = setter(priority)
    if err:
        node.get_logger().warning(
            f'{param} {priority}: SCHED_FIFO refused ({err}); {threads} run with the normal '
            f'scheduler, where other work can delay them (give this user an rtprio limit, '
            f'or set {param} 0 to silence this)')
        return f'normal (SCHED_FIFO {priority} refused: {err})'
    node.get_logger().info(f'{threads} run under SCHED_FIFO priority {priority}')
    return f'{label}SCHED_FIFO {priority}'


def apply_middleware_priority(node: Node, priority: int) -> str:
    """``middleware_priority``: :func:`apply_scheduling` of the middleware threads."""
    from ..process import set_middleware_priority
    return apply_scheduling(node, 'middleware_priority', priority, set_middleware_priority,
                            'the middleware threads', label='middleware ')


def frames_of(node: Node, values: dict):
    """The robot's frame ids (msg_defs.Frames) for ``node`` with these parameters."""
    import msg_defs
    return msg_defs.Frames(msg_defs.frame_prefix(values['frame_prefix'], node.get_namespace()))


def robot_params(*names: str, read_only: bool = False) -> tuple[Param, ...]:
    """The robot parameters a node uses (read-only where the node cannot change them live)."""
    return tuple(replace(ROBOT_PARAMS[n], read_only=read_only) for n in names)


def robot_from(values: dict) -> RobotDescription:
    """The robot as a node's parameter values describe it (undeclared fields: defaults)."""
    return RobotDescription.from_values(values)
