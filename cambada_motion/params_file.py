"""The one reader of a ROS 2 params file (``config/cambada_motion.yaml`` or a robot's own):
its ``/**`` section (the robot description, shared by every node) and each node's
``/**/<node>`` section. No ROS import; the nodes themselves get their values from rclpy's
``--params-file``."""
from __future__ import annotations


def _section(doc: dict, key: str) -> dict:
    return dict((doc.get(key) or {}).get('ros__parameters') or {})


def read(path: str) -> dict:
    """The whole file, parsed."""
    import yaml
    with open(path) as f:
        return yaml.safe_load(f) or {}


def shared_values(path: str) -> dict:
    """The ``/**`` section's parameters."""
    return _section(read(path), '/**')


def node_values(node: str, path: str) -> dict:
    """The parameters ``node`` gets: the ``/**`` section, then its ``/**/<node>`` section
    over it (as rclpy applies them)."""
    doc = read(path)
    values = _section(doc, '/**')
    values.update(_section(doc, f'/**/{node}'))
    return values
