"""Record topics to a rosbag2 (MCAP, metadata version 9) with rosbags, from raw subscriptions.

Written as ``ros2 bag record`` with rosbag2's MCAP storage writes it, so that ``ros2 bag
info``/``play``, Foxglove and a plain MCAP reader without metadata.yaml open it:

- each MCAP channel's metadata holds ``offered_qos_profiles`` (the QoS the topic's
  publishers offer, from the graph) and ``topic_type_hash`` (RIHS01);
- ``ros_distro`` (metadata.yaml and the MCAP's own copy of it) is the distribution,
  ``$ROS_DISTRO`` or ``jazzy``, not the writing library;
- a topic enters the bag when it has a publisher, with that publisher's QoS: at start, or
  with its first message. A topic nobody publishes is not in the bag (no invented QoS).
"""
from __future__ import annotations

import os
import threading
from typing import Callable
from io import BytesIO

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


def ros_distro() -> str:
    return os.environ.get('ROS_DISTRO') or 'jazzy'


def _patch_storage(writer: Writer) -> None:
    """rosbag2's MCAP channel metadata and ros_distro on rosbags' MCAP storage (opened)."""
    from rosbags.rosbag2 import storage_mcap as sm
    storage = writer.storage
    if not isinstance(storage, sm.McapWriter):
        return

    def add_connection(connection, offered_qos_profiles: str) -> None:
        body = BytesIO()      # an MCAP map<string, string>: the pairs, length-prefixed
        for k, v in (('offered_qos_profiles', offered_qos_profiles),
                     ('topic_type_hash', connection.digest)):
            sm.write_string(body, k)
            sm.write_string(body, v)
        storage.channels.append(sm.Channel(
            connection.id, connection.msgtype, connection.topic,
            connection.ext.serialization_format, body.getvalue()))
        storage.channel_stats[connection.id] = 0
        sm.write_channel(storage.chunk.bio, storage.channels[-1], storage.schemas)

    close = storage.close

    def close_with_distro(version: int, metadata: str) -> None:
        close(version, metadata.replace('ros_distro: rosbags', f'ros_distro: {ros_distro()}'))
    storage.add_connection = add_connection
    storage.close = close_with_distro


class BagRecorder:
    """Subscribes raw to ``topics`` on ``node`` and writes every message to ``path``.

    Call :meth:`start` once the publishers are discovered (their QoS is recorded), and
    :meth:`close` to write metadata.yaml and the MCAP summary. ``clock``: the receive time
    (ns) each message is logged with (default: the node's clock). ``ordered``: the messages
    of one receive time are written in a fixed order, by topic, then as published where a
    topic has one publisher and by their content where it has several (/diagnostics), not in
    the order the middleware delivered them: with the lockstep clock two runs then give
    the same bag.
    """

    def __init__(self, node: Node, path: str, topics=msg_defs.ALL_TOPICS,
                 clock: Callable[[], int] | None = None, ordered: bool = False):
        self.node = node
        #: receive time, ns: the node's clock, or (lockstep) the driver's simulated one
        self.clock = clock or (lambda: node.get_clock().now().nanoseconds)
        self.path = path
        self.topics = topics
        self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._lock = threading.Lock()
        self._subs = []
        self.counts: dict[str, int] = {}
        self.ordered = ordered
        self._held: list = []        # ordered: the messages of the newest receive time
        self._held_at: int | None = None
        self._publishers: dict[str, int] = {}

    def start(self) -> None:
        self.writer.open()
        _patch_storage(self.writer)
        for t in self.topics:
            full = self.node.resolve_topic_name(t.name)
            pubs = self.node.get_publishers_info_by_topic(full)
            for variant in msg_defs.VARIANTS.get(t.name, ()):     # record the type on offer
                if pubs and pubs[0].topic_type == variant.type_name:
                    t = variant
            conn = {'c': self._connect(full, t)}      # None until a publisher is known
            qos = QoSProfile(depth=200, reliability=t.qos.reliability,
                             durability=t.qos.durability)
            self._subs.append(self.node.create_subscription(
                t.type, t.name, self._writer_for(conn, full, t), qos, raw=True))

    def matched(self) -> bool:
        """Every publisher the graph shows on a recorded topic is matched to this
        recorder. A DDS writer can stall for a few hundred milliseconds while it matches a
        new reader (seen here: hwcomm's publish blocked 0.2-0.66 s when the recorder
        joined), so a run waits for this before it starts."""
        for t, sub in zip(self.topics, self._subs):
            full = self.node.resolve_topic_name(t.name)
            if sub.get_publisher_count() < self.node.count_publishers(full):
                return False
        return True

    def _connect(self, full: str, t):
        """The topic's connection, with its publishers' QoS; None while it has none."""
        offered = [to_bag_qos(i.qos_profile) for i in self.node.get_publishers_info_by_topic(full)
                   if i.topic_type == t.type_name]
        if not offered:
            return None
        with self._lock:
            if self.writer is None:
                return None
            self.counts[full] = 0
            return self.writer.add_connection(full, t.type_name, typestore=_TYPESTORE,
                                              offered_qos_profiles=offered)

    def _writer_for(self, conn: dict, full: str, t):
        def write(raw: bytes) -> None:
            stamp = self.clock()
            if conn['c'] is None:     # the first message of a topic discovered late
                conn['c'] = self._connect(full, t)
                if conn['c'] is None:
                    return
            with self._lock:
                if self.writer is None:
                    return
                self.counts[full] += 1
                if not self.ordered:
                    self.writer.write(conn['c'], stamp, raw)
                    return
                if stamp != self._held_at:
                    self._flush()
                    self._held_at = stamp
                raw = bytes(raw)
                self._held.append((full, self._normal(raw, t) if self._shared(full)
                                   else len(self._held), raw, conn['c']))
        return write

    @staticmethod
    def _normal(raw: bytes, t) -> bytes:
        """The message's bytes with zeroed padding (as rosbags writes it): Fast DDS leaves
        the CDR alignment padding uninitialised, so raw bytes do not order equal messages
        alike."""
        return bytes(_TYPESTORE.serialize_cdr(_TYPESTORE.deserialize_cdr(raw, t.type_name),
                                              t.type_name))

    def _shared(self, full: str) -> bool:
        """``full`` has several publishers (looked up once per topic)."""
        if full not in self._publishers:
            self._publishers[full] = len(self.node.get_publishers_info_by_topic(full))
        return self._publishers[full] > 1

    def _flush(self) -> None:
        for _, _, raw, c in sorted(self._held, key=lambda m: m[:3]):
            self.writer.write(c, self._held_at, raw)
        self._held = []

    def close(self) -> None:
        for s in self._subs:
            self.node.destroy_subscription(s)
        self._subs = []
        with self._lock:
            if self.writer is not None:
                self._flush()
                self.writer.close()
                self.writer = None
        meta = os.path.join(self.path, 'metadata.yaml')    # rosbags writes its own name
        if os.path.exists(meta):
            with open(meta) as f:
                text = f.read()
            with open(meta, 'w') as f:
                f.write(text.replace('ros_distro: rosbags', f'ros_distro: {ros_distro()}'))
