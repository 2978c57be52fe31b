"""cambada_motion: predictive omni-directional motion control (CAMBADA, RoboCup MSL).

``cambada_motion.core`` holds the algorithms of the paper as plain Python (no rclpy);
``cambada_motion.nodes`` holds the thin ROS 2 adapters; ``cambada_motion.can`` the CAN codec.
"""
