"""Target area vs centroid repeatability (seed paper section 3.2.4, Fig. 11).

If scan-line jitter is independent between lines, a circle of radius r spans about 2r
lines and its horizontal centroid averages their shifts: std x ~ r^(-1/2); vertical
jitter does not average that way, so std y barely falls. The slope of log std against
log r says which regime a recording is in (-1/2: independent lines; 0: whole-frame
motion or correlated lines).

References
----------
Seed paper section 3.2.4, Fig. 11 (radii 28-84 px, 1000 images, 5 repeats).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vps_centroid.errors import ParameterError

__all__ = ["AreaTrend", "area_trend"]


@dataclass(frozen=True)
class AreaTrend:
    """Std vs radius and the log-log slopes.

    Attributes
    ----------
    radius_px : (K,) float
    std_x_px, std_y_px : (K,) float
    slope_x, slope_y : float, d log std / d log r
    slope_x_se, slope_y_se : float, standard errors of the slopes (NaN with < 3 radii)
    """

    radius_px: np.ndarray
    std_x_px: np.ndarray
    std_y_px: np.ndarray
    slope_x: float
    slope_y: float
    slope_x_se: float
    slope_y_se: float

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}


def _fit(lr, ls):
    A = np.column_stack([np.ones_like(lr), lr])
    coef, res, *_ = np.linalg.lstsq(A, ls, rcond=None)
    if lr.size < 3:
        return float(coef[1]), float("nan")
    r = ls - A @ coef
    s2 = float(r @ r) / (lr.size - 2)
    return float(coef[1]), float(np.sqrt(s2 / np.sum((lr - lr.mean()) ** 2)))


def area_trend(radius_px, std_x_px, std_y_px) -> AreaTrend:
    """Fit log std = a + b log r for x and y (at least 2 distinct radii)."""
    r = np.asarray(radius_px, float)
    sx = np.asarray(std_x_px, float)
    sy = np.asarray(std_y_px, float)
    if r.size < 2 or np.unique(r).size < 2 or np.any(r <= 0) or np.any(sx <= 0) or np.any(sy <= 0):
        raise ParameterError(f"need >= 2 distinct radii with positive stds, got radii {r.tolist()}")
    o = np.argsort(r)
    r, sx, sy = r[o], sx[o], sy[o]
    bx, bxe = _fit(np.log(r), np.log(sx))
    by, bye = _fit(np.log(r), np.log(sy))
    return AreaTrend(r, sx, sy, bx, by, bxe, bye)
