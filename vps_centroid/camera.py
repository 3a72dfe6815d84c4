"""Pinhole camera with plumb_bob distortion, as sensor_msgs/CameraInfo describes it.

Intrinsics K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels of the raw image, with the
package's pixel convention (centre of the top-left pixel at (0, 0), which is also ROS's
and OpenCV's). Distortion D = (k1, k2, p1, p2, k3) (OpenCV order).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import ParameterError

__all__ = ["CameraModel"]


@dataclass(frozen=True)
class CameraModel:
    """A calibrated camera.

    Attributes
    ----------
    width, height : int, px
    fx, fy, cx, cy : float, px
    dist : tuple of 5 floats
        plumb_bob (k1, k2, p1, p2, k3); zeros for an ideal pinhole.
    rectified : bool
        True when the images are already rectified (use P, not K and D).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    rectified: bool = False

    def __post_init__(self):
        if not (isinstance(self.width, (int, np.integer)) and isinstance(self.height, (int, np.integer))
                and self.width > 0 and self.height > 0):
            raise ParameterError(f"camera size must be positive whole pixels, got {self.width!r}x{self.height!r}")
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
                raise ParameterError(f"camera {name} must be finite, got {v!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise ParameterError(f"camera focal lengths must be > 0 px, got fx={self.fx!r}, fy={self.fy!r}")
        d = tuple(float(v) for v in self.dist)
        if len(d) < 5:
            d = d + (0.0,) * (5 - len(d))
        if not all(math.isfinite(v) for v in d):
            raise ParameterError(f"camera distortion must be finite, got {self.dist!r}")
        object.__setattr__(self, "dist", d[:5] if len(d) <= 5 else d)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """(5,) float64 distortion (k1, k2, p1, p2, k3)."""
        return np.asarray(self.dist, dtype=np.float64)

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.D != 0))

    @classmethod
    def from_camera_info(cls, *, width: int, height: int, k, d=(), p=None, distortion_model: str = "plumb_bob",
                         rectified: bool = False) -> "CameraModel":
        """From CameraInfo arrays (k: 9 values row-major, d, p: 12 values).

        Raises ParameterError for a degenerate CameraInfo (zeros, NaN, unknown model).
        """
        k = np.asarray(k, dtype=np.float64).reshape(-1)
        if k.size != 9 or not np.all(np.isfinite(k)) or k[0] <= 0 or k[4] <= 0:
            raise ParameterError(f"degenerate CameraInfo: K = {k.tolist()}")
        if rectified:
            pm = np.asarray(p, dtype=np.float64).reshape(-1)
            if pm.size != 12 or not np.all(np.isfinite(pm)) or pm[0] <= 0 or pm[5] <= 0:
                raise ParameterError(f"degenerate CameraInfo: P = {pm.tolist()}")
            return cls(int(width), int(height), pm[0], pm[5], pm[2], pm[6], (0.0,) * 5, True)
        d = np.asarray(d, dtype=np.float64).reshape(-1)
        if d.size and distortion_model not in ("plumb_bob", "rational_polynomial", ""):
            raise ParameterError(f"unsupported distortion model {distortion_model!r} (plumb_bob expected)")
        if not np.all(np.isfinite(d)):
            raise ParameterError(f"degenerate CameraInfo: D = {d[:12].tolist()}")
        if distortion_model in ("plumb_bob", "") and d.size not in (0, 5):
            raise ParameterError(f"plumb_bob D must hold 5 values (k1, k2, p1, p2, k3), got {d.size}: refused "
                                 "rather than cut")
        if distortion_model == "rational_polynomial":
            if d.size != 8:
                raise ParameterError(f"rational_polynomial D must hold 8 values, got {d.size}")
            if np.any(d[5:] != 0):
                raise ParameterError(f"rational_polynomial k4..k6 = {d[5:].tolist()} are not supported (the "
                                     "tilt and distortion corrections use plumb_bob): refused rather than dropped")
        d5 = tuple(d[:5]) + (0.0,) * max(0, 5 - d.size)
        return cls(int(width), int(height), k[0], k[4], k[2], k[5], d5, False)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project (N, 3) camera-frame points (m) to (N, 2) raw-image pixels (with distortion)."""
        pts = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        out, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.D)
        return out.reshape(-1, 2)

    def undistort_pixels(self, pixels: np.ndarray) -> np.ndarray:
        """Raw-image pixels (N, 2) -> ideal pinhole pixels of K (distortion removed)."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if not self.has_distortion:
            return px.reshape(-1, 2).copy()
        und = cv2.undistortPoints(px, self.K, self.D, None, None, self.K,
                                      (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12))
        return und.reshape(-1, 2)

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy,
                "cx": self.cx, "cy": self.cy, "dist": list(self.dist)}
