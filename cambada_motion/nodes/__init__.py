"""Thin ROS 2 adapters around :mod:`cambada_motion.core`: parameters, topics, one core call per cycle."""
