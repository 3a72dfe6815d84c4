"""How every node executable runs: init, build, spin, and shut down cleanly.

A bad start-up value is one line ``ERROR: ...`` and exit 2; SIGINT, an external shutdown,
or an RCLError raised because SIGINT shut the context down mid-spin (wait set or publish)
is a clean exit 0. Only those are caught (ros2/demos' habit).
"""
from __future__ import annotations

import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from vps_centroid.errors import VpsError

__all__ = ["spin_node"]


def spin_node(make_node, args=None) -> int:
    """Run ``make_node()`` until shutdown; the executable's exit code."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (VpsError, InvalidParameterValueException) as err:   # a bad value at start: one line
            print(f"ERROR: {err}", flush=True)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
