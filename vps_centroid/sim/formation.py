"""Image formation: area sampling of every circle's projection, region by region.

Each circle of the target is projected under the pose and through the lens; a pixel's
value is proportional to the area of it covered by the projection (section 3.1). Only a
rectangular *region* around each feature is computed; the plate elsewhere is flat.

Per feature the coverage is held as a *summed-area table* (SAT) ``S(x, y)``: the covered
area of ``(-inf, x] x (-inf, y]`` in px^2. A pixel whose sampling box is moved by
``(dx, dy)`` (a per-scan-line shift for line jitter plus a whole-frame shift for sync
wobble, drift, dropout, vibration) then costs four look-ups::

    cov = S(x1 - dx, y1 - dy) - S(x0 - dx, y1 - dy) - S(x1 - dx, y0 - dy) + S(x0 - dx, y0 - dy)

so effects that move the image act *during* image formation, exactly, at no extra
rendering cost. Two ways to hold ``S``:

``exact``
    front-on target (plane parallel to the image plane) and no lens distortion: the
    projection is an axis-aligned ellipse (a circle when fx = fy) and ``S`` is analytic,
    the odd-extended quadrant area of :mod:`vps_centroid.sim.render`;
``supersample``
    anything else (tilt, distortion): each pixel is divided into ``s x s`` sub-pixels,
    a sub-pixel counts when its centre back-projects (through the lens, onto the target
    plane) inside the circle (Pathre's method, section 3.1, ``s = 16``), and ``S`` is the
    integral image of those counts; look-ups between sub-pixel nodes are bilinear, which is
    exact for the piecewise-constant sub-pixel image.

Optical blur (``blur_sigma_px > 0``): the lens's point-spread function, a Gaussian of
``blur_sigma_px`` per axis, acts on the *irradiance*, before the pixels integrate it (and
before line jitter moves the sampling of each line). The sub-pixel image (exact cell areas
for a front-on target, ``s = clip(ceil(8 / sigma), 8, 16)`` sub-pixels per side, or the
``supersample`` counts) is convolved with the Gaussian (sampled at the sub-pixel spacing,
kernel to 4 sigma) and ``S`` is the integral image of the result, looked up as above (as a
table of pixel-box integrals at every sub-pixel offset, 4 gathers per pixel). Treating the
blurred irradiance as constant over a sub-pixel costs at most about 5e-4 of the contrast
(0.1 gray at 190 levels) for sigma 0.5-1 px, measured against s = 32; a
point source comes out as the pixel-integrated Gaussian to 3e-4 of its peak. With
``blur_sigma_px = 0`` nothing changes (the analytic or integer tables as before).

Pixel convention (:mod:`vps_centroid.image`): pixel (i, j) covers
[j - 0.5, j + 0.5] x [i - 0.5, i + 0.5]. A shift ``dx > 0`` moves the image content to the
right (towards larger x).

References
----------
Seed paper sections 2 (tilt, lens), 3.1 (area sampling, 16 x 16 sub-pixels after Pathre);
F. C. Crow, "Summed-area tables for texture mapping", SIGGRAPH 1984.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from ..camera import CameraModel
from ..errors import ParameterError
from ..geometry import Pose
from ..target import Target

__all__ = ["METHODS", "Formation", "project_truth", "check_blur"]

METHODS = ("auto", "exact", "supersample")
_BOUNDARY_POINTS = 2048
_BLUR_SUB = 8          # sub-pixels per side of the blurred table of a front-on target


def check_blur(blur_sigma_px) -> float:
    """Validated optical blur sigma (px, >= 0, at most 5)."""
    if isinstance(blur_sigma_px, bool) or not isinstance(blur_sigma_px, (int, float, np.floating, np.integer)) \
            or not (math.isfinite(blur_sigma_px) and 0.0 <= blur_sigma_px <= 5.0):
        raise ParameterError(f"blur_sigma_px must be in [0, 5] px, got {blur_sigma_px!r}")
    return float(blur_sigma_px)


def _boundary_cam(target: Target, pose: Pose, n: int = _BOUNDARY_POINTS) -> np.ndarray:
    """(N, n, 3) circle boundaries in the camera frame (m)."""
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=1) * target.radius_m
    pts = target.points()[:, None, :] + ring[None, :, :]
    return pose.apply(pts.reshape(-1, 3)).reshape(target.count, n, 3)


def _project(camera: CameraModel, pts_cam: np.ndarray) -> np.ndarray:
    shape = pts_cam.shape[:-1]
    return camera.project(pts_cam.reshape(-1, 3)).reshape(*shape, 2)


def project_truth(camera: CameraModel, target: Target, pose: Pose, *, margin_px: float = 0.0):
    """Ground truth of one pose: projected centres, area centroids, visibility, boundaries.

    Parameters
    ----------
    camera : CameraModel
        The *true* lens (including any distortion the published model lacks).
    target : Target
    pose : Pose
        Target frame in the camera optical frame.
    margin_px : float
        A feature is visible when its whole projected boundary lies at least this far
        inside the image's outer pixel edges.

    Returns
    -------
    centres : (N, 2) float64, (x, y) px
        Projection of each circle's centre (raw image pixels, through distortion); NaN
        when not visible.
    area_centroids : (N, 2) float64, (x, y) px
        Centroid of the area of each projected circle (what an unbiased area estimator
        measures; differs from ``centres`` under tilt, section 2); NaN when not visible.
    visible : (N,) bool
    boundary : (N, n, 2) float64, px (NaN rows for circles behind the camera)
    areas : (N,) float64, px^2
        Area of each projected circle; NaN when not visible.
    """
    bcam = _boundary_cam(target, pose)
    ccam = pose.apply(target.points())
    front = (bcam[..., 2] > 1e-9).all(axis=1) & (ccam[:, 2] > 1e-9)
    boundary = np.full(bcam.shape[:-1] + (2,), np.nan)
    centres = np.full((target.count, 2), np.nan)
    if front.any():
        boundary[front] = _project(camera, bcam[front])
        centres[front] = _project(camera, ccam[front])
    w, h = camera.width, camera.height
    lo, hix, hiy = -0.5 + margin_px, w - 0.5 - margin_px, h - 0.5 - margin_px
    with np.errstate(invalid="ignore"):
        inside = ((boundary[..., 0] >= lo) & (boundary[..., 0] <= hix)
                  & (boundary[..., 1] >= lo) & (boundary[..., 1] <= hiy)).all(axis=1)
    visible = front & inside
    # area centroid of each closed boundary polygon (shoelace)
    x, y = boundary[..., 0], boundary[..., 1]
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cr = x * yn - xn * y
    a = 0.5 * cr.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cx = ((x + xn) * cr).sum(axis=1) / (6.0 * a)
        cy = ((y + yn) * cr).sum(axis=1) / (6.0 * a)
    area_c = np.stack([cx, cy], axis=1)
    centres[~visible] = np.nan
    area_c[~visible] = np.nan
    areas = np.where(visible, np.abs(a), np.nan)
    return centres, area_c, visible, boundary, areas


def _prim(t: np.ndarray) -> np.ndarray:
    """Integral of sqrt(1 - u^2) from 0 to t, for -1 <= t <= 1 (odd in t)."""
    return 0.5 * (t * np.sqrt(np.maximum(1.0 - t * t, 0.0)) + np.arcsin(t))


def _strip_area(x: np.ndarray, y0: np.ndarray, y1: np.ndarray) -> np.ndarray:
    """``Q(x, y1) - Q(x, y0)`` for the unit disc's odd-extended quadrant area Q (render's
    ``_quadrant_area`` with r = 1), x of shape (..., n), y0, y1 of shape (..., 1).

    With ``xp = sqrt(1 - ay^2)`` and the odd primitive P above,
    ``Q = sy (ay clip(x, -xp, xp) + P(x') - clip(P(x'), -P(xp), P(xp)))``, ``x' = clip(x, -1, 1)``:
    the costly x terms are computed once for both edges and no sign() of big arrays."""
    px = _prim(np.clip(x, -1.0, 1.0))
    out = None
    for y, sgn in ((y1, 1.0), (y0, -1.0)):
        ay = np.minimum(np.abs(y), 1.0)
        xp = np.sqrt(1.0 - ay * ay)
        pxp = _prim(xp)
        a = np.clip(x, -xp, xp)
        a *= ay
        a += px
        a -= np.clip(px, -pxp, pxp)
        a *= sgn * np.sign(y)
        out = a if out is None else out + a
    return out


class Formation:
    """Per-feature coverage tables of one scene (camera, target, pose).

    Build once per pose; then :meth:`coverage` / :meth:`coverage_image` give the covered
    fraction of every pixel under any per-line and whole-frame shift.

    Parameters
    ----------
    camera : CameraModel
        The true lens used to form the image.
    target : Target
    pose : Pose
        Target frame in the camera optical frame.
    supersample : int
        Sub-pixels per pixel side for the ``supersample`` method (16: Pathre's 16 x 16).
    method : {"auto", "exact", "supersample"}
        ``auto``: ``exact`` when the target is front-on and the lens undistorted,
        ``supersample`` otherwise. ``exact`` on a scene that does not allow it raises.
    max_shift_px : float
        Largest |shift| (px, x or y) that :meth:`coverage` will be asked for; the regions
        are made large enough to hold the shifted circles.
    blur_sigma_px : float
        Optical blur: std (px) of the lens's Gaussian point-spread function, applied to the
        irradiance before pixel sampling (0: perfectly sharp, the analytic fast path).

    Attributes
    ----------
    index : (K,) int64
        Feature ids that have a region (the projection reaches into the image).
    origins : (K, 2) int64, (x0, y0) px
        Image pixel of each region's top-left pixel.
    shape : (h, w)
        Common region size (px).
    method : str
        The method in use.
    centres_px, area_centroids_px : (N, 2) float64; visible : (N,) bool; areas_px2 : (N,)
        See :func:`project_truth`.

    References
    ----------
    Seed paper section 3.1; Crow 1984 (summed-area tables).
    """

    def __init__(self, camera: CameraModel, target: Target, pose: Pose, *, supersample: int = 16,
                 method: str = "auto", max_shift_px: float = 2.0, blur_sigma_px: float = 0.0):
        if method not in METHODS:
            raise ParameterError(f"formation method must be one of {METHODS}, got {method!r}")
        if isinstance(supersample, bool) or not isinstance(supersample, (int, np.integer)) \
                or not 1 <= supersample <= 64:
            raise ParameterError(f"supersample must be a whole number in [1, 64], got {supersample!r}")
        if not (math.isfinite(max_shift_px) and max_shift_px >= 0):
            raise ParameterError(f"max_shift_px must be >= 0, got {max_shift_px!r}")
        self.camera, self.target, self.pose = camera, target, pose
        self.supersample = int(supersample)
        self.max_shift_px = float(max_shift_px)
        self.blur_sigma_px = check_blur(blur_sigma_px)
        c, ac, vis, boundary, areas = project_truth(camera, target, pose)
        self.centres_px, self.area_centroids_px, self.visible, self.areas_px2 = c, ac, vis, areas
        r = pose.rotation
        front_on = abs(abs(r[2, 2]) - 1.0) < 1e-12 and abs(r[0, 2]) < 1e-9 and abs(r[1, 2]) < 1e-9
        can_exact = front_on and not camera.has_distortion and pose.translation_m[2] > 0
        if method == "exact" and not can_exact:
            raise ParameterError("formation method 'exact' needs a front-on target and an undistorted lens "
                                 f"(tilt {math.degrees(math.acos(min(1.0, abs(r[2, 2])))):.3g} deg, "
                                 f"distortion {list(camera.dist)})")
        self.method = "exact" if (method == "exact" or (method == "auto" and can_exact)) else "supersample"
        # regions: the projected boundary's bounding box plus the largest shift and a guard pixel
        pad = math.ceil(self.max_shift_px) + 2 + math.ceil(4.0 * self.blur_sigma_px)
        with np.errstate(invalid="ignore"):
            bx0 = np.floor(np.nanmin(boundary[..., 0], axis=1)) - pad
            bx1 = np.ceil(np.nanmax(boundary[..., 0], axis=1)) + pad
            by0 = np.floor(np.nanmin(boundary[..., 1], axis=1)) - pad
            by1 = np.ceil(np.nanmax(boundary[..., 1], axis=1)) + pad
        W, H = camera.width, camera.height
        ok = np.isfinite(bx0) & (bx1 >= 0) & (by1 >= 0) & (bx0 <= W - 1) & (by0 <= H - 1)
        self.index = np.nonzero(ok)[0]
        if self.index.size == 0:
            self.shape = (0, 0)
            self.origins = np.zeros((0, 2), np.int64)
            return
        w = int(min((bx1 - bx0)[ok].max() + 1, W))
        h = int(min((by1 - by0)[ok].max() + 1, H))
        self.shape = (h, w)
        # centre each region on its feature, then keep it inside the image
        mx = 0.5 * (bx0 + bx1)[ok]
        my = 0.5 * (by0 + by1)[ok]
        x0 = np.clip(np.round(mx - (w - 1) / 2), 0, W - w).astype(np.int64)
        y0 = np.clip(np.round(my - (h - 1) / 2), 0, H - h).astype(np.int64)
        self.origins = np.stack([x0, y0], axis=1)
        self._analytic = self.method == "exact" and self.blur_sigma_px == 0.0
        self._t_cache = None
        if self.method == "exact":
            ccam = pose.apply(target.points()[self.index])
            z = ccam[:, 2]
            self._cxy = np.stack([camera.fx * ccam[:, 0] / z + camera.cx,
                                  camera.fy * ccam[:, 1] / z + camera.cy], axis=1)
            self._axes = np.stack([camera.fx * target.radius_m / z, camera.fy * target.radius_m / z], axis=1)
            if not self._analytic:
                self._sat_s = max(_BLUR_SUB, min(16, math.ceil(8.0 / self.blur_sigma_px)))
                self._box = self._box_table(self._build_exact_sat(self._sat_s), self._sat_s)
        else:
            self._sat_s = self.supersample
            if self.blur_sigma_px > 0.0:
                self._box = self._box_table(self._build_sat(), self._sat_s)
            else:
                self._sat = self._build_sat()

    def _box_table(self, sat: np.ndarray, s: int) -> np.ndarray:
        """Pixel-box integrals at every sub-pixel offset, ``B[v, u] = S(v+s, u+s) - S(v, u+s)
        - S(v+s, u) + S(v, u)`` (cell units; (K, (h-1) s + 1, (w-1) s + 1) float32, with
        zero margins of ``_box_pad`` cells). A box
        at a fractional offset is the bilinear interpolation of ``B`` (the four SAT corners
        share one fractional part), exactly as the bilinear SAT look-up, in 4 gathers and
        with nothing to redo when the whole-frame dy changes."""
        b = sat[:, s:, s:] - sat[:, :-s, s:] - sat[:, s:, :-s] + sat[:, :-s, :-s]
        # zero margins (beyond the region the blurred irradiance is ~0): no clipping per pixel
        self._box_pad = pad = int(math.ceil((self.max_shift_px + 1.0) * s)) + 1
        out = np.zeros((b.shape[0], b.shape[1] + 2 * pad, b.shape[2] + 2 * pad), dtype=np.float32)
        out[:, pad:-pad, pad:-pad] = b
        return out

    def _blur_cells(self, cells: np.ndarray, s: int) -> np.ndarray:
        """Gaussian PSF on a (h s, w s) sub-pixel irradiance image (values per cell in [0, 1])."""
        sig = self.blur_sigma_px * s
        return cv2.GaussianBlur(cells.astype(np.float32), (0, 0), sigmaX=sig, sigmaY=sig,
                                borderType=cv2.BORDER_REPLICATE)

    def _build_exact_sat(self, s: int) -> np.ndarray:
        """Blurred integral images of a front-on target: exact cell areas of the ellipse on a
        grid of ``s x s`` cells per pixel, convolved with the PSF, summed (cell units)."""
        h, w = self.shape
        sat = np.zeros((len(self.index), h * s + 1, w * s + 1), dtype=np.float64)
        f = np.arange(w * s + 1) / s - 0.5
        g = np.arange(h * s) / s - 0.5
        for k in range(len(self.index)):
            ax, ay = self._axes[k]
            xe = (self.origins[k, 0] + f - self._cxy[k, 0]) / ax
            yt = ((self.origins[k, 1] + g - self._cxy[k, 1]) / ay)[:, None]
            q = _strip_area(xe[None, :], yt, yt + 1.0 / (s * ay))
            cells = (q[:, 1:] - q[:, :-1]) * (ax * ay * s * s)          # covered fraction of each cell
            np.clip(cells, 0.0, 1.0, out=cells)
            b = self._blur_cells(cells, s)
            sat[k, 1:, 1:] = np.cumsum(np.cumsum(b, axis=0, dtype=np.float64), axis=1)
        return sat

    # -- supersampled tables -------------------------------------------------------------
    def _plane_xy(self, px: np.ndarray):
        """Back-project image points (M, 2) px onto the target plane: (M, 2) m and a mask of
        points whose ray meets the plane in front of the camera."""
        cam = self.camera
        if cam.has_distortion:
            und = cv2.undistortPoints(np.ascontiguousarray(px).reshape(-1, 1, 2), cam.K, cam.D, None, None, None,
                                      (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-10))
            xn = und.reshape(-1, 2)
        else:
            xn = np.stack([(px[:, 0] - cam.cx) / cam.fx, (px[:, 1] - cam.cy) / cam.fy], axis=1)
        d = np.concatenate([xn, np.ones((len(xn), 1))], axis=1)
        r, t = self.pose.rotation, self.pose.translation_m
        n = r[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (n @ t) / (d @ n)
            pt = (lam[:, None] * d - t) @ r                 # R^T (lam d - t)
        ok = np.isfinite(lam) & (lam > 0)
        return pt[:, :2], ok

    def _build_sat(self) -> np.ndarray:
        """Integral images of the sub-pixel coverage; only pixels the boundary may cross are
        subdivided (a pixel with its four corners inside the convex projection is full, one
        whose corners are all farther than a pixel's footprint outside is empty)."""
        h, w = self.shape
        s = self.supersample
        r2 = self.target.radius_m
        sub = (np.arange(s) + 0.5) / s - 0.5
        pts_t = self.target.points()
        sat = np.zeros((len(self.index), h * s + 1, w * s + 1),
                       dtype=np.float64 if self.blur_sigma_px > 0.0 else np.int32)
        cj, ci = np.meshgrid(np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5)
        for k, fid in enumerate(self.index):
            x0, y0 = self.origins[k]
            corners = np.stack([cj.ravel() + x0, ci.ravel() + y0], axis=1)
            xy, ok = self._plane_xy(corners)
            dist = np.where(ok, np.hypot(xy[:, 0] - pts_t[fid, 0], xy[:, 1] - pts_t[fid, 1]), np.inf)
            dist = dist.reshape(h + 1, w + 1)
            xy = np.where(ok[:, None], xy, np.nan).reshape(h + 1, w + 1, 2)
            with np.errstate(invalid="ignore"):
                step = np.nanmax(np.concatenate([
                    np.hypot(*(xy[1:, :-1] - xy[:-1, :-1]).transpose(2, 0, 1)).ravel(),
                    np.hypot(*(xy[:-1, 1:] - xy[:-1, :-1]).transpose(2, 0, 1)).ravel()]))
            if not np.isfinite(step):
                step = np.inf
            quad = np.stack([dist[:-1, :-1], dist[:-1, 1:], dist[1:, :-1], dist[1:, 1:]])
            full = (quad <= r2).all(axis=0)
            empty = (quad > r2 + 2.0 * step).all(axis=0)
            fine = np.zeros((h, w, s, s), dtype=bool)          # pixel (i, j), sub-row, sub-col
            fine[full] = True
            ii, jj = np.nonzero(~full & ~empty)
            if ii.size:
                gx = (jj[:, None, None] + x0 + sub[None, None, :]) + 0.0 * sub[None, :, None]
                gy = (ii[:, None, None] + y0 + sub[None, :, None]) + 0.0 * sub[None, None, :]
                p = np.stack([gx.ravel(), gy.ravel()], axis=1)
                pxy, pok = self._plane_xy(p)
                ins = pok & ((pxy[:, 0] - pts_t[fid, 0]) ** 2 + (pxy[:, 1] - pts_t[fid, 1]) ** 2 <= r2 * r2)
                fine[ii, jj] = ins.reshape(-1, s, s)
            fine = fine.transpose(0, 2, 1, 3).reshape(h * s, w * s)
            if self.blur_sigma_px > 0.0:
                sat[k, 1:, 1:] = np.cumsum(np.cumsum(self._blur_cells(fine, s), axis=0, dtype=np.float64), axis=1)
            else:
                sat[k, 1:, 1:] = np.cumsum(np.cumsum(fine, axis=0, dtype=np.int32), axis=1, dtype=np.int32)
        return sat

    # -- coverage ------------------------------------------------------------------------
    def _row_shifts(self, line_dx, dx: float) -> np.ndarray:
        h, _ = self.shape
        if line_dx is None:
            return np.full((len(self.index), h), float(dx))
        line = np.asarray(line_dx, dtype=np.float64).reshape(-1)
        if line.size != self.camera.height:
            raise ParameterError(f"line_dx must have one shift per image row ({self.camera.height}), "
                                 f"got {line.size}")
        rows = self.origins[:, 1, None] + np.arange(h)[None, :]
        return line[rows] + float(dx)

    def _row_dy(self, dy):
        """Per-row vertical shift (a rolling shutter): (H,) image rows -> (K, h) region rows;
        None for one whole-frame dy."""
        if np.ndim(dy) == 0:
            return None
        line = np.asarray(dy, dtype=np.float64).reshape(-1)
        if line.size != self.camera.height:
            raise ParameterError(f"dy must be one number or one shift per image row ({self.camera.height}), "
                                 f"got {line.size}")
        return line[self.origins[:, 1, None] + np.arange(self.shape[0])[None, :]]

    def coverage(self, line_dx=None, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
        """Covered fraction of every region pixel under the given shifts.

        Parameters
        ----------
        line_dx : (H,) float64, px, optional
            Horizontal shift of each image row (scan line), line jitter.
        dx, dy : float, px
            Whole-frame shift; ``dy`` may also be (H,), one vertical shift per image row
            (a rolling shutter).

        Returns
        -------
        (K, h, w) float64 in [0, 1], region ``k`` at :attr:`origins` ``[k]``.
        """
        k = len(self.index)
        h, w = self.shape
        if k == 0:
            return np.zeros((0, h, w))
        sh = self._row_shifts(line_dx, dx)                               # (K, h)
        rdy = self._row_dy(dy)                                           # (K, h) or None
        if self._analytic:
            ax = self._axes[:, 0, None, None]
            ay = self._axes[:, 1, None, None]
            base = (self.origins[:, 0, None, None] + np.arange(w + 1)[None, None, :] - 0.5
                    - self._cxy[:, 0, None, None]) / ax                  # (K, 1, w+1)
            xe = base - (sh / self._axes[:, 0, None])[:, :, None]         # (K, h, w+1)
            dyv = float(dy) if rdy is None else rdy[:, :, None]
            yt = (self.origins[:, 1, None, None] + np.arange(h)[None, :, None] - 0.5 - dyv
                  - self._cxy[:, 1, None, None]) / ay                    # (K, h, 1)
            q = _strip_area(xe, yt, yt + 1.0 / ay)
            cov = (q[:, :, 1:] - q[:, :, :-1]) * (ax * ay)
        elif getattr(self, "_box", None) is not None:
            s = self._sat_s
            box, pad = self._box, self._box_pad
            nv, nu = box.shape[1], box.shape[2]
            # box at sub-pixel (v, u) = ((i - dy) s, (j - shift) s) + pad; fractional parts are
            # per row (v: whole frame, u: per scan line), the zero padding holds any shift
            dyv = float(dy) if rdy is None else rdy
            v = np.clip((np.arange(h) - dyv) * s + pad, 0.0, nv - 1.001)          # (h,) or (K, h)
            v0 = np.floor(v)
            fv = v - v0
            b = np.clip(pad - sh * s, 0.0, nu - 1.001 - (w - 1) * s)              # (K, h)
            b0 = np.floor(b)
            fu = b - b0
            row = (np.arange(k)[:, None] * (nv * nu) + v0 * nu + b0).astype(np.intp)
            flat = row[:, :, None] + (np.arange(w, dtype=np.intp) * s)[None, None, :]
            bf = box.reshape(-1)
            n2 = 1.0 / (s * s)
            w00 = ((1 - fu) * (1 - fv) * n2)[:, :, None]
            w01 = (fu * (1 - fv) * n2)[:, :, None]
            w10 = ((1 - fu) * fv * n2)[:, :, None]
            w11 = (fu * fv * n2)[:, :, None]
            cov = bf[flat] * w00
            cov += bf[flat + 1] * w01
            flat += nu
            cov += bf[flat] * w10
            cov += bf[flat + 1] * w11
        else:
            s = self._sat_s
            if rdy is None:
                t = self._rows_at(float(dy))                             # (K, h+1, w s+1)
                t_top, t_bot = t[:, :-1, :], t[:, 1:, :]
            else:                                   # each row's edges moved by its own dy
                t_top, t_bot = self._edges_at(np.arange(h)[None, :] - rdy), self._edges_at(
                    np.arange(1, h + 1)[None, :] - rdy)
            u = (np.arange(w + 1)[None, None, :] - sh[:, :, None]) * s
            np.clip(u, 0.0, w * s, out=u)
            u0 = np.minimum(np.floor(u), w * s - 1).astype(np.intp)
            fu = u - u0
            top = np.take_along_axis(t_top, u0, axis=2) * (1 - fu) \
                + np.take_along_axis(t_top, u0 + 1, axis=2) * fu
            bot = np.take_along_axis(t_bot, u0, axis=2) * (1 - fu) \
                + np.take_along_axis(t_bot, u0 + 1, axis=2) * fu
            cov = ((bot[:, :, 1:] - bot[:, :, :-1]) - (top[:, :, 1:] - top[:, :, :-1])) / (s * s)
        np.clip(cov, 0.0, 1.0, out=cov)
        return cov

    def _rows_at(self, dy: float) -> np.ndarray:
        """The SAT interpolated at the region's row edges moved by ``dy`` (cached on dy)."""
        if self._t_cache is not None and self._t_cache[0] == dy:
            return self._t_cache[1]
        h, _ = self.shape
        s = self._sat_s
        v = np.clip((np.arange(h + 1) - dy) * s, 0.0, h * s)
        v0 = np.minimum(np.floor(v), h * s - 1).astype(np.intp)
        fv = (v - v0)[None, :, None]
        sat = self._sat
        if np.all(fv == 0):
            t = sat[:, v0, :].astype(np.float64)
        else:
            t = sat[:, v0, :] * (1 - fv) + sat[:, v0 + 1, :] * fv
        self._t_cache = (dy, t)
        return t

    def _edges_at(self, edge: np.ndarray) -> np.ndarray:
        """The SAT interpolated at region row edges ``edge`` (K, h) (pixel rows, already
        moved by each row's dy): (K, h, w s+1), as :meth:`_rows_at` per row."""
        h, _ = self.shape
        s = self._sat_s
        v = np.clip(edge * s, 0.0, h * s)
        v0 = np.minimum(np.floor(v), h * s - 1).astype(np.intp)
        fv = (v - v0)[:, :, None]
        kk = np.arange(v.shape[0])[:, None]
        sat = self._sat
        if np.all(fv == 0):
            return sat[kk, v0, :].astype(np.float64)
        return sat[kk, v0, :] * (1 - fv) + sat[kk, v0 + 1, :] * fv

    def union(self):
        """Pixels of all regions together, for summing overlapping regions: ``(image_index,
        stack_to_union)`` with ``image_index`` (M,) the flat image pixels any region covers
        and ``stack_to_union`` (K h w,) the position in ``image_index`` of every stack pixel,
        so ``np.bincount(stack_to_union, weights=stack.ravel(), minlength=M)`` sums the
        regions' coverages pixel by pixel (blurred circles whose tails reach each other)."""
        if getattr(self, "_union", None) is not None:
            return self._union
        h, w = self.shape
        W = self.camera.width
        ii, jj = np.mgrid[0:h, 0:w]
        flat = ((self.origins[:, 1, None, None] + ii[None]) * W + self.origins[:, 0, None, None] + jj[None]).ravel()
        img_idx, inv = np.unique(flat, return_inverse=True)
        self._union = (img_idx.astype(np.intp), inv.astype(np.intp).ravel())
        return self._union

    def ownership(self):
        """Where each region writes: ``(image_index, stack_index)`` flat int arrays such that
        ``image.ravel()[image_index] = stack.ravel()[stack_index]`` assembles a frame from a
        (K, h, w) stack of region values. A pixel that a circle can reach (its projection
        grown by the largest shift and a pixel) is taken from that circle's region; other
        pixels (plate) from any region holding them. None when two circles can reach the
        same pixel (then sum coverages with :meth:`coverage_image`)."""
        if getattr(self, "_own", False) is not False:
            return self._own
        k = len(self.index)
        h, w = self.shape
        H, W = self.camera.height, self.camera.width
        if k == 0:
            self._own = (np.zeros(0, np.intp), np.zeros(0, np.intp))
            return self._own
        sup = self.coverage(None, 0.0, 0.0) > (1e-6 if self.blur_sigma_px > 0 else 0.0)
        grow = int(math.ceil(self.max_shift_px)) + 1
        kernel = np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)
        sup = np.stack([cv2.dilate(c.astype(np.uint8), kernel) > 0 for c in sup])
        count = np.zeros((H, W), np.int32)
        label = np.full((H, W), -1, dtype=np.int64)
        for n in range(k):
            x0, y0 = self.origins[n]
            sl = (slice(y0, y0 + h), slice(x0, x0 + w))
            count[sl] += sup[n]
            lab = label[sl]
            lab[(lab < 0) | sup[n]] = n
        if (count > 1).any():
            self._own = None
            return None
        img_idx, st_idx = [], []
        for n in range(k):
            x0, y0 = self.origins[n]
            ii, jj = np.nonzero(label[y0:y0 + h, x0:x0 + w] == n)
            img_idx.append((ii + y0) * W + (jj + x0))
            st_idx.append(n * h * w + ii * w + jj)
        self._own = (np.concatenate(img_idx).astype(np.intp), np.concatenate(st_idx).astype(np.intp))
        return self._own

    def coverage_image(self, line_dx=None, dx: float = 0.0, dy: float = 0.0,
                       out: np.ndarray | None = None) -> np.ndarray:
        """(H, W) float64 covered fraction of the whole image (regions summed, clipped to 1)."""
        H, W = self.camera.height, self.camera.width
        if out is None:
            out = np.zeros((H, W), dtype=np.float64)
        else:
            out[...] = 0.0
        cov = self.coverage(line_dx, dx, dy)
        h, w = self.shape
        for k in range(len(self.index)):
            x0, y0 = self.origins[k]
            out[y0:y0 + h, x0:x0 + w] += cov[k]
        np.minimum(out, 1.0, out=out)
        return out
