"""The agent's TF intake: /tf and /tf_static into a :class:`~cambada_motion.core.frames.
TransformTree`, checked transform by transform, and goals taken into the robot's odom
frame through it."""
from __future__ import annotations

from typing import Callable

import msg_defs
from msg_defs.conversions import to_sec

from ..core.frames import Transform, TransformTree
from ..core.geometry import Pose2D


class TfIntake:
    """Subscribes /tf and /tf_static on ``node``; a bad transform goes to ``reject(topic,
    reason)``."""

    def __init__(self, node, odom_frame: str, reject: Callable[[str, str], None]):
        self.tree = TransformTree()
        self.odom = odom_frame
        self._reject = reject
        msg_defs.TF.subscription(node, lambda m: self._on_tf(m, static=False))
        msg_defs.TF_STATIC.subscription(node, lambda m: self._on_tf(m, static=True))

    def _on_tf(self, msg, static: bool) -> None:
        for t in msg.transforms:
            tr, r = t.transform.translation, t.transform.rotation
            try:
                tf = Transform.checked(tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w)
            except ValueError as exc:
                self._reject(msg_defs.TF.name, f'{t.header.frame_id} -> {t.child_frame_id}: {exc}')
                continue
            err = self.tree.set(t.header.frame_id, t.child_frame_id, tf,
                                to_sec(t.header.stamp), static)
            if err:
                self._reject(msg_defs.TF.name, err)

    def in_odom(self, goal: Pose2D, frame: str, now: float,
                max_age: float) -> tuple[Pose2D | None, str | None]:
        """``goal`` (given in ``frame``) in the odom frame, or (None, why not)."""
        if frame in ('', self.odom):
            return goal, None
        try:
            t = self.tree.lookup(self.odom, frame, now, max_age)
        except LookupError as exc:
            return None, f'{msg_defs.GOAL_POSE.name}.header.frame_id {frame!r}: {exc}'
        return t.apply(goal), None

    def frame_count(self) -> int:
        return len(self.tree.frames())
