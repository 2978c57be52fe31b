"""The package's installed share files (config, DBC), without ROS imports."""
from __future__ import annotations

import os


def package_share_file(*parts: str) -> str:
    """A file of the installed share/cambada_motion, or of the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory('cambada_motion'), *parts)
        if os.path.exists(path):
            return path
    except (LookupError, OSError, ValueError):
        pass
    return os.path.join(os.path.dirname(__file__), '..', *parts)


def config_file() -> str:
    """The installed ``config/cambada_motion.yaml``: the robot description and the nodes'
    parameters."""
    return package_share_file('config', 'cambada_motion.yaml')
