"""Observations: the per-feature time series and pixel statistics of a run of images.

One function, :func:`measure`, turns a stream of images (a recording, or a simulation of
it) into :class:`Observations`, so the recording and its simulations are measured the same
way (same extraction, same identification, same pixel regions).

Pixel statistics per frame, from the difference with the previous frame in regions of
nearly constant gray level (plate far from every circle, circle interiors):
``plate_level``, ``circle_level`` (gray), ``noise_plate``, ``noise_circle`` (gray, std of
the difference / sqrt 2), ``line_coherence`` (variance of the plate's line means of the
difference over what independent pixels would give: 1 for white noise, large for
interference along the video line), ``hcorr`` (correlation of horizontally adjacent plate
differences), ``edge_ratio`` (width of the circles' left/right edges over their top/bottom
edges: the mean of 4 p (1 - p), p the pixel's covered fraction, over the pixels within 5 px
of each rim on its left/right arcs (35 deg either side of x), less the part the gray noise
gives pixels wholly outside or inside the rim, over the same on its top/bottom arcs, each
normalised by the same quantity of the ideal area-sampled disc at the measured centre, since
a sampled edge's width depends on its sub-pixel phase: 1 for an isotropic system, > 1 when
the signal is low-passed along lines), kept per circle as well (``fuzz_h``, ``fuzz_v``: (F, N)
in ``Observations.fuzz``) so that a selection of features has its own edge ratio (the held-out split of ``lowpass`` is by features).

The raw plate rows of the frames the pair statistics use are kept (``Observations.plate_rows``,
about 64 rows per frame, half the frames) for the coherent-interference estimate of
:mod:`vps_analysis.gap.signal` (frequency, waveform and per-frame phase of a wave running
along the video lines); simulations of the baseline skip them (``keep_rows=False``).

The §3.2.1 gray-noise measurement (per-pixel std over up to 100 images in those regions,
its average, max and min) is kept in :class:`NoiseMeasurement` for the baseline; each
frame's gain (its circle-minus-plate contrast over the mean, common to every pixel: an
illumination flicker) is removed first, so a flickering light is not measured as noise.

References
----------
Seed paper sections 3.2.1 (gray-level noise), 3.2.2 (repeatability of stationary circles),
3.2.3 (video link).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from vps_centroid.errors import RecordingError
from vps_centroid.extract import ExtractOptions, extract, gray_levels
from vps_centroid.identify import identify
from vps_centroid.sim.render import disc_coverage_stack
from vps_centroid.target import Target
from vps_centroid.track import FeatureTracker, TrackOptions

__all__ = ["NoiseMeasurement", "Observations", "measure", "frame_gains", "PIXEL_STATS"]

#: pixel statistics on frame pairs (n - 1, n) with n % PIXEL_STRIDE == 0 (levels on n - 1 too)
PIXEL_STRIDE = 4
#: arcs of the rim (deg from the axis) whose edge widths are compared (edge_ratio): off the
#: axis, where the rim crosses the pixel grid at every sub-pixel phase
ARC_DEG = (0.0, 35.0)
#: 8-bit frames of a recording given to the JPEG recompression test
JPEG_FRAMES = 3
PIXEL_STATS = ("plate_level", "circle_level", "noise_plate", "noise_circle", "line_coherence", "hcorr",
               "edge_ratio")


@dataclass(frozen=True)
class NoiseMeasurement:
    """Gray-level noise by the §3.2.1 method (per-pixel temporal std over ``n_frames``).

    Attributes
    ----------
    plate_level, circle_level : float
        Median gray level of each region (8-bit scale of the image).
    sigma_plate, sigma_circle : float
        Mean per-pixel std (gray levels) in each region.
    min_plate, max_plate, min_circle, max_circle : float
        Extremes of the per-pixel std (Fig. 3).
    n_frames : int
    mean_plate, mean_circle : float
        Mean gray level of each region (its median is a whole level, the mean is not).
    var_plate, var_circle : float
        Mean per-pixel temporal variance (gray^2): what the baseline's rounded, clipped
        noise must reproduce (:func:`vps_analysis.gap.baseline.latent_noise`).
    full_scale : float
        Largest value of the image type (255 or 65535): where the camera clipped.
    gain_std : float
        Std over the frames of each frame's gain (:func:`frame_gains`), removed before the
        per-pixel std is taken (an illumination flicker is not noise).
    """

    plate_level: float
    circle_level: float
    sigma_plate: float
    sigma_circle: float
    min_plate: float
    max_plate: float
    min_circle: float
    max_circle: float
    n_frames: int
    mean_plate: float = float("nan")
    mean_circle: float = float("nan")
    var_plate: float = float("nan")
    var_circle: float = float("nan")
    full_scale: float = 255.0
    gain_std: float = float("nan")

    def to_dict(self) -> dict:
        return {k: float(v) if isinstance(v, float) else v for k, v in self.__dict__.items()}


@dataclass
class Observations:
    """What was measured in a run of images.

    Attributes
    ----------
    t_s : (F,) float64, s from the first frame
    xy : (F, N, 2) float64, (x, y) px, NaN where the feature was not found
    area : (F, N) float64, px^2
    ids : (N,) int, target feature ids (row-major)
    ref_xy : (N, 2) float64, px, median position
    radius_px : (N,) float64, from the median area
    pix : dict name -> (F,) float64 (NaN on the first frame / where not computed)
    image_size : (width, height) px
    noise : NoiseMeasurement or None
    moving : bool
        The target moved (median feature excursion > 2 px): temporal statistics are then of
        residuals to a per-frame pose, and pixel statistics are not computed.
    estimator : str
    levels : (plate, circle) gray of the first usable image
    fuzz : dict "h"/"v" -> (F, N) float64 edge fuzz per circle (NaN where not computed)
    plate_rows : dict or None
        ``rows`` (R,) image rows, ``mask`` (R, W) bool plate pixels, ``frames`` (P,) frame
        indices, ``data`` (P, R, W) the images' values there.
    gray_scale : float
        Image gray units per 8-bit level: 1 for mono8, 257 for mono16 (levels, noise and
        pixel statistics above are in image units).
    jpeg : dict or None
        The JPEG recompression test of the first 8-bit frames
        (:func:`vps_centroid.sim.effects.compression.jpeg_ghost`; recordings only, not
        simulations of the baseline).
    """

    t_s: np.ndarray
    xy: np.ndarray
    area: np.ndarray
    ids: np.ndarray
    ref_xy: np.ndarray
    radius_px: np.ndarray
    pix: dict
    image_size: tuple
    noise: NoiseMeasurement | None
    moving: bool
    estimator: str
    levels: tuple = field(default=(float("nan"), float("nan")))
    fuzz: dict | None = None
    plate_rows: dict | None = None
    gray_scale: float = 1.0
    jpeg: dict | None = None

    @property
    def n_frames(self) -> int:
        return int(self.t_s.size)

    @property
    def fps(self) -> float:
        d = np.diff(self.t_s)
        return float(1.0 / np.median(d)) if d.size else float("nan")

    def subset(self, frames=None, features=None) -> "Observations":
        fr = slice(None) if frames is None else frames
        fe = slice(None) if features is None else features
        fz = None if self.fuzz is None else {k: v[fr][:, fe] for k, v in self.fuzz.items()}
        return Observations(self.t_s[fr], self.xy[fr][:, fe], self.area[fr][:, fe], self.ids[fe],
                            self.ref_xy[fe], self.radius_px[fe], {k: v[fr] for k, v in self.pix.items()},
                            self.image_size, self.noise, self.moving, self.estimator, self.levels, fz, None,
                            self.gray_scale)


class _PixelProbe:
    """Regions and index arrays for the per-frame pixel statistics (stationary target)."""

    def __init__(self, shape, centres, radii, levels, polarity, ids=None):
        h, w = shape
        self.ids = np.arange(len(centres)) if ids is None else np.asarray(ids)
        yy, xx = np.mgrid[0:h, 0:w]
        tree = cKDTree(centres)
        d, k = tree.query(np.stack([xx.ravel(), yy.ravel()], 1).astype(np.float64))
        d = d.reshape(h, w)
        rk = radii[k].reshape(h, w)
        border = np.zeros((h, w), bool)
        border[4:-4, 4:-4] = True
        self.plate = (d > 1.6 * rk + 4) & border
        self.circle = d < 0.6 * rk
        self.bg, self.fg = levels
        rows = self.plate.sum(1)
        good = np.flatnonzero(rows >= max(40, 0.25 * w))
        if good.size > 64:
            good = good[np.linspace(0, good.size - 1, 64).round().astype(int)]
        self.rows = good
        self.row_idx = [np.flatnonzero(self.plate[i]) + i * w for i in good]
        self.row_count = np.array([len(r) for r in self.row_idx], dtype=np.float64)
        self.plate_idx = np.concatenate(self.row_idx) if good.size else np.flatnonzero(self.plate.ravel())
        pi = self.plate_idx
        adj = np.flatnonzero(np.diff(pi) == 1)
        self.h_a, self.h_b = pi[adj], pi[adj + 1]
        ci = np.flatnonzero(self.circle.ravel())
        self.circle_idx = ci[:: max(1, ci.size // 8000)]
        # edge pixels: an annulus of +-5 px around each circle's rim, split by the direction
        # from the centre into the left/right arcs (within 30 deg of x) and the top/bottom arcs
        # (within 30 deg of y); along an arc the rim crosses the pixels at every sub-pixel phase
        # (a sampled edge's width depends on its phase), the same for both classes
        idx_h, idx_v, lab_h, lab_v, which, ideal_h, ideal_v = [], [], [], [], [], [], []
        side_h, side_v = [], []
        L = int(math.ceil(float(np.nanmax(radii)))) + 6
        for k, ((cx, cy), r) in enumerate(zip(centres, radii)):
            ci, ri = int(round(cx)), int(round(cy))
            if ri - L < 0 or ci - L < 0 or ri + L >= h or ci + L >= w:
                continue
            yy_, xx_ = np.mgrid[ri - L:ri + L + 1, ci - L:ci + L + 1]
            dx_, dy_ = xx_ - cx, yy_ - cy
            rr = np.hypot(dx_, dy_)
            ring = np.abs(rr - r) <= 5.0
            ang = np.degrees(np.arctan2(np.abs(dy_), np.abs(dx_)))     # 0: along x, 90: along y
            hx = ring & (ang >= ARC_DEG[0]) & (ang <= ARC_DEG[1])
            vy = ring & (90.0 - ang >= ARC_DEG[0]) & (90.0 - ang <= ARC_DEG[1])
            # the ideal area-sampled disc at the measured centre: its own (phase-dependent)
            # fuzz normalises the measured one
            cov = disc_coverage_stack(np.array([[cx - (ci - L), cy - (ri - L)]]), float(r), xx_.shape)[0]
            ideal = 4.0 * cov * (1.0 - cov)
            if not (ideal[hx].sum() > 0 and ideal[vy].sum() > 0):
                continue
            j = len(which)
            which.append(k)
            ideal_h.append(float(ideal[hx].mean()))
            ideal_v.append(float(ideal[vy].mean()))
            # pixels of each arc wholly outside / inside the rim: their fuzz is the noise's own
            side_h.append(((cov[hx] == 0.0).sum(), (cov[hx] == 1.0).sum()))
            side_v.append(((cov[vy] == 0.0).sum(), (cov[vy] == 1.0).sum()))
            idx_h.append((yy_[hx] * w + xx_[hx]).ravel())
            idx_v.append((yy_[vy] * w + xx_[vy]).ravel())
            lab_h.append(np.full(int(hx.sum()), j))
            lab_v.append(np.full(int(vy.sum()), j))
        self.idx_h = np.concatenate(idx_h) if idx_h else None
        self.idx_v = np.concatenate(idx_v) if idx_v else None
        if idx_h:
            self.lab_h, self.lab_v = np.concatenate(lab_h), np.concatenate(lab_v)
            self.cnt_h = np.bincount(self.lab_h).astype(np.float64) * np.array(ideal_h)
            self.cnt_v = np.bincount(self.lab_v).astype(np.float64) * np.array(ideal_v)
            self.side_h = np.array(side_h, dtype=np.float64)
            self.side_v = np.array(side_v, dtype=np.float64)
        #: ids of the circles whose edges are measured (in the order of the fuzz arrays)
        self.edge_ids = self.ids[np.array(which, int)]
        self.sign = 1.0 if polarity == "bright" else -1.0

    def _p(self, v):
        return np.clip((v - self.bg) / (self.fg - self.bg), 0.0, 1.0)

    def _fuzz(self, img, idx, lab, cnt, side, noise):
        """(C,) edge fuzz of each circle's arcs: mean of 4 p (1 - p) over their pixels less the
        noise's own (``noise``: the mean 4 p (1 - p) of plate and circle-interior pixels, for
        the arc's pixels wholly outside and inside the rim), over the same of the ideal
        area-sampled disc at the measured centre (1: a sharp edge). The noise's part is what
        a noisy pixel of no coverage (or full) reads, clipped to [0, 1]: at 20 gray levels of
        contrast and 0.9 of noise it is about as large as a sharp edge's fuzz, and left in it
        pulled every edge ratio towards 1 (a 3 MHz cable at 320 px: +4.6 % at 20 levels against
        +11.6 % at 190; without it +9.9 % and +12.8 %)."""
        p = self._p(img.ravel()[idx])
        f = np.bincount(lab, weights=4.0 * p * (1.0 - p), minlength=cnt.size)
        return (f - side @ noise) / cnt

    def frame(self, img, prev) -> dict:
        f = img.ravel()
        pv = f[self.plate_idx].astype(np.float64)
        out = {"plate_level": float(pv.mean()), "circle_level": float(f[self.circle_idx].mean())}
        if self.idx_h is not None:
            q = [self._p(f[i].astype(np.float64)) for i in (self.plate_idx, self.circle_idx)]
            noise = np.array([float(np.mean(4.0 * v * (1.0 - v))) if v.size else 0.0 for v in q])
            fh = self._fuzz(img, self.idx_h, self.lab_h, self.cnt_h, self.side_h, noise)
            fv = self._fuzz(img, self.idx_v, self.lab_v, self.cnt_v, self.side_v, noise)
            fy = float(fv.mean())
            out["edge_ratio"] = float(fh.mean()) / fy if fy > 0 else float("nan")
            out["fuzz_h"], out["fuzz_v"] = fh, fv
        if prev is not None:
            g = prev.ravel()
            dp = pv - g[self.plate_idx]
            vp = float(dp.var())
            out["noise_plate"] = math.sqrt(vp / 2.0)
            dc = f[self.circle_idx].astype(np.float64) - g[self.circle_idx]
            out["noise_circle"] = math.sqrt(float(dc.var()) / 2.0)
            if self.rows.size >= 8 and vp > 0:
                starts = np.concatenate([[0], np.cumsum(self.row_count).astype(int)[:-1]])
                m = np.add.reduceat(dp, starts) / self.row_count
                out["line_coherence"] = float(np.mean((m - dp.mean()) ** 2 * self.row_count) / vp)
            if self.h_a.size > 10 and vp > 0:
                a = f[self.h_a].astype(np.float64) - g[self.h_a]
                b = f[self.h_b].astype(np.float64) - g[self.h_b]
                a -= a.mean()
                b -= b.mean()
                # sums of products, not BLAS dot products (a threaded BLAS spin-waits on a loaded machine)
                out["hcorr"] = float((a * b).sum() / math.sqrt((a * a).sum() * (b * b).sum()))
        return out


def frame_gains(stack_plate, stack_circle) -> np.ndarray:
    """(F,) gain of every frame from its region means: ``g_n = (C_n - P_n) / mean(C - P)``
    (``P_n``, ``C_n`` the frame's mean over the plate and circle samples). A gain common to
    every pixel of a frame (an illumination flicker, an auto-exposure step) scales the
    contrast; an offset common to both regions cancels. All ones when the contrast is 0."""
    P = stack_plate.astype(np.float64).mean(1)
    C = stack_circle.astype(np.float64).mean(1)
    c = C - P
    m = float(c.mean())
    return c / m if abs(m) > 0 else np.ones_like(c)


def _noise_measurement(stack_plate, stack_circle, full_scale: float = 255.0) -> NoiseMeasurement:
    """The §3.2.1 measurement, flicker-proof: each frame's gain (:func:`frame_gains`) is
    removed from every pixel first (``x - (g_n - 1) mean_n(x)``, which keeps every pixel's
    mean; a pixel constant over the frames, clipped, is kept), so a gain varying from frame
    to frame is not counted as noise. Without one, the
    correction changes the per-pixel variance by O(1 / pixels sampled): the estimated gains
    carry the mean noise of ~20,000 pixels (see ``test_flicker_gap.py``)."""
    sp64, sc64 = stack_plate.astype(np.float64), stack_circle.astype(np.float64)
    g = frame_gains(sp64, sc64)[:, None] - 1.0
    # a pixel that never changes (clipped at full scale or 0) saw no gain: kept as it is
    sp64 = np.where(np.ptp(sp64, 0) > 0, sp64 - g * sp64.mean(0), sp64)
    sc64 = np.where(np.ptp(sc64, 0) > 0, sc64 - g * sc64.mean(0), sc64)
    vp = sp64.var(axis=0, ddof=1)
    vc = sc64.var(axis=0, ddof=1)
    sp, sc = np.sqrt(vp), np.sqrt(vc)
    return NoiseMeasurement(float(np.median(stack_plate)), float(np.median(stack_circle)), float(sp.mean()),
                            float(sc.mean()), float(sp.min()), float(sp.max()), float(sc.min()),
                            float(sc.max()), int(stack_plate.shape[0]), float(stack_plate.mean(dtype=np.float64)),
                            float(stack_circle.mean(dtype=np.float64)), float(vp.mean()), float(vc.mean()),
                            float(full_scale), float(np.std(g)))


def measure(frames, target: Target, *, estimator: str = "weighted", polarity: str | None = None,
            n_frames: int | None = None, noise_frames: int = 100, progress=None,
            rng: np.random.Generator | None = None, keep_rows: bool = True, tracked: bool = True,
            min_contrast: float | None = None) -> Observations:
    """Measure a stream of images.

    Parameters
    ----------
    frames : iterable of (t_s, image)
        Time (s from any origin) and 2-D gray image.
    target : Target
    estimator : {"weighted", "binary", "ellipse"}
    polarity : str, optional
        Default: the target's.
    n_frames : int, optional
        Expected count (for the progress bar only).
    noise_frames : int
        Images used by the §3.2.1 noise measurement (100 as in the paper).
    progress : callable(int), optional
        Called with the number of frames done.
    rng : Generator, optional
        Picks the pixels sampled for the noise measurement (default seeded 0).
    keep_rows : bool
        Keep the plate rows of the pair frames (``Observations.plate_rows``).
    tracked : bool
        Extract through the core's :class:`vps_centroid.track.FeatureTracker` (default):
        ``extract``'s features to the last bit (test/core/test_track.py), found in windows
        around the last frame's circles, with a full search when one is lost; False: a full
        search of every frame.
    min_contrast : float, optional
        The extraction's ``min_contrast`` (8-bit gray levels; default the extraction's own,
        which is what a recording is measured with). A model's own noise-free renders of a
        scene of about that contrast pass a lower one: their 16-bit histogram's bins of 16
        values read the levels up to 0.06 gray apart from the scene's. Either way, once the
        target is found at less than twice the gate, a frame refused for "no contrast" is
        extracted again at half the found contrast (a noisy 16-bit frame's histogram modes
        read a 20-level target 18.7-20.7 apart: 3 frames in 4 refused at the gate of 20).

    Returns
    -------
    Observations

    Raises
    ------
    RecordingError
        No image, or the target is not identified in the first usable images.
    """
    pol = polarity or target.polarity
    opts = ExtractOptions(estimator=estimator, polarity=pol) if min_contrast is None else \
        ExtractOptions(estimator=estimator, polarity=pol, min_contrast=float(min_contrast))
    tracker = FeatureTracker(opts, TrackOptions()) if tracked else None
    rng = rng or np.random.default_rng(0)
    ts, xys, areas = [], [], []
    pix_rows: list[dict] = []
    prev_xy = None
    probe = None
    prev_img = None
    stack_p, stack_c, p_idx, c_idx = [], [], None, None
    shape = None
    kept_frames, kept_rows = [], []
    jpeg_frames = []
    levels = (float("nan"), float("nan"))
    low_opts = None
    spacing = float("nan")
    n = 0
    for t, img in frames:
        n += 1
        if progress is not None:
            progress(n)
        if shape is None:
            shape = img.shape
            gray_scale = 1.0 if img.dtype == np.uint8 else 257.0
        if keep_rows and n <= JPEG_FRAMES and img.dtype == np.uint8:
            jpeg_frames.append(np.array(img, copy=True))
        feats = tracker.update(img) if tracker is not None else extract(img, opts)
        if low_opts is not None and not len(feats) and (feats.reason or "").startswith("no contrast"):
            feats = extract(img, low_opts)
        cur = np.full((target.count, 2), np.nan)
        car = np.full(target.count, np.nan)
        if len(feats):
            if prev_xy is not None:
                ok = np.all(np.isfinite(prev_xy), 1)
                tree = cKDTree(feats.xy)
                d, k = tree.query(prev_xy[ok])
                good = d < 0.3 * spacing
                ids_ok = np.flatnonzero(ok)[good]
                cur[ids_ok] = feats.xy[k[good]]
                car[ids_ok] = feats.area[k[good]]
            if prev_xy is None or np.isfinite(cur[:, 0]).sum() < 0.5 * np.isfinite(prev_xy[:, 0]).sum():
                idn = identify(feats, target, image_size=(img.shape[1], img.shape[0]))
                if idn:
                    cur[:] = np.nan
                    car[:] = np.nan
                    ids = np.asarray(idn.ids)
                    cur[ids] = idn.image_xy
                    car[ids] = feats.area[np.asarray(idn.feature_index)]
                    spacing = float(idn.spacing_px) if math.isfinite(getattr(idn, "spacing_px", float("nan"))) \
                        else float(np.median(cKDTree(feats.xy).query(feats.xy, 2)[0][:, 1]))
        if np.isfinite(cur[:, 0]).any():
            prev_xy = np.where(np.isfinite(cur), cur, prev_xy if prev_xy is not None else np.nan)
        if probe is None and np.isfinite(cur[:, 0]).sum() >= 4:
            lv = gray_levels(img, polarity=pol)
            if lv is not None:
                levels = (float(lv.background), float(lv.foreground))
                # a target of little more contrast than the extraction's gate: the gray-level
                # histogram's modes (of a 16-bit image, sampled, in bins of 16) read each frame's
                # contrast a gray level or two either side of it, and frames the target is in
                # would be refused as holding none; once it is found, half its contrast is the gate
                c8 = abs(levels[1] - levels[0]) / gray_scale
                if c8 < 2.0 * opts.min_contrast:
                    low_opts = replace(opts, min_contrast=0.5 * c8)
                vis = np.isfinite(cur[:, 0])
                rad = np.sqrt(np.where(np.isfinite(car[vis]), car[vis], np.nanmedian(car[vis])) / math.pi)
                probe = _PixelProbe(img.shape, cur[vis], rad, levels, pol, ids=np.flatnonzero(vis))
                pf = probe.plate_idx
                cf = np.flatnonzero(probe.circle.ravel())
                p_idx = pf if pf.size <= 20000 else np.sort(rng.choice(pf, 20000, replace=False))
                c_idx = cf if cf.size <= 20000 else np.sort(rng.choice(cf, 20000, replace=False))
        row = {}
        if probe is not None:
            if n % PIXEL_STRIDE in (0, 1):
                row = probe.frame(img, prev_img if n % PIXEL_STRIDE == 0 else None)
            if keep_rows and n % PIXEL_STRIDE in (0, PIXEL_STRIDE - 1) and probe.rows.size:
                kept_frames.append(n - 1)
                kept_rows.append(img[probe.rows].copy())
            if len(stack_p) < noise_frames:
                stack_p.append(img.ravel()[p_idx].astype(np.float32))
                stack_c.append(img.ravel()[c_idx].astype(np.float32))
            prev_img = img
        pix_rows.append(row)
        ts.append(float(t))
        xys.append(cur)
        areas.append(car)
    if n == 0:
        raise RecordingError("no images in the recording")
    xy = np.array(xys)
    area = np.array(areas)
    with_target = np.isfinite(xy[:, :, 0]).sum(1) >= 4
    seen = np.isfinite(xy[with_target][:, :, 0]).mean(0) > 0.5 if with_target.any() else np.zeros(xy.shape[1], bool)
    if seen.sum() < 4:
        raise RecordingError(f"the target was identified in too few frames ({int(np.isfinite(xy[:, :, 0]).any(1).sum())} "
                             f"of {n}); check --target and --polarity")
    ids = np.flatnonzero(seen)
    xy, area = xy[:, ids], area[:, ids]
    ref = np.nanmedian(xy, axis=0)
    excursion = np.nanmedian(np.nanmax(np.linalg.norm(xy - ref, axis=2), axis=0))
    moving = bool(excursion > 2.0 or with_target.mean() < 0.5)
    t = np.array(ts)
    t = t - t[0]
    pix = {k: np.array([r.get(k, np.nan) for r in pix_rows]) for k in PIXEL_STATS}
    fuzz = None
    plate_rows = None
    if probe is not None and probe.idx_h is not None:
        fuzz = {}
        for key in ("h", "v"):
            a = np.full((n, target.count), np.nan)
            for k, r in enumerate(pix_rows):
                if f"fuzz_{key}" in r:
                    a[k, probe.edge_ids] = r[f"fuzz_{key}"]
            fuzz[key] = a[:, ids]
    if probe is not None and kept_rows:
        plate_rows = {"rows": probe.rows.copy(), "mask": probe.plate[probe.rows].copy(),
                      "frames": np.array(kept_frames), "data": np.array(kept_rows)}
    noise = None
    if not moving and len(stack_p) >= 3:
        noise = _noise_measurement(np.array(stack_p), np.array(stack_c), 255.0 if gray_scale == 1.0 else 65535.0)
    else:
        pix = {k: np.full(n, np.nan) for k in PIXEL_STATS}
        fuzz, plate_rows = None, None
    rad = np.sqrt(np.nanmedian(area, axis=0) / math.pi)
    jpeg = None
    if jpeg_frames:
        from vps_centroid.sim.effects.compression import jpeg_ghost
        jpeg = jpeg_ghost(jpeg_frames)
    return Observations(t, xy, area, ids, ref, rad, pix, (shape[1], shape[0]), noise, moving, estimator, levels,
                        fuzz, plate_rows, gray_scale, jpeg)
