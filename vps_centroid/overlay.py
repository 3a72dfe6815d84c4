"""What the node saw, drawn on the frame (``centroid_node``'s ``~/overlay``), pure (OpenCV).

Pixel convention: (x, y) with the origin at the centre of the top-left pixel, as the
centroids are. Circles and axes are drawn with OpenCV's sub-pixel ``shift`` (1/16 px),
so a drawn circle is centred on the centroid, not on its rounded pixel.
"""
from __future__ import annotations

import cv2
import numpy as np

from .errors import InvalidImageError

__all__ = ["draw_overlay", "axis_endpoints_px", "CIRCLE_BGR", "TEXT_BGR", "AXIS_BGR"]

CIRCLE_BGR = (0, 255, 0)
TEXT_BGR = (0, 255, 255)
#: x red, y green, z blue (RViz's colours for a frame's axes)
AXIS_BGR = ((0, 0, 255), (0, 255, 0), (255, 0, 0))
_SHIFT = 4
_ONE = 1 << _SHIFT


def _fixed(p) -> tuple:
    return int(round(float(p[0]) * _ONE)), int(round(float(p[1]) * _ONE))


def axis_endpoints_px(camera, pose, length_m: float) -> np.ndarray:
    """(4, 2) float64 raw-image pixels of the target frame's origin and of its x, y, z axes'
    ends at ``length_m`` (through the camera model, distortion included)."""
    pts = np.array([[0.0, 0.0, 0.0], [length_m, 0.0, 0.0], [0.0, length_m, 0.0], [0.0, 0.0, length_m]])
    return camera.project(pose.apply(pts))


def draw_overlay(gray, ids, xy, *, radius_px=None, camera=None, pose=None, axis_length_m: float = 0.0,
                 label_ids: bool = True) -> np.ndarray:
    """The frame as BGR with the identified circles, their ids and the pose axes drawn on it.

    Parameters
    ----------
    gray : (H, W) uint8 or uint16
        The frame (uint16 is shown by its high byte); never written to.
    ids : (N,) int
        Feature ids, drawn beside each centroid when ``label_ids``.
    xy : (N, 2) float64, (x, y) px
        Raw-image centroids.
    radius_px : (N,) float or float, px, optional
        Drawn circle radii (e.g. ``sqrt(area / pi)``); default 5 px.
    camera : CameraModel, optional
    pose : Pose, optional
        With ``camera`` and ``axis_length_m`` > 0, the target frame's axes are drawn
        (x red, y green, z blue) from its origin.

    Returns
    -------
    (H, W, 3) uint8, BGR
    """
    img = np.asarray(gray)
    if img.ndim != 2 or img.size == 0 or img.dtype not in (np.uint8, np.uint16):
        raise InvalidImageError(f"overlay needs a non-empty 2-D uint8/uint16 image, got shape {img.shape} "
                                f"dtype {img.dtype}")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    ids = np.asarray(ids).reshape(-1)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    r = np.broadcast_to(np.asarray(5.0 if radius_px is None else radius_px, dtype=np.float64), (len(xy),))
    for i, (p, rad) in enumerate(zip(xy, r, strict=True)):
        if not (np.all(np.isfinite(p)) and np.isfinite(rad)):
            continue
        cv2.circle(out, _fixed(p), int(round(rad * _ONE)), CIRCLE_BGR, 1, cv2.LINE_AA, _SHIFT)
        if label_ids and i < len(ids):
            org = (int(round(p[0] + rad + 2)), int(round(p[1] - rad - 2)))
            cv2.putText(out, str(int(ids[i])), org, cv2.FONT_HERSHEY_SIMPLEX, 0.35, TEXT_BGR, 1, cv2.LINE_AA)
    if camera is not None and pose is not None and axis_length_m > 0:
        ends = axis_endpoints_px(camera, pose, axis_length_m)
        if np.all(np.isfinite(ends)):
            for k in range(3):
                cv2.line(out, _fixed(ends[0]), _fixed(ends[k + 1]), AXIS_BGR[k], 2, cv2.LINE_AA, _SHIFT)
    return out
