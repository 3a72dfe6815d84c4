"""Is this pose the target, or a chance fit? The consistency test every pose passes.

Identification can put a handful of unrelated blobs (random discs, noise, a pattern on a
wall) on a lattice, and PnP fits *some* pose to any 4 points: 4 points give 8 equations
for 6 unknowns, 2 degrees of freedom of residual, so a pose from 4-5 features says
almost nothing about whether the blobs are the target. Measured before this test: random
discs gave a pose in 79 of 200 images, pure noise in 4 of 200 (``bench/bench_fuzz.py
--false-poses``). A pose is reported only when all of these hold, each a constraint of
the target that a chance lattice does not meet:

1. **enough features, spread over the target**: at least ``min_features`` (6: 12
   equations, 6 degrees of freedom of residual) whose grid positions enclose at least
   ``min_hull_cells`` grid cells (not a strip);
2. **the target's size**: each circle's measured area (px^2) against the area of the
   target's circle projected by the pose through the camera (a 16-gon through the lens
   model): the median ratio within ``area_ratio``. The pose's distance comes from the
   pitch; a lattice of blobs of the wrong size for that pitch fails here;
3. **reprojection RMS within what the noise allows**: ``rms <= max_rms_px`` and no
   single residual above ``max_residual_px``. The default 1 px is ~20x what a real target
   gives with this package's estimators and a calibrated camera (0.01-0.05 px), and
   below what a chance lattice gives (the smallest measured: 0.58 px, nearly all > 1 px);
   an uncalibrated camera with strong distortion can exceed it, which is then said.

Anything failing gives "no pose" with the reason. The test runs after identification and
pose (:meth:`vps_centroid.pose.PoseTracker.process` calls :func:`check_pose`), so it
holds for every identifier and grid type.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .errors import ParameterError

__all__ = ["ConsistencyOptions", "check_pose", "projected_circle_areas_px"]


@dataclass(frozen=True)
class ConsistencyOptions:
    """Thresholds of :func:`check_pose` (see the module docstring for where they come from).

    Attributes
    ----------
    min_features : int
        Fewest identified circles in a reported pose (>= 4).
    min_hull_cells : float
        Smallest area of the convex hull of their grid positions, in grid cells.
    area_ratio : (float, float)
        Allowed range of median(measured area / projected area).
    max_rms_px : float
        Largest reprojection RMS (ideal px).
    max_residual_px : float
        Largest single residual (ideal px).
    """

    min_features: int = 6
    min_hull_cells: float = 2.0
    area_ratio: tuple = (0.6, 1.6)
    max_rms_px: float = 1.0
    max_residual_px: float = 3.0

    def __post_init__(self):
        if not (isinstance(self.min_features, int) and self.min_features >= 4):
            raise ParameterError(f"min_features must be a whole number >= 4, got {self.min_features!r}")
        lo, hi = self.area_ratio
        if not (0 < lo < 1 < hi):
            raise ParameterError(f"area_ratio must be (lo, hi) with 0 < lo < 1 < hi, got {self.area_ratio!r}")
        for name in ("min_hull_cells", "max_rms_px", "max_residual_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name} must be >= 0, got {v!r}")


def projected_circle_areas_px(camera, pose, centres_m: np.ndarray, radius_m: float, n: int = 16) -> np.ndarray:
    """(K,) areas (raw px^2) of the target's circles as the camera sees them: each
    circle's boundary (``n`` points, in the target plane) projected through the lens."""
    from .pose import _camera_facts

    c = np.asarray(centres_m, np.float64).reshape(-1, 3)
    distorted = _camera_facts(camera)[1]
    if not distorted:                   # the pinhole: one compiled call (the same sums, in a loop)
        from . import _kernels

        return _kernels.circle_areas(camera.fx, camera.fy, camera.cx, camera.cy,
                                     np.ascontiguousarray(pose.rotation, np.float64),
                                     np.ascontiguousarray(pose.translation_m, np.float64),
                                     np.ascontiguousarray(c), _ring(float(radius_m), int(n)))
    pts = (c[:, None, :] + _ring(float(radius_m), int(n))[None]).reshape(-1, 3)
    cam_pts = pts @ pose.rotation.T + pose.translation_m
    if not np.all(cam_pts[:, 2] > 0):
        return np.full(len(c), np.nan)
    if distorted:
        px = camera.project(cam_pts).reshape(len(c), n, 2)
    else:       # the pinhole projection cv2.projectPoints computes without distortion
        px = (cam_pts[:, :2] / cam_pts[:, 2:3] * (camera.fx, camera.fy) + (camera.cx, camera.cy)).reshape(len(c), n, 2)
    x, y = px[..., 0], px[..., 1]
    x1 = np.concatenate([x[:, 1:], x[:, :1]], axis=1)
    y1 = np.concatenate([y[:, 1:], y[:, :1]], axis=1)
    return 0.5 * np.abs(np.sum(x * y1 - x1 * y, axis=1))


