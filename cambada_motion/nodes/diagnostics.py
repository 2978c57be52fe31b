"""A node's status on /diagnostics (diagnostic_msgs), as rqt_robot_monitor shows it."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node


def diagnostic(node: Node, level: int, message: str, values: dict) -> DiagnosticArray:
    """One status named after the node (with its namespace), its key/values as strings."""
    status = DiagnosticStatus(level=level, name=f'{node.get_fully_qualified_name()}',
                              message=message, hardware_id=node.get_namespace())
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = node.get_clock().now().to_msg()
    return arr
