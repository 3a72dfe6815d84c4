"""The rosbags ROS 2 Jazzy typestore: message definitions and RIHS01 type hashes without rclpy."""
from __future__ import annotations

from functools import lru_cache

__all__ = ["typestore"]


@lru_cache(maxsize=1)
def typestore():
    """The rosbags ROS 2 Jazzy typestore (built once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)
