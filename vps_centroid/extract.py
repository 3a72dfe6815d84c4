"""Feature extraction: image -> circle centroids to sub-pixel accuracy.

Three estimators, one pipeline (threshold, external contours, shape filters, a window
per blob, then one vectorised estimator over the stack of windows):

``binary``
    first moment of the thresholded blob: the seed paper's method (section 2, 3.1);
``weighted``
    first moment of the background-subtracted gray levels over a window around the
    blob: with area-sampling optics each pixel's weight is its covered fraction, so
    the quantization error nearly vanishes;
``ellipse``
    an ellipse fitted (OpenCV ``fitEllipseDirect``) to sub-pixel edge points, the
    places where the gray level crosses the threshold, interpolated linearly between
    neighbouring pixels.

Threshold ``auto`` is midway between background and circle gray levels (section 3.2.1),
taken from each circle's neighbourhood, not the whole image, so that a dark floor around
the target, vignetting or uneven light do not set it. Two steps, with library routines:

1. candidates: per tile of about 1/8 of the image, the midway level between the modes
   either side of Otsu's split of the tile's histogram (``cv2.calcHist``; tiles with one
   level take their nearest tile's), bilinear
   between tile centres (``cv2.resize``);
2. each candidate re-cut at its own midway level: the median of its pixels one pixel in
   from its edge (``cv2.erode``) and the median of the plate 2-6 px outside it
   (``cv2.dilate``), other blobs excluded; where both are within 10 % of the contrast of
   the image's own levels, the image's are used (less noise; a plainly lit image gives
   exactly the whole-image rule's result).

A blob whose own contrast is under ``min_peak_fraction`` of the typical circle's is a
shallow dip (shadow, smudge) and is dropped. A numeric threshold is one gray level for the
whole image, as before. On noiseless renders both steps give exactly the image's midway
level. Pixel coordinates as in :mod:`vps_centroid.image` (centre of the top-left pixel
is (0, 0)).

The estimators are exposed on window stacks (:func:`estimate_windows`) so the
quantization study and the live node use exactly the same arithmetic.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from .errors import ParameterError
from .image import to_gray

__all__ = [
    "ESTIMATORS",
    "ExtractOptions",
    "Feature",
    "Features",
    "GrayLevels",
    "estimate_windows",
    "extract",
    "gray_levels",
]

ESTIMATORS = ("binary", "weighted", "ellipse")
# Circularity (4 pi A / (P + pi)^2) above which an outline is accepted as round without the
# ellipse test: digital discs of radius >= 2 px give 0.89-0.96, a square 0.80-0.845, an
# ellipse of axis ratio 0.7 at most 0.85.
_ROUND = 0.87
POLARITY_CHOICES = ("bright", "dark", "auto")
# the full search's compiled kernels (module _search_kernels); False: the numpy path (the tests
# compare the two)
_SEARCH_KERNELS = True
_BGR_WEIGHTS = tuple(np.float32(v) for v in (0.114, 0.587, 0.299))     # image._gray_from_colour's, for bgr8


@dataclass(frozen=True)
class ExtractOptions:
    """How to find and measure circles. Validated on construction.

    Attributes
    ----------
    estimator : {"binary", "weighted", "ellipse"}
    threshold : "auto" or float
        Gray level for the whole image; ``auto`` = midway between each circle's own
        background and circle levels (module docstring).
    polarity : {"bright", "dark", "auto"}
        ``auto`` tries both and keeps the one with more accepted circles.
    min_area_px, max_area_px : float
        Accepted blob area (thresholded pixel count, px^2).
    min_circularity : float
        4 pi A / P^2 of the blob's outer contour (1 for a circle; an ellipse of axis
        ratio 0.5 gives about 0.84).
    max_ellipse_deviation : float
        Largest relative radial distance of the blob's outline from the ellipse with the
        blob's own second moments, beyond a digitisation allowance of 1 px / radius:
        a circle seen at any tilt passes, a square (0.22) or a shadow does not.
    reject_border : bool
        Drop blobs that touch the image border (their centroid is truncated).
    margin_px : int
        Window margin around the blob's bounding box for ``weighted``/``ellipse`` (px).
    min_contrast : float
        Foreground minus background, in gray levels of 8-bit (scaled for 16-bit), below
        which the image is said to hold no target.
    min_peak_fraction : float
        Rejects shallow dips (shadows, smudges) that barely cross the threshold: with
        ``auto``, a blob's own contrast (circle minus background level) must be at least this
        fraction of the median blob's; with a numeric threshold, its most extreme gray level
        must lie beyond the threshold by this fraction of the threshold-to-circle distance.
    max_transitions : int
        Bound on the work of one image (0: none): more threshold crossings along the rows
        than this and the image is refused as "too busy" (noise, texture) before contours
        are traced, which is the one step whose time grows with the clutter (OpenCV cannot
        be interrupted; a 1080p noise image has 1e6 crossings and 1.4e5 contours).
    max_blobs : int
        Bound on the contours examined (0: none); more, and the image is refused.
    background : {"auto", "level", "plane"}
        The ``weighted`` estimator's background under each blob. ``level``: the mean of the
        window's outer ring (least noise: right for an evenly lit plate). ``plane``: a plane
        fitted to that ring, and for dark circles the gray levels divided by it
        (flat-field: the plate's level is the local illumination); the weights are then
        limited to the blob's moment ellipse grown by ``margin_px``. Right under uneven
        light: a gradient of 0.5 gray levels/px biased a r = 15 px centroid by 0.62 px
        with ``level`` and by < 0.001 px with ``plane``, at the cost of 1.3x the noise
        (0.0048 vs 0.0036 px at 1 gray level of noise). ``auto``: ``plane`` for dark
        circles (printed targets under room light), ``level`` for bright ones.
    """

    estimator: str = "weighted"
    threshold: object = "auto"
    polarity: str = "bright"
    min_area_px: float = 12.0
    max_area_px: float = 1.0e6
    min_circularity: float = 0.6
    max_ellipse_deviation: float = 0.08
    reject_border: bool = True
    margin_px: int = 3
    min_contrast: float = 20.0
    min_peak_fraction: float = 0.5
    background: str = "auto"
    max_transitions: int = 0
    max_blobs: int = 0

    def __post_init__(self):
        if self.estimator not in ESTIMATORS:
            raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.polarity not in POLARITY_CHOICES:
            raise ParameterError(f"polarity must be one of {POLARITY_CHOICES}, got {self.polarity!r}")
        if isinstance(self.threshold, str):
            if self.threshold != "auto":
                raise ParameterError(f"threshold must be 'auto' or a gray level, got {self.threshold!r}")
        elif not (isinstance(self.threshold, (int, float)) and math.isfinite(self.threshold)
                  and self.threshold >= 0):
            raise ParameterError(f"threshold must be 'auto' or a gray level >= 0, got {self.threshold!r}")
        if not (0 <= self.min_area_px < self.max_area_px):
            raise ParameterError(
                f"area limits must satisfy 0 <= min_area_px < max_area_px, got {self.min_area_px!r}, "
                f"{self.max_area_px!r}")
        for name in ("min_circularity", "max_ellipse_deviation"):
            v = getattr(self, name)
            if not (0 <= v <= 1):
                raise ParameterError(f"{name} must be in [0, 1], got {v!r}")
        if not (isinstance(self.margin_px, (int, np.integer)) and 0 <= self.margin_px <= 50):
            raise ParameterError(f"margin_px must be a whole number in [0, 50], got {self.margin_px!r}")
        if self.background not in ("auto", "level", "plane"):
            raise ParameterError(f"background must be 'auto', 'level' or 'plane', got {self.background!r}")
        if not (0 <= self.min_peak_fraction <= 1):
            raise ParameterError(f"min_peak_fraction must be in [0, 1], got {self.min_peak_fraction!r}")
        for name in ("max_transitions", "max_blobs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ParameterError(f"{name} must be a whole number >= 0 (0: no bound), got {v!r}")
        if not (self.min_contrast >= 0):
            raise ParameterError(f"min_contrast must be >= 0, got {self.min_contrast!r}")


@dataclass(frozen=True)
class GrayLevels:
    """Background and circle gray levels of an image and the threshold between them."""

    background: float
    foreground: float
    threshold: float


@dataclass(frozen=True)
class Feature:
    """One circle: centroid (x, y) px, area px^2, bbox (x0, y0, w, h) px, mean gray level."""

    x: float
    y: float
    area: float
    bbox: tuple
    mean_intensity: float


@dataclass(frozen=True)
class Features:
    """The circles found in one image, as arrays (N = number of features).

    Attributes
    ----------
    xy : (N, 2) float64, (x, y) px
        Centroids by ``estimator``.
    area : (N,) float64, px^2
        ``binary``: thresholded pixel count; ``weighted``: summed covered fraction;
        ``ellipse``: pi a b of the fitted ellipse.
    bbox : (N, 4) int64, (x0, y0, w, h) px of the thresholded blob
    mean_intensity : (N,) float64, gray levels over the thresholded blob
    levels : GrayLevels or None
    reason : str or None
        Why nothing was found, when nothing was.
    hollow : (N,) bool
        The blob has a hole (a donut: a marker, never a circle feature; see
        :mod:`vps_centroid.identify`).
    local_levels : (N,) bool
        The blob was cut at its own levels, not the image's (its background or circle level
        differed from the image's by more than 10 % of the contrast).
    """

    xy: np.ndarray
    area: np.ndarray
    bbox: np.ndarray
    mean_intensity: np.ndarray
    estimator: str
    polarity: str
    levels: GrayLevels | None = None
    reason: str | None = None
    rejected: dict = field(default_factory=dict)
    hollow: np.ndarray | None = None
    local_levels: np.ndarray | None = None

    def __post_init__(self):
        for name in ("hollow", "local_levels"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.zeros(len(self.xy), bool))

    def __len__(self) -> int:
        return len(self.xy)

    def __iter__(self):
        for k in range(len(self)):
            yield Feature(float(self.xy[k, 0]), float(self.xy[k, 1]), float(self.area[k]),
                          tuple(int(v) for v in self.bbox[k]), float(self.mean_intensity[k]))

    @property
    def x(self) -> np.ndarray:
        return self.xy[:, 0]

    @property
    def y(self) -> np.ndarray:
        return self.xy[:, 1]

    def select(self, index) -> "Features":
        """The features at ``index`` (an int array or a boolean mask), same levels."""
        return replace(self, xy=self.xy[index], area=self.area[index], bbox=self.bbox[index],
                       mean_intensity=self.mean_intensity[index], hollow=self.hollow[index],
                       local_levels=self.local_levels[index])

    def to_dicts(self) -> list[dict]:
        return [{"x": f.x, "y": f.y, "area": f.area, "bbox": list(f.bbox),
                 "mean_intensity": f.mean_intensity} for f in self]

    @classmethod
    def empty(cls, estimator: str, polarity: str, reason: str, levels: GrayLevels | None = None,
              rejected: dict | None = None) -> "Features":
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 4), np.int64), np.zeros(0),
                   estimator, polarity, levels, reason, rejected or {})


def _histogram(gray: np.ndarray) -> tuple[np.ndarray, float]:
    """Histogram (of every second pixel of every second row for large images: the levels
    do not need more) and the gray value per bin (1 for uint8, 16 for uint16)."""
    step = 4 if gray.size > 160_000 else 2 if gray.size > 40_000 else 1
    sample = gray[::step, ::step]
    if gray.dtype == np.uint8:
        return cv2.calcHist([sample], [0], None, [256], [0, 256]).ravel(), 1.0
    return cv2.calcHist([sample], [0], None, [4096], [0, 65536]).ravel(), 16.0


def gray_levels(image, *, polarity: str = "bright") -> GrayLevels | None:
    """Background and circle levels: the histogram's modes either side of Otsu's split.

    Returns None when the image has a single gray level.

    References
    ----------
    Seed paper section 3.2.1 ("the threshold will be set to midway between the gray
    levels of the black and white regions"); N. Otsu, IEEE SMC 9(1), 1979.
    """
    return _levels_from_histogram(*_histogram(to_gray(image)), polarity)


def _levels_from_histogram(hist: np.ndarray, width: float, polarity: str) -> GrayLevels | None:
    if np.count_nonzero(hist) < 2:
        return None
    p = hist / hist.sum()
    w0 = np.cumsum(p)[:-1]
    mu = np.cumsum(p * np.arange(len(hist)))
    # Otsu: maximise the between-class variance; w0 in (0, 1) wherever both classes exist
    denom = w0 * (1.0 - w0)
    between = np.zeros_like(w0)
    np.divide((mu[-1] * w0 - mu[:-1]) ** 2, denom, out=between, where=denom > 0)
    split = int(np.argmax(between))                      # class 0: bins <= split
    low = float(np.argmax(hist[: split + 1]))
    high = float(split + 1 + np.argmax(hist[split + 1:]))
    low_v, high_v = (low + 0.5) * width - 0.5 * (width > 1), (high + 0.5) * width - 0.5 * (width > 1)
    if width == 1:
        low_v, high_v = low, high
    bg, fg = (low_v, high_v) if polarity == "bright" else (high_v, low_v)
    return GrayLevels(background=bg, foreground=fg, threshold=0.5 * (low_v + high_v))


def estimate_windows(windows: np.ndarray, *, estimator: str, threshold: float, background,
                     foreground, polarity: str = "bright", blob_mask: np.ndarray | None = None,
                     valid_mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and area of one circle in each window of a stack.

    Parameters
    ----------
    windows : (K, H, W) float array, gray levels
    estimator : {"binary", "weighted", "ellipse"}
    threshold : float
        Gray level between background and circle.
    background, foreground : float or (K,) float
        Plate and circle levels (per window, or one for all).
    polarity : {"bright", "dark"}
    blob_mask : (K, H, W) bool, optional
        Pixels allowed in the binary blob (the blob's bounding box, minus other blobs).
    valid_mask : (K, H, W) bool, optional
        Pixels that belong to this window (padding and other blobs excluded).

    Returns
    -------
    xy : (K, 2) float64, (x, y) px in window coordinates (NaN where it failed)
    area : (K,) float64, px^2
    """
    win = np.asarray(windows)
    if win.dtype.kind not in "fui":
        raise ParameterError(f"windows must be a numeric (K, H, W) stack, got dtype {win.dtype}")
    k, h, w = win.shape
    sign = 1.0 if polarity == "bright" else -1.0
    xs = np.arange(w, dtype=np.float64)
    ys = np.arange(h, dtype=np.float64)
    if estimator == "binary":
        m = (win >= threshold) if polarity == "bright" else (win <= threshold)
        if valid_mask is not None:
            m &= valid_mask
        if blob_mask is not None:
            m &= blob_mask
        col, row = _marginals(m)
        m00 = col.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            xy = np.stack([col @ xs / m00, row @ ys / m00], axis=1)
        return xy, m00
    bg = np.broadcast_to(np.asarray(background, np.float64), (k,))
    fg = np.broadcast_to(np.asarray(foreground, np.float64), (k,))
    if estimator == "weighted":
        # moments of (I - bg) from the marginals of I and of the window's support
        if valid_mask is not None:
            win = win * valid_mask
            vcol, vrow = _marginals(valid_mask)
        else:
            vcol = np.full((k, w), float(h))
            vrow = np.full((k, h), float(w))
        col, row = _marginals(win)
        m00 = sign * (col.sum(axis=1) - bg * vcol.sum(axis=1))
        m10 = sign * (col @ xs - bg * (vcol @ xs))
        m01 = sign * (row @ ys - bg * (vrow @ ys))
        with np.errstate(invalid="ignore", divide="ignore"):
            xy = np.stack([m10 / m00, m01 / m00], axis=1)
            area = m00 / (sign * (fg - bg))
        xy[~(m00 > 0)] = np.nan
        return xy, area
    if estimator == "ellipse":
        valid = np.ones(win.shape, bool) if valid_mask is None else valid_mask
        return _ellipse_windows(win.astype(np.float64), threshold, valid)
    raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")


def _marginals(stack: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Column sums (K, W) and row sums (K, H) of a (K, H, W) stack, as float64.

    Computed as matrix products in float32 when every partial sum is an exact float32
    integer (8-bit images, masks): several times faster than ``sum(axis=...)``.
    """
    k, h, w = stack.shape
    exact32 = stack.dtype == np.bool_ or (stack.dtype.kind in "ui" and stack.dtype.itemsize == 1) or (
        stack.dtype.kind in "ui" and max(h, w) * float(np.iinfo(stack.dtype).max) < 2 ** 24)
    ft = np.float32 if exact32 else np.float64
    f = stack.astype(ft, copy=False)
    col = (np.ones(h, ft) @ f).astype(np.float64)
    row = (f @ np.ones(w, ft)).astype(np.float64)
    return col, row


def _ellipse_windows(win: np.ndarray, threshold: float, valid: np.ndarray):
    d = win - threshold
    # horizontal crossings between (i, j) and (i, j+1); vertical between (i, j) and (i+1, j)
    hx = (d[:, :, :-1] * d[:, :, 1:] < 0) & valid[:, :, :-1] & valid[:, :, 1:]
    vy = (d[:, :-1, :] * d[:, 1:, :] < 0) & valid[:, :-1, :] & valid[:, 1:, :]
    kh, ih, jh = np.nonzero(hx)
    th = d[kh, ih, jh] / (d[kh, ih, jh] - d[kh, ih, jh + 1])
    kv, iv, jv = np.nonzero(vy)
    tv = d[kv, iv, jv] / (d[kv, iv, jv] - d[kv, iv + 1, jv])
    kk = np.concatenate([kh, kv])
    px = np.concatenate([jh + th, jv.astype(np.float64)])
    py = np.concatenate([ih.astype(np.float64), iv + tv])
    order = np.argsort(kk, kind="stable")
    kk, px, py = kk[order], px[order], py[order]
    bounds = np.searchsorted(kk, np.arange(win.shape[0] + 1))
    xy = np.full((win.shape[0], 2), np.nan)
    area = np.full(win.shape[0], np.nan)
    for n in range(win.shape[0]):
        a, b = bounds[n], bounds[n + 1]
        if b - a < 6:
            continue
        pts = np.stack([px[a:b], py[a:b]], axis=1).astype(np.float32)
        (ex, ey), (ma, mi), _ = cv2.fitEllipseDirect(pts)
        if not (np.isfinite(ex) and np.isfinite(ey) and ma > 0 and mi > 0):
            continue
        xy[n] = (ex, ey)
        area[n] = math.pi * ma * mi / 4.0
    return xy, area


def _ellipse_like(contours: list, tol: float) -> np.ndarray:
    """(K,) bool: each outline lies on the ellipse of its own polygon's second moments.

    Vectorised over all outlines at once (points concatenated; polygon moments by
    Green's theorem): the relative spread of the Mahalanobis radius of the outline's
    points must stay within ``tol`` plus a digitisation allowance of 1 px / radius.
    """
    lengths = np.array([len(c) for c in contours])
    pts = np.concatenate(contours).reshape(-1, 2).astype(np.float64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    nxt = np.arange(1, len(pts) + 1)
    nxt[np.cumsum(lengths) - 1] = starts                 # each outline closes on itself
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = x[nxt], y[nxt]
    cr = x * yn - xn * y
    xx, yy = x * x + x * xn + xn * xn, y * y + y * yn + yn * yn
    xy_ = x * yn + 2 * x * y + 2 * xn * yn + xn * y
    sums = np.add.reduceat(np.stack([np.ones_like(cr), x + xn, y + yn, xx, yy, xy_]) * cr, starts, axis=1)
    a2 = sums[0]                                         # twice the signed area
    with np.errstate(invalid="ignore", divide="ignore"):
        cx, cy = sums[1] / (3 * a2), sums[2] / (3 * a2)
        sxx = sums[3] / (6 * a2) - cx * cx
        syy = sums[4] / (6 * a2) - cy * cy
        sxy = sums[5] / (12 * a2) - cx * cy
        det = sxx * syy - sxy * sxy
        owner = np.repeat(np.arange(len(contours)), lengths)
        px, py = x - cx[owner], y - cy[owner]
        q = np.stack([syy, -2 * sxy, sxx]) / det       # (3, K)
        d = np.sqrt(np.abs(q[0][owner] * px * px + q[1][owner] * px * py + q[2][owner] * py * py))
        mean_d = np.add.reduceat(d, starts) / lengths
        dev = np.maximum.reduceat(np.abs(d - mean_d[owner]), starts) / mean_d
        r_eq = np.sqrt(np.abs(a2) / (2 * np.pi))
        ok = (det > 0) & (dev <= tol + 1.0 / np.maximum(r_eq, 1.0))
    return ok & np.isfinite(dev)


def _moment_ellipse_mask(mask: np.ndarray, grow_px: float) -> np.ndarray:
    """(K, H, W) bool: inside the ellipse with each blob's second moments, grown by
    ``grow_px`` along its axes."""
    k, hh, ww = mask.shape
    xs = np.arange(ww, dtype=np.float64)
    ys = np.arange(hh, dtype=np.float64)
    col, row = _marginals(mask)
    m00 = np.maximum(col.sum(axis=1), 1.0)
    cx, cy = col @ xs / m00, row @ ys / m00
    sxx = col @ (xs * xs) / m00 - cx * cx + 1 / 12
    syy = row @ (ys * ys) / m00 - cy * cy + 1 / 12
    sxy = (mask.astype(np.float32) @ xs.astype(np.float32)).astype(np.float64) @ ys / m00 - cx * cy
    # principal axes; semi-axes of the filled ellipse are 2 sqrt(eigenvalue)
    tr, det = sxx + syy, np.maximum(sxx * syy - sxy * sxy, 1e-12)
    disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0.0))
    l1, l2 = tr / 2 + disc, np.maximum(tr / 2 - disc, 1e-6)
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    a = 2 * np.sqrt(l1) + grow_px
    b = 2 * np.sqrt(l2) + grow_px
    dx = xs[None, None, :] - cx[:, None, None]
    dy = ys[None, :, None] - cy[:, None, None]
    c, s_ = np.cos(theta)[:, None, None], np.sin(theta)[:, None, None]
    u = dx * c + dy * s_
    v = -dx * s_ + dy * c
    return (u / a[:, None, None]) ** 2 + (v / b[:, None, None]) ** 2 <= 1.0


def _ring_plane(stack: np.ndarray, hgt: np.ndarray, wid: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
    """(K, H, W) float64 background plane a + b x + c y of each window, least squares on
    the window's outer ring of pixels (valid ones only)."""
    k, hh, ww = stack.shape
    edge = np.zeros((k, hh, ww), bool)
    rows_k = np.arange(k)
    edge[:, 0, :] = True
    edge[:, :, 0] = True
    edge[rows_k, hgt - 1, :] = True
    edge[rows_k, :, wid - 1] = True
    edge[:, :, :] &= (np.arange(hh)[None, :, None] < hgt[:, None, None]) & \
        (np.arange(ww)[None, None, :] < wid[:, None, None])
    if valid is not None:
        edge &= valid
    ys, xs = np.mgrid[:hh, :ww].astype(np.float64)
    basis = np.stack([np.ones_like(xs), xs, ys])                     # (3, H, W)
    e = edge.astype(np.float64)
    # sums of integer-valued products (0/1 ring weights, pixel indices): exact in any order, so
    # two operands (the basis products formed first) give the three-operand sum, 3x faster
    a = np.einsum("khw,ijhw->kij", e, np.einsum("ihw,jhw->ijhw", basis, basis))
    b = np.einsum("khw,ihw->ki", e * stack, basis)
    a += np.eye(3) * 1e-9
    coef = np.linalg.solve(a, b[..., None])[..., 0]                  # (K, 3)
    return np.einsum("ki,ihw->khw", coef, basis)


def _cut(gray: np.ndarray, t, bright: bool) -> np.ndarray:
    """uint8 0/255 image of the pixels past threshold ``t`` (a gray level or an (H, W) map)."""
    if np.ndim(t) == 0:
        # integer images: value >= t  <=>  value > ceil(t) - 1;  value <= t  <=>  not value > floor(t)
        if bright:
            binary = cv2.threshold(gray, math.ceil(t) - 1, 255, cv2.THRESH_BINARY)[1]
        else:
            binary = cv2.threshold(gray, math.floor(t), 255, cv2.THRESH_BINARY_INV)[1]
        return binary if binary.dtype == np.uint8 else (binary > 0).view(np.uint8) * np.uint8(255)
    return ((gray >= t) if bright else (gray <= t)).view(np.uint8) * np.uint8(255)


def _outer_contours(binary: np.ndarray, holes: bool = True):
    """Outer boundaries of every component, also those inside another component's hole (dark
    circles on a white card lying on a dark floor: the card is a hole of the floor's blob,
    which RETR_EXTERNAL would drop with everything in it), and for each the area of its
    holes (px^2; a donut's hole; zeros when ``holes`` is False: not needed)."""
    contours, hier = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return [], np.zeros(0)
    hier = hier[0]
    outer = np.nonzero(hier[:, 3] < 0)[0]
    hole_area = np.zeros(len(contours))
    if holes and _SEARCH_KERNELS:
        from . import _search_kernels

        inner = np.nonzero(hier[:, 3] >= 0)[0]
        if len(inner):
            cs = [contours[n] for n in inner.tolist()]
            lengths = np.fromiter(map(len, cs), np.int64, len(cs))
            _, areas, _ = _search_kernels.contour_stats(np.concatenate(cs).reshape(-1, 2), np.cumsum(lengths) - lengths,
                                                        lengths)
            np.add.at(hole_area, hier[inner, 3], areas)       # in contour order, as the loop below
    elif holes:
        for n in np.nonzero(hier[:, 3] >= 0)[0]:
            hole_area[hier[n, 3]] += cv2.contourArea(contours[n])
    return [contours[n] for n in outer], hole_area[outer]


def _levels_batch(hists: np.ndarray, width: float, polarity: str):
    """:func:`_levels_from_histogram` on each row of ``hists`` (T, B) at once: (background,
    foreground, threshold) arrays, NaN where a row has fewer than two levels."""
    hists = np.asarray(hists, np.float64)
    if _SEARCH_KERNELS:
        from . import _search_kernels

        return _search_kernels.tile_levels_batch(np.ascontiguousarray(hists), float(width), polarity == "bright")
    t, nb = hists.shape
    total = hists.sum(axis=1, keepdims=True)
    two = np.count_nonzero(hists, axis=1) >= 2
    p = hists / np.maximum(total, 1e-300)
    w0 = np.cumsum(p, axis=1)[:, :-1]
    mu = np.cumsum(p * np.arange(nb), axis=1)
    denom = w0 * (1.0 - w0)
    between = np.zeros_like(w0)
    np.divide((mu[:, -1:] * w0 - mu[:, :-1]) ** 2, denom, out=between, where=denom > 0)
    split = np.argmax(between, axis=1)                       # class 0: bins <= split
    idx = np.arange(nb)[None, :]
    low_h = np.where(idx <= split[:, None], hists, -1.0)
    high_h = np.where(idx > split[:, None], hists, -1.0)
    low = np.argmax(low_h, axis=1).astype(np.float64)
    high = np.argmax(high_h, axis=1).astype(np.float64)
    if width != 1:
        low, high = (low + 0.5) * width - 0.5, (high + 0.5) * width - 0.5
    bg, fg = (low, high) if polarity == "bright" else (high, low)
    thr = 0.5 * (low + high)
    bad = ~two
    for a in (bg, fg, thr):
        a[bad] = np.nan
    return bg, fg, thr


def _tile_levels(gray: np.ndarray, polarity: str):
    """Per tile of about 1/8 of the image: (tile edges ys, xs, background, foreground,
    threshold as (ny, nx) arrays, NaN for tiles with one level); None for images under 4 tiles."""
    h, w = gray.shape
    tile = int(max(32, round(min(h, w) / 8)))
    ny, nx = max(1, round(h / tile)), max(1, round(w / tile))
    if ny * nx < 4:
        return None
    ys = np.linspace(0, h, ny + 1).astype(int)
    xs = np.linspace(0, w, nx + 1).astype(int)
    bins = [256] if gray.dtype == np.uint8 else [4096]
    rng = [0, 256] if gray.dtype == np.uint8 else [0, 65536]
    width = 1.0 if gray.dtype == np.uint8 else 16.0
    if gray.dtype == np.uint8 and ny * nx <= 256:
        # every tile's histogram in one call: a 2-D histogram of (tile index, gray level)
        hists = cv2.calcHist([_tile_index(h, w, ny, nx), gray], [0, 1], None, [ny * nx, 256],
                             [0, ny * nx, 0, 256])
    else:
        hists = np.empty((ny * nx, bins[0]), np.float32)
        for i in range(ny):
            for j in range(nx):
                sub = gray[ys[i]:ys[i + 1], xs[j]:xs[j + 1]]
                hists[i * nx + j] = cv2.calcHist([sub], [0], None, bins, rng).ravel()
    bg, fg, thr = _levels_batch(hists, width, polarity)
    return ys, xs, bg.reshape(ny, nx), fg.reshape(ny, nx), thr.reshape(ny, nx)


@functools.lru_cache(maxsize=8)
def _tile_index(h: int, w: int, ny: int, nx: int) -> np.ndarray:
    """(H, W) uint8: the tile (row-major, of ny x nx as :func:`_tile_levels` cuts them) of
    each pixel; the same for every image of that size, so kept (read-only)."""
    ys = np.linspace(0, h, ny + 1).astype(int)
    xs = np.linspace(0, w, nx + 1).astype(int)
    ri = np.repeat(np.arange(ny, dtype=np.uint8), np.diff(ys))
    ci = np.repeat(np.arange(nx, dtype=np.uint8), np.diff(xs))
    index = ri[:, None] * np.uint8(nx) + ci[None, :]
    index.setflags(write=False)
    return index


def _tile_threshold(gray: np.ndarray, polarity: str, levels: GrayLevels, min_contrast: float, tiles=None):
    """Threshold map: the midway rule (section 3.2.1) on each tile of about 1/8 of the image
    (the modes either side of Otsu's split of the tile's histogram), bilinear between tile
    centres; tiles without two levels (plate only, or a uniform floor) take their nearest
    tile's. A plain gray level when no tile, or every tile alike, says otherwise."""
    h, w = gray.shape
    tiles = _tile_levels(gray, polarity) if tiles is None else tiles
    if tiles is None:
        return levels.threshold
    _, _, bg, fg, tmap = tiles
    tmap = np.where(np.abs(fg - bg) >= min_contrast, tmap, np.nan)
    good = np.isfinite(tmap)
    if not good.any():
        return levels.threshold
    if not good.all():
        # each tile without two levels takes its nearest tile's threshold
        gi, gj = np.nonzero(good)
        bi, bj = np.nonzero(~good)
        near = np.argmin((bi[:, None] - gi[None]) ** 2 + (bj[:, None] - gj[None]) ** 2, axis=1)
        tmap[bi, bj] = tmap[gi[near], gj[near]]
    if np.all(tmap == tmap.flat[0]):
        return float(tmap.flat[0])
    return cv2.resize(tmap.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)


def _image_levels_fit(tiles, levels: GrayLevels, min_contrast: float) -> bool:
    """True when every tile with two levels has its background and circle levels within
    10 % of the contrast of the image's own (the rule by which :func:`_recut` keeps the
    image's levels for a blob): then the image's threshold is every blob's, and the tile
    map and the per-blob re-cut are skipped (the fast path: same result, a fraction of
    the time)."""
    if tiles is None:
        return True
    _, _, bg, fg, _ = tiles
    two = np.isfinite(bg) & (np.abs(fg - bg) >= min_contrast)
    same = 0.1 * abs(levels.foreground - levels.background)
    return bool(np.all(np.abs(bg[two] - levels.background) <= same)
                and np.all(np.abs(fg[two] - levels.foreground) <= same))


def _candidates(contours, w_img: int, h_img: int, opts: ExtractOptions, rejected: dict | None):
    """Indices of the contours passing the area, border and circularity filters, the
    bounding boxes (x0, y0, w, h) of all contours, and whether each kept one is plainly round."""
    stats = None
    if _SEARCH_KERNELS and len(contours):
        # boxes, areas and perimeters of all outlines in one compiled pass: OpenCV's own numbers
        # (module _search_kernels)
        from . import _search_kernels

        lengths = np.fromiter(map(len, contours), np.int64, len(contours))
        starts = np.cumsum(lengths) - lengths
        rects, c_area, c_perim = _search_kernels.contour_stats(np.concatenate(contours).reshape(-1, 2), starts,
                                                               lengths)
        stats = (c_area.tolist(), c_perim.tolist())
    else:
        rects = np.array(list(map(cv2.boundingRect, contours)), dtype=np.int64).reshape(-1, 4)
    box = rects[:, 2] * rects[:, 3]
    size_ok = (box >= opts.min_area_px) & (box * 0.5 <= opts.max_area_px)
    border = ((rects[:, 0] == 0) | (rects[:, 1] == 0) | (rects[:, 0] + rects[:, 2] >= w_img)
              | (rects[:, 1] + rects[:, 3] >= h_img)) if opts.reject_border else np.zeros(len(rects), bool)
    counts = {"area": int((~size_ok).sum()), "border": int((size_ok & border).sum()), "shape": 0}
    keep, roundish = [], []
    for n in np.nonzero(size_ok & ~border)[0].tolist():
        if stats is None:
            c = contours[n]
            perim, c_area_n = cv2.arcLength(c, True), cv2.contourArea(c)
        else:
            perim, c_area_n = stats[1][n], stats[0][n]
        # pixel-count area of a blob is about its contour polygon's area + perimeter / 2
        a_pix = c_area_n + 0.5 * perim + 1.0
        if a_pix < opts.min_area_px or a_pix > opts.max_area_px:
            counts["area"] += 1
        else:
            circ = 4.0 * math.pi * a_pix / (perim + math.pi) ** 2
            if circ < opts.min_circularity:
                counts["shape"] += 1
            else:
                keep.append(n)
                roundish.append(circ >= _ROUND)
    if rejected is not None:
        for key, v in counts.items():
            rejected[key] += v
    return keep, rects, roundish


def _recut(gray: np.ndarray, binary: np.ndarray, contours, keep, rects, bright: bool, tmap,
           levels: GrayLevels):
    """Each candidate re-cut at its own midway level (section 3.2.1, per circle).

    The circle level is the median of the candidate's pixels one pixel in from its edge,
    the background the median of the pixels 2-6 px outside it (other blobs excluded): so a
    dark floor, vignetting or uneven light elsewhere in the image do not move the threshold.
    Where both levels are within 10 % of the contrast of the image's own levels, the
    image's are used (its histogram modes pool far more pixels: less noise, and the result
    of a plain image is exactly the whole-image rule's). Returns the re-cut binary image,
    the per-pixel threshold used (the candidates' levels painted over ``tmap`` around each),
    and per-pixel background and circle levels (NaN where the image's levels hold), the
    three maps as :class:`_LevelView` (read at a few pixels by :func:`_measure`: no
    image-sized float arrays are made).

    All candidates at once: each one's window (its box + 6 px) is laid into one mosaic, one
    above the other with blank rows between (more than the largest structuring element
    reaches, so each window's morphology is its own: ``cv2.erode``/``cv2.dilate`` once on the
    mosaic), the medians come from one sort of (window, gray level) keys, and the windows are
    painted back in candidate order (where two windows' regions overlap, the later one's
    pixels win, as painting one by one gives)."""
    h, w = gray.shape
    out = binary.copy()
    if not len(keep):
        return (out,) + _LevelView.views(tmap)
    same = 0.1 * abs(levels.foreground - levels.background)
    pad, gap = 6, 4                                  # gap > 3, the reach of the 7 x 7 element
    kn = np.asarray(keep)
    r = rects[kn]
    x0, y0 = np.maximum(r[:, 0] - pad, 0), np.maximum(r[:, 1] - pad, 0)
    x1, y1 = np.minimum(r[:, 0] + r[:, 2] + pad, w), np.minimum(r[:, 1] + r[:, 3] + pad, h)
    hh, ww = y1 - y0, x1 - x0
    k = len(kn)
    oy = gap + np.concatenate([[0], np.cumsum(hh + gap)[:-1]])   # each window's first mosaic row
    mh, mw = int(oy[-1] + hh[-1] + gap), int(ww.max() + 2 * gap)
    if _SEARCH_KERNELS:
        return _recut_compiled(gray, binary, contours, kn, out, tmap, levels, bright, same, x0, y0, hh, ww, oy,
                               gap, mh, mw)
    rows = np.arange(int(hh.sum())) - np.repeat(np.cumsum(hh) - hh - oy, hh)   # every window row
    row_win = np.full(mh, -1, np.int64)              # the window of each mosaic row (-1: blank)
    row_win[rows] = np.repeat(np.arange(k), hh)
    cols = np.arange(mw)
    inside = (row_win >= 0)[:, None] & (cols >= gap) & (cols < gap + ww[row_win][:, None])
    m_gray = np.zeros((mh, mw), gray.dtype)
    m_bin = np.zeros((mh, mw), np.uint8)
    shift = np.stack([gap - x0, oy - y0], axis=1).astype(np.int32).reshape(k, 1, 2)
    shifted = []
    # plain ints in the loop (numpy scalars make each slice several times dearer)
    for n, (c, a, b, d, ya, yb, xa, xb) in enumerate(zip(kn.tolist(), oy.tolist(), (oy + hh).tolist(),
                                                            (gap + ww).tolist(), y0.tolist(), y1.tolist(),
                                                            x0.tolist(), x1.tolist())):
        m_gray[a:b, gap:d] = gray[ya:yb, xa:xb]
        m_bin[a:b, gap:d] = binary[ya:yb, xa:xb]
        shifted.append(contours[c] + shift[n])
    own = np.zeros((mh, mw), np.uint8)
    # one row of the mosaic crosses one window only, so one fill of all outlines is each one's own fill
    cv2.drawContours(own, shifted, -1, 1, thickness=-1)
    mine = own > 0
    k3, k5, k7 = (np.ones((n, n), np.uint8) for n in (3, 5, 7))
    # erosion as within a window alone: outside the window counts as set (OpenCV's border for erode)
    inner = (cv2.erode(own | ~inside.view(np.uint8) & 1, k3) > 0) & mine
    clear = (cv2.dilate(((m_bin > 0) & ~mine).view(np.uint8), k3) == 0) & inside   # no other blob near
    ring = (cv2.dilate(own, k5) == 0) & clear
    region = (cv2.dilate(own, k7) > 0) & clear

    bounds = np.append(oy, mh) * mw                 # each window's first mosaic pixel (flat), and the end

    def pixels(mask):
        """Flat mosaic indices under ``mask`` (window order) and their count per window
        (1-D indexing: far faster than 2-D boolean indexing on these narrow rows)."""
        idx = np.flatnonzero(mask)
        return idx, np.diff(np.searchsorted(idx, bounds))

    gray_f = m_gray.ravel()
    inner_idx, inner_n = pixels(inner)
    few = (inner_n < 3)[row_win][:, None]                     # blank rows: ``mine`` is empty there
    fg_idx, fg_n = pixels(inner | (mine & few))
    ring_idx, ring_n = pixels(ring)
    bg = _window_medians(gray_f[ring_idx], ring_n)
    fg = _window_medians(gray_f[fg_idx], fg_n)
    use = ring_n >= 8
    local = use & ((np.abs(bg - levels.background) > same) | (np.abs(fg - levels.foreground) > same))
    t = np.where(local, 0.5 * (bg + fg), levels.threshold)
    idx, count = pixels(region & use[row_win][:, None])       # in window order (stacked in order)
    n_of = np.repeat(np.arange(k), count)
    # image index of each mosaic row's column 0, less the row's own start
    row_at = (y0[row_win] - oy[row_win] + np.arange(mh)) * w + x0[row_win] - gap - np.arange(mh) * mw
    flat = idx + row_at[idx // mw]
    g = gray_f[idx]
    t_px = t[n_of]
    cut = (g >= t_px) if bright else (g <= t_px)
    last = _last_writer(flat, h * w)                 # (H*W,) index into flat of each pixel's last write
    fin = last[flat] == np.arange(len(flat))
    out.ravel()[flat[fin]] = np.where(cut[fin], 255, 0)
    win_t = _PixelWindow(w, last, n_of)
    win_local = None
    if local.any():
        sel = np.nonzero(local[n_of])[0]
        win_local = _PixelWindow(w, _last_writer(flat[sel], h * w), n_of[sel])
    return (out,) + _LevelView.views(tmap, (win_t, t), (win_local, bg), (win_local, fg))


def _recut_compiled(gray, binary, contours, kn, out, tmap, levels: GrayLevels, bright: bool, same: float, x0, y0, hh,
                    ww, oy, gap: int, mh: int, mw: int):
    """:func:`_recut` after the windows' placement, with the mosaic, the medians and the
    painting compiled (module _search_kernels) around the same OpenCV morphology: the same
    result (``test/core/test_search_vectorised.py``)."""
    from . import _search_kernels

    h, w = gray.shape
    i64 = [np.asarray(v, np.int64) for v in (y0, x0, hh, ww, oy)]
    m_gray, m_bin, outside = _search_kernels.recut_mosaic(gray, binary, *i64, gap, mh, mw)
    shift = np.stack([gap - x0, oy - y0], axis=1).astype(np.int32).reshape(-1, 1, 2)
    own = np.zeros((mh, mw), np.uint8)
    # one row of the mosaic crosses one window only, so one fill of all outlines is each one's own fill
    cv2.drawContours(own, [contours[c] + s for c, s in zip(kn.tolist(), shift)], -1, 1, thickness=-1)
    k3, k5, k7 = (np.ones((n, n), np.uint8) for n in (3, 5, 7))
    # erosion as within a window alone: outside the window counts as set (OpenCV's border for erode)
    eroded = cv2.erode(own | outside, k3)
    others = cv2.dilate(((m_bin > 0) & (own == 0)).view(np.uint8), k3)
    levels_n = 256 if gray.dtype == np.uint8 else 0
    bg, fg, ring_n = _search_kernels.recut_levels(m_gray, own, eroded, others, cv2.dilate(own, k5), outside,
                                                  i64[4], i64[2], levels_n)
    use = ring_n >= 8
    local = use & ((np.abs(bg - levels.background) > same) | (np.abs(fg - levels.foreground) > same))
    t = np.where(local, 0.5 * (bg + fg), levels.threshold)
    last_t, last_local, gen = _search_kernels.stamped_maps(h * w)
    flat, n_of = _search_kernels.recut_paint(m_gray, cv2.dilate(own, k7), others, outside, use, t.astype(np.float64),
                                             i64[4], i64[2], i64[1], i64[0], gap, w, bright, out.ravel(), last_t, gen)
    win_t = _PixelWindow(w, _search_kernels.StampedLast(last_t, gen), n_of, 1)
    win_local = None
    if local.any():
        sel = np.nonzero(local[n_of])[0]
        _search_kernels.last_writer(flat[sel], last_local, gen)
        win_local = _PixelWindow(w, _search_kernels.StampedLast(last_local, gen), n_of[sel], 1)
    return (out,) + _LevelView.views(tmap, (win_t, t), (win_local, bg), (win_local, fg))


def _window_medians(values: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(K,) float64: ``np.median`` of each window's ``values`` (grouped by window in order,
    ``counts`` per window; NaN where a window has none): from one histogram per window
    (8-bit images) or one sort of (window, value) keys."""
    k = len(counts)
    med = np.full(k, np.nan)
    has = np.nonzero(counts > 0)[0]
    lo_rank, hi_rank = (counts[has] - 1) // 2, counts[has] // 2
    owner = np.repeat(np.arange(k), counts)
    if values.dtype == np.uint8:
        hist = np.bincount(owner * 256 + values, minlength=k * 256).reshape(k, 256)
        cum = np.cumsum(hist, axis=1)[has]
        # the value of rank r: the first level whose cumulative count exceeds r
        lo = np.count_nonzero(cum <= lo_rank[:, None], axis=1)
        hi = np.count_nonzero(cum <= hi_rank[:, None], axis=1)
    else:
        key = np.sort(owner * 65536 + values)
        start = (np.cumsum(counts) - counts)[has]
        lo = key[start + lo_rank] - has * 65536
        hi = key[start + hi_rank] - has * 65536
    med[has] = (lo.astype(np.float64) + hi.astype(np.float64)) / 2.0
    return med


def _last_writer(flat: np.ndarray, size: int) -> np.ndarray:
    """(size,) for each pixel the index into ``flat`` (pixel indices in painting order) of its
    last write, -1 where none: painting in order leaves what this write put."""
    last = np.full(size, -1, np.int32)
    np.maximum.at(last, flat, np.arange(len(flat), dtype=np.int32))
    return last


class _PixelWindow:
    """Which window painted each pixel last (-1: none), from :func:`_last_writer`'s result
    and the window of each write."""

    def __init__(self, width: int, last: np.ndarray, window_of_write: np.ndarray, base: int = 0):
        # ``base``: the value of ``last`` for the first write (1 from the compiled kernels)
        self.width, self.last, self.window_of_write, self.base = width, last, window_of_write, base

    def __call__(self, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
        i = self.last[ys * self.width + xs] - self.base
        if not len(self.window_of_write):                  # nothing was painted
            return np.full(len(ys), -1, np.int64)
        return np.where(i >= 0, self.window_of_write[np.maximum(i, 0)], -1)


class _LevelView:
    """The per-pixel threshold, background or circle level after :func:`_recut`, indexed like
    an (H, W) float64 array by ``[ys, xs]`` (integer arrays): the level of the window that
    painted the pixel last (for background and circle level: the last window cut at its own
    levels), else ``base`` (the threshold map ``tmap``; NaN for the levels)."""

    def __init__(self, base, painted):
        self.base, self.painted = base, painted

    @staticmethod
    def views(tmap, *painted):
        """The (threshold, background, circle level) views; ``painted`` holds (windows,
        per-window values) for each, or is empty (nothing re-cut)."""
        painted = painted or ((None, None),) * 3
        return tuple(_LevelView(base, p) for base, p in zip((tmap, np.nan, np.nan), painted))

    def __getitem__(self, yx):
        ys, xs = (np.asarray(v, np.int64).reshape(-1) for v in yx)
        base = (self.base[ys, xs].astype(np.float64) if np.ndim(self.base)
                else np.full(len(ys), float(self.base)))
        windows, values = self.painted
        if windows is None:
            return base
        n = windows(ys, xs)
        return np.where(n >= 0, values[np.maximum(n, 0)], base)


def _too_busy(binary: np.ndarray, opts: ExtractOptions) -> str:
    """The reason an image is refused before its contours are traced ("" when it is not)."""
    if opts.max_transitions:
        crossings = int(np.count_nonzero(binary[:, 1:] != binary[:, :-1]))
        if crossings > opts.max_transitions:
            return (f"image too busy: {crossings} threshold crossings along the rows, more than "
                    f"max_transitions {opts.max_transitions} (noise or texture, not a target)")
    return ""


def _too_many_blobs(contours, opts: ExtractOptions) -> str:
    if opts.max_blobs and len(contours) > opts.max_blobs:
        return f"image too busy: {len(contours)} blobs above threshold, more than max_blobs {opts.max_blobs}"
    return ""


def _extract_one(gray: np.ndarray, opts: ExtractOptions, polarity: str, levels: GrayLevels) -> Features:
    h_img, w_img = gray.shape
    scale = 1.0 if gray.dtype == np.uint8 else 257.0
    if abs(levels.foreground - levels.background) < opts.min_contrast * scale:
        return Features.empty(opts.estimator, polarity,
                              f"no contrast: background {levels.background:g}, circles "
                              f"{levels.foreground:g} (need {opts.min_contrast * scale:g})", levels)
    bright = polarity == "bright"
    local = opts.threshold == "auto"
    rejected = {"area": 0, "border": 0, "shape": 0}
    if local:
        tiles = _tile_levels(gray, polarity)
        if _image_levels_fit(tiles, levels, opts.min_contrast * scale):
            local = False                     # fast path: the image's levels are every blob's
            binary = _cut(gray, levels.threshold, bright)
        else:
            tmap = _tile_threshold(gray, polarity, levels, opts.min_contrast * scale, tiles)
            binary = _cut(gray, tmap, bright)
    else:
        binary = _cut(gray, float(opts.threshold), bright)
    busy = _too_busy(binary, opts)
    if local and not busy:
        contours, _ = _outer_contours(binary, holes=False)
        busy = _too_many_blobs(contours, opts)
        if contours and not busy:
            keep0, rects0, _ = _candidates(contours, w_img, h_img, opts, None)
            binary, tpix, bgpix, fgpix = _recut(gray, binary, contours, keep0, rects0, bright, tmap, levels)
    if not busy:
        contours, hole_area = _outer_contours(binary)
        busy = _too_many_blobs(contours, opts)
    if busy:
        return Features.empty(opts.estimator, polarity, busy, levels, rejected)
    if not contours:
        return Features.empty(opts.estimator, polarity, "no blobs above threshold", levels, rejected)
    keep, rects, roundish = _candidates(contours, w_img, h_img, opts, rejected)
    if not keep:
        return Features.empty(opts.estimator, polarity, "no blob passed the area/shape/border filters",
                              levels, rejected)
    return _measure(gray, binary, contours, hole_area, keep, rects, roundish, opts, polarity, levels,
                    (tpix, bgpix, fgpix) if local else None, rejected)


def _measure(gray: np.ndarray, binary, contours, hole_area, keep, rects, roundish, opts: ExtractOptions,
             polarity: str, levels: GrayLevels, local_maps, rejected: dict) -> Features:
    """The candidates' windows, masks, levels and the estimator: the part of :func:`extract`
    after the contours, shared with :mod:`vps_centroid.track` (which finds the same contours
    in windows only). ``binary`` is the thresholded image, or a callable
    ``(y0, y1, x0, x1) -> window of it``; ``local_maps`` (threshold, background, circle
    level per pixel) when blobs were cut at their own levels, else None."""
    h_img, w_img = gray.shape
    scale = 1.0 if gray.dtype == np.uint8 else 257.0
    bright = polarity == "bright"
    local = local_maps is not None
    if local:
        tpix, bgpix, fgpix = local_maps
    keep = np.array(keep)
    rk = rects[keep]
    k = len(keep)
    # each blob's threshold and levels: its own (section 3.2.1 per circle) or the image's
    if local:
        first = np.array([contours[n][0, 0] for n in keep]).reshape(-1, 2)
        t_k = tpix[first[:, 1], first[:, 0]]
        fg_k = fgpix[first[:, 1], first[:, 0]]
        bg_k = bgpix[first[:, 1], first[:, 0]]
        known = np.isfinite(fg_k) & np.isfinite(bg_k)
        fg_k = np.where(known, fg_k, levels.foreground)
        bg_k = np.where(known, bg_k, levels.background)
    else:
        t_k = np.full(k, float(opts.threshold) if opts.threshold != "auto" else levels.threshold)
        fg_k, bg_k, known = np.full(k, levels.foreground), np.full(k, levels.background), np.zeros(k, bool)
    hollow = np.zeros(k, bool)
    if np.any(hole_area[keep] > 2.0):                  # (no hole of over 2 px^2: none is hollow)
        hollow = hole_area[keep] > np.maximum(2.0, 0.05 * np.array([cv2.contourArea(contours[n]) for n in keep]))
    m = 0 if opts.estimator == "binary" else int(opts.margin_px)
    fill = min(max(int(round(levels.background)), 0), 255 if gray.dtype == np.uint8 else 65535)
    use_plane = opts.background == "plane" or (opts.background == "auto" and not bright)
    measured = None
    if (not local and k and gray.flags.c_contiguous and gray.dtype in (np.uint8, np.uint16)
            and (opts.estimator == "binary" or (opts.estimator == "weighted" and not use_plane))):
        # one level, the ring's mean as background: the compiled kernel, the same arithmetic as
        # the numpy path below (module _kernels); it declines when another blob reaches into a window
        from . import _kernels  # (numba's import, about 1 s, only where extraction runs)

        fit, corner, xy, area, mean_int, peak = _kernels.measure_level(
            gray, np.ascontiguousarray(rects, np.int64), keep.astype(np.int64), m, opts.estimator == "weighted",
            float(t_k[0]), bright, float(levels.foreground), fill)
        if fit:
            measured = (xy + corner, area, mean_int, peak)
    if measured is None:
        measured = _measure_stack(gray, binary, contours, keep, rects, rk, t_k, fg_k, bg_k, m, fill, use_plane,
                                  opts, polarity, local)
    xy, area, mean_int, peak = measured
    ok = np.isfinite(xy).all(axis=1)
    # the ellipse test only for blobs whose outline is not plainly round already
    check = np.nonzero(~np.array(roundish))[0]
    if check.size:
        ok[check] &= _ellipse_like([contours[keep[j]] for j in check], opts.max_ellipse_deviation)
    rejected["shape"] += int((~ok).sum())
    # a blob on the image's levels: its most extreme gray level must go well past the
    # threshold (not a shallow dip)
    shallow = ~known & (np.abs(peak - t_k) < opts.min_peak_fraction * abs(levels.foreground - t_k))
    if known.any():
        # a blob on its own levels: its contrast at least min_peak_fraction of the typical
        # circle's (the median over the blobs that passed so far), and at least min_contrast
        contrast = np.where(known, np.abs(fg_k - bg_k), abs(levels.foreground - levels.background))
        ref = float(np.median(contrast[ok])) if ok.any() else abs(levels.foreground - levels.background)
        shallow |= known & ((contrast < opts.min_peak_fraction * ref) | (contrast < opts.min_contrast * scale))
    rejected["shape"] += int((shallow & ok).sum())
    ok &= ~shallow
    if not ok.any():
        return Features.empty(opts.estimator, polarity, "no blob passed the shape filters", levels, rejected)
    order = np.lexsort((xy[:, 0], xy[:, 1]))             # by y, then x (ids come from identification)
    o = order[ok[order]]
    return Features(xy[o], area[o], rk[o], mean_int[o], opts.estimator, polarity, levels, None, rejected,
                    hollow[o], known[o])


def _measure_stack(gray, binary, contours, keep, rects, rk, t_k, fg_k, bg_k, m: int, fill: int, use_plane: bool,
                   opts: ExtractOptions, polarity: str, local: bool):
    """``_measure``'s windows and estimator in numpy, on the stack of the windows: (xy image px,
    area, mean gray level over the blob, most extreme gray level) per kept blob. Every case
    (blobs on their own levels, other blobs in a window, the ``plane`` background, the
    ``ellipse`` estimator); the kernel ``_kernels.measure_level`` does the common one."""
    h_img, w_img = gray.shape
    bright = polarity == "bright"
    k = len(keep)
    t = t_k[:, None, None]
    mk = np.full(k, m)
    if m > 2 and len(rects) > 1 and _SEARCH_KERNELS:
        from . import _search_kernels  # the rule below, compiled

        mk = np.where(_search_kernels.box_gaps(np.ascontiguousarray(rects, np.int64), keep.astype(np.int64))
                      < 2 * m, 2, m)
    elif m > 2 and len(rects) > 1:
        # close neighbours (steep tilts, small circles): shrink the margin to 2 px where the
        # gap to the nearest other blob's box is under twice the margin (2 px still keeps the
        # ring clear of the blob's own partly covered edge pixels)
        gx = np.maximum(rects[None, :, 0] - (rk[:, 0] + rk[:, 2])[:, None],
                        rk[:, 0, None] - (rects[None, :, 0] + rects[None, :, 2]))
        gy = np.maximum(rects[None, :, 1] - (rk[:, 1] + rk[:, 3])[:, None],
                        rk[:, 1, None] - (rects[None, :, 1] + rects[None, :, 3]))
        gap = np.maximum(gx, gy).astype(np.float64)
        gap[np.arange(k), keep] = np.inf
        mk = np.where(gap.min(axis=1) < 2 * m, 2, m)
    x0 = np.maximum(rk[:, 0] - mk, 0)
    y0 = np.maximum(rk[:, 1] - mk, 0)
    x1 = np.minimum(rk[:, 0] + rk[:, 2] + mk, w_img)
    y1 = np.minimum(rk[:, 1] + rk[:, 3] + mk, h_img)
    hgt, wid = y1 - y0, x1 - x0
    hh, ww = int(hgt.max()), int(wid.max())
    if gray.flags.c_contiguous and (x0 + ww <= w_img).all() and (y0 + hh <= h_img).all():
        # one gather of (hh, ww) from each window's corner: the pixels beyond a window's own
        # (hgt, wid) are outside ``valid`` below, as the fill level would be
        stack = _windows(gray, y0, x0, hh, ww)
    else:
        stack = np.full((k, hh, ww), fill, dtype=gray.dtype)
        for n in range(k):
            stack[n, : hgt[n], : wid[n]] = gray[y0[n]:y1[n], x0[n]:x1[n]]
    # other contours whose bounding box reaches into a window are masked out of it
    if _SEARCH_KERNELS:
        from . import _search_kernels

        hits = _search_kernels.box_hits(np.ascontiguousarray(rects, np.int64), keep.astype(np.int64),
                                        *(np.asarray(v, np.int64) for v in (x0, y0, x1, y1)))
    else:
        hits = ((rects[None, :, 0] < x1[:, None]) & (rects[None, :, 0] + rects[None, :, 2] > x0[:, None])
                & (rects[None, :, 1] < y1[:, None]) & (rects[None, :, 1] + rects[None, :, 3] > y0[:, None]))
        hits[np.arange(k), keep] = False
    uniform = bool((hgt == hh).all() and (wid == ww).all())
    valid = None
    if not uniform or hits.any():
        ii = np.arange(hh)[None, :, None]
        jj = np.arange(ww)[None, None, :]
        valid = (ii < hgt[:, None, None]) & (jj < wid[:, None, None])
    hit = np.nonzero(hits.any(axis=1))[0]
    if len(hit):
        valid[hit] &= ~_other_blobs(binary, [contours[keep[n]] for n in hit], x0[hit], y0[hit], x1[hit],
                                    y1[hit], hh, ww)
    if _SEARCH_KERNELS and use_plane and opts.estimator == "weighted" and stack.dtype in (np.uint8, np.uint16) and k:
        # the compiled kernel: the numpy arithmetic below, in one pass per window (module _search_kernels)
        from . import _search_kernels

        vmask = valid if valid is not None else np.ones(stack.shape, bool)
        return _search_kernels.measure_plane(
            stack, vmask, hgt.astype(np.int64), wid.astype(np.int64), x0.astype(np.float64),
            y0.astype(np.float64), np.asarray(t_k, np.float64), np.asarray(bg_k, np.float64),
            np.asarray(fg_k, np.float64), bright, float(m), fill)
    # pixels past the threshold in a window belong to its blob: other blobs' pixels are
    # outside ``valid`` (so no separate bounding-box mask is needed)
    if stack.dtype.kind == "u" and not local and k and np.all(t_k == t_k[0]):
        # one threshold, integer pixels: v >= t <=> v >= ceil(t), v <= t <=> v <= floor(t) (no float copy)
        tv = math.ceil(t_k[0]) if bright else math.floor(t_k[0])
        top = int(np.iinfo(stack.dtype).max)
        if 0 <= tv <= top:
            inblob = (stack >= stack.dtype.type(tv)) if bright else (stack <= stack.dtype.type(tv))
        else:
            inblob = np.full(stack.shape, (tv < 0) if bright else (tv >= 0), bool)
    else:
        inblob = (stack >= t) if bright else (stack <= t)
    if valid is not None:
        inblob &= valid
    if opts.estimator == "binary":
        bg = bg_k
    else:
        # local background: mean of each window's outer ring (valid pixels only)
        if valid is None:
            ring_sum = (stack[:, 0, :].sum(axis=1, dtype=np.float64) + stack[:, -1, :].sum(axis=1, dtype=np.float64)
                        + stack[:, 1:-1, 0].sum(axis=1, dtype=np.float64)
                        + stack[:, 1:-1, -1].sum(axis=1, dtype=np.float64))
            cnt = np.full(k, 2 * ww + 2 * (hh - 2))
        else:
            rows_k = np.arange(k)
            edge = np.zeros((k, hh, ww), bool)
            edge[:, 0, :] = True
            edge[:, :, 0] = True
            edge[rows_k, hgt - 1, :] = True
            edge[rows_k, :, wid - 1] = True
            edge &= valid
            cnt = edge.sum(axis=(1, 2))
            ring_sum = (stack * edge).sum(axis=(1, 2), dtype=np.float64)
        bg = np.where(cnt > 0, ring_sum / np.maximum(cnt, 1), bg_k)
    est_stack, est_bg, est_fg = stack, bg, fg_k
    est_valid = valid
    if use_plane and opts.estimator == "weighted":
        plane = _ring_plane(stack, hgt, wid, valid)
        est_stack = stack - plane
        if not bright:
            # dark circles on a lit plate: the plate's level is the local illumination, so
            # divide by it (flat-field) rather than only subtracting it
            est_stack = est_stack / np.maximum(plane, 1.0) * bg[:, None, None]
        est_bg, est_fg = 0.0, fg_k - bg
        # weigh only the blob grown by the margin (its moment ellipse), not the whole box:
        # what the plane does not model then has far less lever arm
        support = _moment_ellipse_mask(inblob, float(m))
        est_valid = support if valid is None else (support & valid)
    xy, area = estimate_windows(est_stack, estimator=opts.estimator, threshold=t, background=est_bg,
                                foreground=est_fg, polarity=polarity, valid_mask=est_valid)
    xy = xy + np.stack([x0, y0], axis=1)
    n_in = _marginals(inblob)[1].sum(axis=1)
    mean_int = _marginals(stack * inblob)[1].sum(axis=1) / np.maximum(n_in, 1)
    masked = stack if valid is None else np.where(valid, stack, fill)
    peak = masked.max(axis=(1, 2)) if bright else masked.min(axis=(1, 2))
    return xy, area, mean_int, peak


def _windows(gray: np.ndarray, y0: np.ndarray, x0: np.ndarray, hh: int, ww: int) -> np.ndarray:
    """(k, hh, ww) copy of the image's windows with top-left corners (y0, x0), which must lie
    inside the image: one fancy index into the view of all its (hh, ww) windows."""
    h, w = gray.shape
    view = np.lib.stride_tricks.as_strided(gray, (h - hh + 1, w - ww + 1, hh, ww), gray.strides * 2,
                                           writeable=False)
    return view[y0, x0]


def _window_of(binary, y0, y1, x0, x1) -> np.ndarray:
    return binary(y0, y1, x0, x1) if callable(binary) else binary[y0:y1, x0:x1]


def _other_blobs(binary, contours, x0, y0, x1, y1, hh: int, ww: int) -> np.ndarray:
    """(M, hh, ww) bool: in each window ``[y0:y1, x0:x1]`` of ``binary``, the pixels of other
    blobs than the window's own (outline ``contours[m]``, filled) and of their 1-px rim.

    The other blobs are the window's pixels past the threshold outside its own filled outline
    (their holes stay: a card lying in a dark blob's hole keeps its plate pixels). All windows
    at once: stacked one above the other with a blank row and column after each, so one
    ``cv2.drawContours`` fills every outline (a mosaic row crosses one window only) and one 3 x 3
    ``cv2.dilate`` grows every window's other blobs as on the window alone."""
    m = len(contours)
    ch, cw = hh + 1, ww + 1
    shift = np.stack([-x0, np.arange(m) * ch - y0], axis=1).astype(np.int32).reshape(m, 1, 2)
    if _SEARCH_KERNELS and isinstance(binary, np.ndarray):
        from . import _search_kernels

        bin_m = _search_kernels.stack_windows(binary, *(np.asarray(v, np.int64) for v in (y0, x0, y1 - y0, x1 - x0)),
                                              ch, cw)
        shifted = [c + s for c, s in zip(contours, shift)]
    else:
        bin_m = np.zeros((m * ch, cw), np.uint8)
        shifted = []
        for n, (ya, yb, xa, xb) in enumerate(zip(y0.tolist(), y1.tolist(), x0.tolist(), x1.tolist())):
            a = n * ch
            bin_m[a:a + yb - ya, : xb - xa] = _window_of(binary, ya, yb, xa, xb)
            shifted.append(contours[n] + shift[n])
    own = np.zeros((m * ch, cw), np.uint8)
    cv2.drawContours(own, shifted, -1, 1, thickness=-1)
    mine = own > 0
    other = cv2.dilate(((bin_m > 0) & ~mine).view(np.uint8), np.ones((3, 3), np.uint8))
    return ((other > 0) & ~mine).reshape(m, ch, cw)[:, :hh, :ww]


def extract(image, options: ExtractOptions | None = None, **overrides) -> Features:
    """Find the circles in an image and measure their centroids.

    Parameters
    ----------
    image : (H, W) uint8/uint16 or (H, W, 3) uint8 (BGR)
    options : ExtractOptions, optional
    **overrides
        Fields of :class:`ExtractOptions` to change (e.g. ``estimator="binary"``).

    Returns
    -------
    Features
        Possibly empty, then with ``reason`` saying why (uniform image, no contrast, no
        blob passing the filters).

    Raises
    ------
    InvalidImageError
        The image is not a 2-D uint8/uint16 (or BGR) array.

    Examples
    --------
    >>> from vps_centroid.sim import render_discs
    >>> img = render_discs((64, 64), [(30.25, 31.5)], 12.0)
    >>> f = extract(img)
    >>> [round(v, 3) for v in f.xy[0]]
    [30.25, 31.5]
    """
    opts = options or ExtractOptions()
    if overrides:
        opts = replace(opts, **overrides)
    if (_SEARCH_KERNELS and isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3
            and image.shape[2] == 3 and image.size):
        # BGR (as OpenCV reads files): to_gray's luma in one compiled pass (module _search_kernels)
        from . import _search_kernels

        gray = _search_kernels.gray_from_colour(image, *_BGR_WEIGHTS)
    else:
        gray = to_gray(image)
    polarities = ("bright", "dark") if opts.polarity == "auto" else (opts.polarity,)
    best = None
    hist, width = _histogram(gray)
    for pol in polarities:
        levels = _levels_from_histogram(hist, width, pol)
        if levels is None:
            v, (lo, hi) = int(gray.flat[0]), cv2.minMaxLoc(gray)[:2]
            if lo == hi:
                return Features.empty(opts.estimator, pol, f"image is uniform (every pixel {v})")
            step = 4 if gray.size > 160_000 else 2         # _histogram's sample
            return Features.empty(opts.estimator, pol, (
                f"no two gray levels: the levels' sample (every {step}th pixel of every {step}th row) reads "
                f"only {v}, but the image spans {lo:g}-{hi:g}: it varies only at a finer scale (a 1-px "
                f"pattern such as a checkerboard, or features under {step} px), which holds no circles"))
        res = _extract_one(gray, opts, pol, levels)
        if best is None or len(res) > len(best):
            best = res
    return best

