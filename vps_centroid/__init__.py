"""vps_centroid: sub-pixel location of circular target features (the core, no rclpy).

The live ROS 2 nodes are in :mod:`vps_centroid.ros`; the offline tool is
:mod:`vps_analysis`. Importing this package never imports rclpy.

The names below are imported on first use (PEP 562), so that importing a light
submodule (``vps_centroid.errors``) does not load OpenCV and numpy: the command line
answers ``--help`` and bad paths at once.
"""
import importlib
import sys
import types

from .errors import InvalidImageError, ParameterError, PoseError, RecordingError, TargetError, VpsError

__version__ = "0.1.0"

__all__ = [
    "ESTIMATORS", "ExtractOptions", "Features", "InvalidImageError", "ParameterError", "PoseError",
    "RecordingError", "Target", "TargetError", "VpsError", "extract", "gray_levels", "load_target",
]

_LAZY = {"ESTIMATORS": "extract", "ExtractOptions": "extract", "Features": "extract", "extract": "extract",
         "gray_levels": "extract", "Target": "target", "load_target": "target"}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The import system binds a loaded submodule to its name on the package; keep the
    function :func:`extract` under the name ``extract`` (the submodule stays importable
    as ``vps_centroid.extract``), as the eager re-export did."""

    def __setattr__(self, name, value):
        if name == "extract" and isinstance(value, types.ModuleType):
            value = value.extract
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
