"""Reading bags back and measuring runs (numpy; no rclpy): works on the suite's own bags and
on a bag recorded on a robot with ``ros2 bag record``, given the topic names."""
