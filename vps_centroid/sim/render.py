"""Area-sampling renderer for discs: the base of the simulator.

A pixel's output is proportional to the area of it covered by the disc (section 3.1).
Two modes:

``exact``
    the covered area computed analytically (circle-rectangle intersection);
``pathre16``
    the paper's method after Pathre: perimeter pixels are divided into 16 x 16
    sub-pixels and their output is the number of sub-pixel centres inside the disc,
    capped at 255; fully covered pixels give 255, uncovered ones 0.

Pixel convention (see :mod:`vps_centroid.image`): pixel (i, j) covers
[j - 0.5, j + 0.5] x [i - 0.5, i + 0.5]; pixel centres sit at integer coordinates.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

__all__ = ["RENDER_MODES", "disc_coverage_stack", "render_discs"]

RENDER_MODES = ("exact", "pathre16")
_SUB = 16


def _quadrant_area(x: np.ndarray, y: np.ndarray, r: float) -> np.ndarray:
    """Signed area of {0 <= X <= x, 0 <= Y <= y} inside the disc of radius r at the origin,
    extended oddly in x and y (so rectangle areas follow by inclusion-exclusion)."""
    sx, sy = np.sign(x), np.sign(y)
    ax = np.minimum(np.abs(x), r)
    ay = np.minimum(np.abs(y), r)
    r2 = r * r
    xp = np.sqrt(np.maximum(r2 - ay * ay, 0.0))          # where the line Y = ay meets the circle

    def prim(t):                                         # integral of sqrt(r^2 - t^2) from 0 to t
        return 0.5 * (t * np.sqrt(np.maximum(r2 - t * t, 0.0)) + r2 * np.arcsin(np.clip(t / r, -1.0, 1.0)))

    inside = ax * ax + ay * ay <= r2
    area = np.where(inside, ax * ay, ay * xp + prim(ax) - prim(xp))
    return sx * sy * area


def disc_coverage_stack(centres_xy: np.ndarray, radius_px: float, shape: tuple[int, int], *,
                        mode: str = "exact") -> np.ndarray:
    """Coverage of K discs of one radius, each in its own window.

    Parameters
    ----------
    centres_xy : (K, 2) float64, (x, y) px
        Disc centres in window coordinates (pixel centres at integers).
    radius_px : float
        Disc radius (px), > 0.
    shape : (H, W)
        Window size.
    mode : {"exact", "pathre16"}
        See the module docstring.

    Returns
    -------
    (K, H, W) float64
        ``exact``: covered fraction in [0, 1]. ``pathre16``: the paper's 8-bit output
        divided by 255 (so 255 sub-pixel hits or a full pixel give 1.0).

    References
    ----------
    Seed paper section 3.1; U. Pathre, PhD thesis, Texas A&M, 1989.
    """
    if mode not in RENDER_MODES:
        raise ParameterError(f"render mode must be one of {RENDER_MODES}, got {mode!r}")
    if not (radius_px > 0 and math.isfinite(radius_px)):
        raise ParameterError(f"radius must be > 0 px, got {radius_px!r}")
    c = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
    h, w = shape
    r = float(radius_px)
    # corner coordinates relative to each centre: pixel j spans [j - .5, j + .5]
    xe = np.arange(w + 1, dtype=np.float64) - 0.5
    ye = np.arange(h + 1, dtype=np.float64) - 0.5
    dx = xe[None, None, :] - c[:, 0, None, None]          # (K, 1, W+1)
    dy = ye[None, :, None] - c[:, 1, None, None]          # (K, H+1, 1)
    a = _quadrant_area(dx, dy, r)                         # (K, H+1, W+1)
    cov = (a[:, 1:, 1:] - a[:, :-1, 1:] - a[:, 1:, :-1] + a[:, :-1, :-1])
    np.clip(cov, 0.0, 1.0, out=cov)
    if mode == "exact":
        return cov
    out = np.where(cov >= 1.0 - 1e-12, 255.0, 0.0)
    k, i, j = np.nonzero((cov > 0.0) & (cov < 1.0 - 1e-12))
    if k.size:
        # For every window column j and sub-column s: the global indices (0 .. 16 H - 1) of
        # the first and last sub-row centres inside the disc; sub-row b of pixel row i has
        # global index 16 i + b and centre y = i - 0.5 + (b + 0.5) / 16.
        sub = (np.arange(_SUB) + 0.5) / _SUB - 0.5                         # (16,)
        sx = (np.arange(w)[None, :, None] + sub[None, None, :]) - c[:, 0, None, None]   # (K, W, 16)
        h2 = r * r - sx * sx
        half = np.sqrt(np.maximum(h2, 0.0))
        top = c[:, 1, None, None] + 0.5                                  # disc centre from the window top
        lo = np.ceil((top - half) * _SUB - 0.5).astype(np.int32)
        hi = np.floor((top + half) * _SUB - 0.5).astype(np.int32) + 1    # exclusive
        hi = np.where(h2 >= 0.0, hi, lo)                                 # column misses the disc
        base = (_SUB * i).astype(np.int32)[:, None]
        lo_p, hi_p = lo[k, j], hi[k, j]                                  # (P, 16)
        cnt = (np.clip(hi_p - base, 0, _SUB) - np.clip(lo_p - base, 0, _SUB)).sum(axis=1)
        out[k, i, j] = np.minimum(cnt, 255)
    return out / 255.0


def render_discs(shape: tuple[int, int], centres_xy, radii_px, *, foreground: float = 255.0,
                 background: float = 0.0, mode: str = "exact", dtype=np.uint8) -> np.ndarray:
    """Render discs into one image: ``background + coverage * (foreground - background)``.

    Parameters
    ----------
    shape : (H, W)
    centres_xy : (N, 2) float64, (x, y) px
    radii_px : float or (N,) float64, px
    foreground, background : float
        Gray levels of the disc and of the plate (a dark target: foreground < background).
    mode : {"exact", "pathre16"}
    dtype : numpy dtype, optional
        ``uint8`` or ``uint16`` (rounded and clipped), or ``float64`` for the raw values.

    Returns
    -------
    (H, W) array of ``dtype``.
    """
    h, w = shape
    centres = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(radii_px, dtype=np.float64), (len(centres),))
    cov = np.zeros((h, w), dtype=np.float64)
    for (cx, cy), r in zip(centres, radii):
        x0 = max(int(math.floor(cx - r - 1)), 0)
        y0 = max(int(math.floor(cy - r - 1)), 0)
        x1 = min(int(math.ceil(cx + r + 2)), w)
        y1 = min(int(math.ceil(cy + r + 2)), h)
        if x1 <= x0 or y1 <= y0:
            continue
        patch = disc_coverage_stack(np.array([[cx - x0, cy - y0]]), r, (y1 - y0, x1 - x0), mode=mode)[0]
        cov[y0:y1, x0:x1] = np.minimum(cov[y0:y1, x0:x1] + patch, 1.0)
    img = background + cov * (foreground - background)
    if np.dtype(dtype) == np.float64:
        return img
    info = np.iinfo(dtype)
    return np.clip(np.rint(img), info.min, info.max).astype(dtype)
