"""vps_centroid: sub-pixel location of circular target features (the core, no rclpy).

The live ROS 2 nodes are in :mod:`vps_centroid.ros`; the offline tool is
:mod:`vps_analysis`. Importing this package never imports rclpy.
"""
from .errors import InvalidImageError, ParameterError, PoseError, RecordingError, TargetError, VpsError
from .extract import ESTIMATORS, ExtractOptions, Features, extract, gray_levels
from .target import Target, load_target

__version__ = "0.1.0"

__all__ = [
    "ESTIMATORS", "ExtractOptions", "Features", "InvalidImageError", "ParameterError", "PoseError",
    "RecordingError", "Target", "TargetError", "VpsError", "extract", "gray_levels", "load_target",
]
