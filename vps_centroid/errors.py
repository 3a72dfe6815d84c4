"""One error hierarchy for the whole package.

Every error raised on purpose is a :class:`VpsError`; each subclass also inherits the
builtin a caller would expect (``ValueError`` for bad values, ``OSError`` for files), so
``except ValueError`` keeps working for people who do not know this module.
"""

__all__ = [
    "VpsError",
    "InvalidImageError",
    "TargetError",
    "ParameterError",
    "RecordingError",
    "PoseError",
]


class VpsError(Exception):
    """Root of every error this package raises on purpose."""


class InvalidImageError(VpsError, ValueError):
    """An image that cannot be processed: wrong shape, dtype, size or content."""


class TargetError(VpsError, ValueError):
    """A target description that is missing, malformed or physically impossible."""


class ParameterError(VpsError, ValueError):
    """A parameter outside its documented range (effect, preset, estimator, ...)."""


class RecordingError(VpsError, OSError):
    """A recording that cannot be read or written (missing, truncated, wrong topics)."""


class PoseError(VpsError, ValueError):
    """A pose that cannot be computed: too few features, a degenerate camera, ..."""
