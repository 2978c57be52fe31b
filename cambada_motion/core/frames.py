"""Rigid transforms and a transform tree, as tf2 composes them (no ROS).

The agent keeps the transforms it hears on ``/tf`` and ``/tf_static`` in a
:class:`TransformTree` and takes a goal given in another frame (e.g. ``map``) into its
``odom`` frame once, on arrival. tf2_ros is not on PyPI; this is the part of it the agent
needs: each frame has one parent, a lookup walks both frames up to their common root.

A :class:`Transform` maps coordinates of the child frame into the parent frame::

    p_parent = R(q) p_child + t
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .geometry import Pose2D, wrap_angle


def _qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _rotate(q, v):
    x, y, z, _ = _qmul(_qmul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return x, y, z


@dataclass(frozen=True)
class Transform:
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    qx: float = 0.0
    qy: float = 0.0
    qz: float = 0.0
    qw: float = 1.0

    @staticmethod
    def checked(x, y, z, qx, qy, qz, qw) -> 'Transform':
        """A transform with its quaternion normalised; ValueError if not finite or zero."""
        vals = (x, y, z, qx, qy, qz, qw)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError('transform is not finite')
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if n < 1e-9:
            raise ValueError('transform rotation is a zero quaternion')
        return Transform(x, y, z, qx / n, qy / n, qz / n, qw / n)

    @property
    def q(self):
        return self.qx, self.qy, self.qz, self.qw

    def __mul__(self, other: 'Transform') -> 'Transform':
        """``self * other``: first ``other`` (child -> middle), then ``self`` (middle ->
        parent)."""
        tx, ty, tz = _rotate(self.q, (other.x, other.y, other.z))
        q = _qmul(self.q, other.q)
        return Transform(self.x + tx, self.y + ty, self.z + tz, *q)

    def inverse(self) -> 'Transform':
        qi = (-self.qx, -self.qy, -self.qz, self.qw)
        tx, ty, tz = _rotate(qi, (self.x, self.y, self.z))
        return Transform(-tx, -ty, -tz, *qi)

    @property
    def yaw(self) -> float:
        """The heading of the child's x axis in the parent frame (REP 103, about z)."""
        qx, qy, qz, qw = self.q
        return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    def apply(self, pose: Pose2D) -> Pose2D:
        """A planar pose of the child frame in the parent frame (its x, y and heading)."""
        x, y, _ = _rotate(self.q, (pose.x, pose.y, 0.0))
        return Pose2D(self.x + x, self.y + y, wrap_angle(self.yaw + pose.theta))

    @staticmethod
    def from_pose2d(p: Pose2D) -> 'Transform':
        return Transform(p.x, p.y, 0.0, 0.0, 0.0, math.sin(p.theta / 2), math.cos(p.theta / 2))


class TransformTree:
    """The newest transform of each child frame to its parent; static ones never age."""

    def __init__(self):
        self._edges: dict[str, tuple[str, Transform, float, bool]] = {}

    def set(self, parent: str, child: str, transform: Transform, stamp: float,
            static: bool = False) -> str | None:
        """Keeps ``parent -> child``; returns why it was refused (a loop, an empty or equal
        frame, an older stamp than the one kept), or None."""
        if not parent or not child or parent == child:
            return f'transform {parent!r} -> {child!r}: frames must differ and not be empty'
        if child in self._ancestors(parent):
            return f'transform {parent!r} -> {child!r} would close a loop'
        old = self._edges.get(child)
        if old is not None and not static and not old[3] and stamp < old[2]:
            return None           # an older one: keep the newer (not an error)
        self._edges[child] = (parent, transform, stamp, static)
        return None

    def _ancestors(self, frame: str) -> list[str]:
        out = [frame]
        while frame in self._edges and len(out) <= len(self._edges):
            frame = self._edges[frame][0]
            out.append(frame)
        return out

    def _to_root(self, frame: str):
        """(root, T_root_frame, the oldest dynamic stamp used)."""
        t = Transform()
        oldest = math.inf
        while frame in self._edges:
            parent, tr, stamp, static = self._edges[frame]
            t = tr * t
            if not static:
                oldest = min(oldest, stamp)
            frame = parent
        return frame, t, oldest

    def lookup(self, target: str, source: str, now: float, max_age: float) -> Transform:
        """T such that ``p_target = T p_source``; LookupError with the reason when the
        frames are not connected or a dynamic transform on the way is older than
        ``max_age`` s."""
        if target == source:
            return Transform()
        root_t, t_t, old_t = self._to_root(target)
        root_s, t_s, old_s = self._to_root(source)
        if root_t != root_s:
            raise LookupError(f'no transform from {source!r} to {target!r} on /tf or '
                              f'/tf_static')
        oldest = min(old_t, old_s)
        if now - oldest > max_age:
            raise LookupError(f'the transform from {source!r} to {target!r} is '
                              f'{now - oldest:.2f} s old (more than {max_age:g} s)')
        return t_t.inverse() * t_s

    def frames(self) -> set[str]:
        return set(self._edges) | {e[0] for e in self._edges.values()}