def _median_finite(v: np.ndarray) -> float:
    """``float(np.median(v))`` of a non-empty 1-D array of finite values, without np.median's
    Python overhead (it is on the per-frame path): the middle value of the sorted values, or
    the mean of the middle two as numpy takes it, ``(a + b) / 2``."""
    s = np.sort(v)
    h = len(s) // 2
    return float(s[h]) if len(s) % 2 else float((s[h - 1] + s[h]) / 2.0)


@lru_cache(maxsize=32)
def _ring(radius_m: float, n: int) -> np.ndarray:
    """(n, 3) points of a circle of ``radius_m`` about the origin of the target plane."""
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = np.stack([radius_m * np.cos(a), radius_m * np.sin(a), np.zeros(n)], axis=1)
    ring.setflags(write=False)
    return ring


def _hull_cells(rc: np.ndarray) -> float:
    if len(rc) < 3:
        return 0.0
    hull = cv2.convexHull(rc[:, ::-1].astype(np.float32).reshape(-1, 1, 2))
    return float(cv2.contourArea(hull))


@lru_cache(maxsize=64)
def _hull_cells_of(ids_bytes: bytes, cols: int) -> float:
    """:func:`_hull_cells` of the grid cells of these ids (int64 bytes): the same ids frame
    after frame while tracking, so computed once."""
    ids = np.frombuffer(ids_bytes, np.int64)
    return _hull_cells(np.stack(np.divmod(ids, cols), axis=1).astype(np.float64))


def check_pose(estimate, identification, features, target, camera, options: ConsistencyOptions | None = None):
    """Why this pose is not the target, or None when it passes every test.

    Parameters
    ----------
    estimate : PoseEstimate (truthy)
    identification : Identification (its ``feature_index`` indexes ``features``)
    features : Features or None (areas; without them the size test is skipped)
    target : Target
    camera : CameraModel
    options : ConsistencyOptions, optional

    Returns
    -------
    str or None
    """
    o = options or ConsistencyOptions()
    ids = np.asarray(estimate.ids, np.int64)
    n = len(ids)
    if n < o.min_features:
        return (f"only {n} features: a pose from fewer than {o.min_features} cannot be told from a chance "
                "fit of unrelated blobs")
    cells = _hull_cells_of(np.ascontiguousarray(ids).tobytes(), int(target.cols))
    if cells < o.min_hull_cells:
        return (f"the {n} features cover {cells:g} grid cell(s) of the target, fewer than {o.min_hull_cells:g} "
                "(a strip, not the target)")
    res = np.asarray(estimate.residuals_px, np.float64).reshape(-1, 2)
    rms = float(estimate.reprojection_rms_px)
    if not math.isfinite(rms) or rms > o.max_rms_px:
        return (f"reprojection RMS {rms:.3g} px is more than the {o.max_rms_px:g} px the noise allows (not the "
                "target, or a wrong camera model)")
    worst = math.sqrt(float(np.einsum("na,na->n", res, res).max())) if len(res) else 0.0
    if worst > o.max_residual_px:
        return f"one feature is {worst:.3g} px off the target's grid (more than {o.max_residual_px:g} px)"
    if features is not None and len(identification.feature_index) == n and getattr(features, "area", None) is not None:
        meas = np.asarray(features.area, np.float64)[np.asarray(identification.feature_index)]
        order = np.argsort(np.asarray(identification.ids))
        meas = meas[order]                              # estimate.ids are sorted like identification's
        from .pose import _target_points

        pred = projected_circle_areas_px(camera, estimate.pose, _target_points(target)[ids], target.radius_m)
        ok = np.isfinite(meas) & np.isfinite(pred) & (pred > 0) & (meas > 0)
        if ok.sum() >= 3:
            ratio = _median_finite(meas[ok] / pred[ok])
            lo, hi = o.area_ratio
            if not lo <= ratio <= hi:
                return (f"the blobs are {ratio:.2f} x the area the target's circles have at this pose "
                        f"(allowed {lo:g}-{hi:g}): not the target's circles")
    return None
