"""Record topics to a rosbag2 (MCAP, metadata version 9) with rosbags, from raw subscriptions.

Each topic's connection carries the QoS its publishers offer and the type hash, as
``ros2 bag record`` writes them, so ``ros2 bag info``/``play`` and Foxglove open the bag.
"""
from __future__ import annotations

import threading

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

import msg_defs

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _time(d: Duration) -> QosTime:
    ns = d.nanoseconds
    return QosTime(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def to_bag_qos(q: QoSProfile) -> Qos:
    return Qos(history=QosHistory(int(q.history)), depth=q.depth,
               reliability=QosReliability(int(q.reliability)),
               durability=QosDurability(int(q.durability)),
               deadline=_time(q.deadline), lifespan=_time(q.lifespan),
               liveliness=QosLiveliness(int(q.liveliness)),
               liveliness_lease_duration=_time(q.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(q.avoid_ros_namespace_conventions))


class BagRecorder:
    """Subscribes raw to ``topics`` on ``node`` and writes every message to ``path``.

    Call :meth:`start` once the publishers are discovered (their QoS is recorded), and
    :meth:`close` to write metadata.yaml and the MCAP summary.
    """

    def __init__(self, node: Node, path: str, topics=msg_defs.ALL_TOPICS):
        self.node = node
        self.path = path
        self.topics = topics
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._lock = threading.Lock()
        self._subs = []
        self.counts: dict[str, int] = {}

    def start(self) -> None:
        self.writer.open()
        for t in self.topics:
            full = self.node.resolve_topic_name(t.name)
            pubs = self.node.get_publishers_info_by_topic(full)
            for variant in msg_defs.VARIANTS.get(t.name, ()):     # record the type on offer
                if pubs and pubs[0].topic_type == variant.type_name:
                    t = variant
            offered = [to_bag_qos(i.qos_profile) for i in pubs if i.topic_type == t.type_name]
            conn = self.writer.add_connection(full, t.type_name, typestore=_TYPESTORE,
                                              offered_qos_profiles=offered or [to_bag_qos(t.qos)])
            self.counts[full] = 0
            qos = QoSProfile(depth=200, reliability=t.qos.reliability,
                             durability=t.qos.durability)
            self._subs.append(self.node.create_subscription(
                t.type, t.name, self._writer_for(conn, full), qos, raw=True))

    def _writer_for(self, conn, full: str):
        def write(raw: bytes) -> None:
            stamp = self.node.get_clock().now().nanoseconds
            with self._lock:
                if self.writer is not None:
                    self.writer.write(conn, stamp, raw)
                    self.counts[full] += 1
        return write

    def close(self) -> None:
        for s in self._subs:
            self.node.destroy_subscription(s)
        self._subs = []
        with self._lock:
            if self.writer is not None:
                self.writer.close()
                self.writer = None
