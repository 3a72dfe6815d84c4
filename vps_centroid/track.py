"""Tracking: measure the circles of the last frame in windows, search the image only when needed.

One implementation, used live (:mod:`vps_centroid.ros.centroid_node`) and offline
(:mod:`vps_analysis.series`). :class:`FeatureTracker` gives, frame by frame, what
:func:`vps_centroid.extract.extract` gives, at a cost that grows with the number of circles
and the window size instead of the number of pixels:

* a **full search** (``extract``) on the first frame, when a circle is lost (its window
  holds no blob, more than one, or a blob touching the window's edge: it moved beyond the
  window), when the caller asks (a pose check failed), after a full search whose blobs
  cannot be tracked (see below), and every ``full_every`` frames as a safety net (new
  circles coming into view are found then);
* otherwise a **tracked** frame: each circle is looked for in a window around its position
  predicted from the last two frames (constant velocity); the window is the circle's
  bounding box grown by ``2 margin + 1`` px (the reach of ``extract``'s neighbour rules)
  plus ``motion_px``. The frame's gray levels come from the image's histogram exactly as in
  ``extract`` (a subsampled ``cv2.calcHist``: the one step that sees the whole image), the
  blobs are cut at the same threshold and their outlines traced by ``cv2.findContours`` on
  the windows stacked into one small image; the shape filters, windows, masks and the
  estimator are then ``extract``'s own code (``extract._measure``), so a tracked frame's
  centroids are ``extract``'s to the last bit whenever every window holds exactly its one
  blob and nothing else.

Frames are not tracked (every frame is a full search) when the full search cut some blob at
its own levels (uneven light, a dark floor: ``Features.local_levels``), with
``polarity="auto"``, or when windows would overlap each other or the image border. Whether
the image's own levels still fit every blob (``extract``'s fast-path test on tiles of the
image) is checked at every full search only: light that changes locally between two full
searches is seen at the next one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from . import _kernels, _track_kernels
from .errors import ParameterError
from .extract import (
    _ROUND,
    ExtractOptions,
    Features,
    GrayLevels,
    _cut,
    _measure,
    extract,
)
from .image import to_gray

__all__ = ["FeatureTracker", "TrackOptions"]


@dataclass(frozen=True)
class TrackOptions:
    """How :class:`FeatureTracker` tracks.

    Attributes
    ----------
    full_every : int
        The safety net that finds circles coming into view: every part of the image is
        searched at least once in this many frames (1: every frame is a full search, i.e.
        no tracking).
    motion_px : int
        How far (px) a circle may move beyond its predicted position before it is lost
        and the frame gets a full search.
    spread : bool
        How the safety net searches: True (default), one horizontal strip of the image per
        tracked frame (1/full_every of its height, overlapping the next by twice the largest
        circle), so that no frame pays for a full search while tracking holds; a strip that
        holds a new candidate circle, or whose tiles' gray levels no longer fit the image's,
        makes that frame a full search. False: a full search every ``full_every`` frames.
    """

    full_every: int = 30
    motion_px: int = 4
    spread: bool = True

    def __post_init__(self):
        for name, lo in (("full_every", 1), ("motion_px", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo or v > 100_000:
                raise ParameterError(f"{name} must be a whole number in [{lo}, 100000], got {v!r}")
        if not isinstance(self.spread, (bool, np.bool_)):
            raise ParameterError(f"spread must be True or False, got {self.spread!r}")


class FeatureTracker:
    """``extract`` for a stream of frames, tracked (module docstring).

    Attributes
    ----------
    last_full : bool
        Whether the last frame was a full search.
    last_reason : str
        Why it was (``first frame``, ``lost: ...``, ``every N``, ``requested``, ...), or "".
    full_searches, tracked_frames : int
        Counters since construction.
    """

    def __init__(self, options: ExtractOptions | None = None, track: TrackOptions | None = None):
        self.options = options or ExtractOptions()
        self.track = track or TrackOptions()
        self.full_searches = 0
        self.tracked_frames = 0
        self.last_full = True
        self.last_reason = ""
        self._state = None
        self._since = 0
        self._want_full = "first frame"
        self._strip = 0
        self._pts = None                # the tracked outlines' points (_track_kernels.window_blobs)
        _kernels.warm_up()
        _track_kernels.warm_up()          # compiled (or loaded) now, not on the first frame

    def reset(self, why: str = "requested") -> None:
        """Make the next frame a full search."""
        self._state = None
        self._want_full = why

    def update(self, image) -> Features:
        """The features of one frame (``extract``'s result, found by tracking when it can)."""
        gray = to_gray(image)
        feats = None
        why = self._want_full
        if self._state is not None and not why:
            if self.track.full_every == 1:
                why = "every frame (full_every 1)"
            elif self._since >= self.track.full_every and not self.track.spread:
                why = f"every {self.track.full_every} frames"
            else:
                feats, why = self._tracked(gray)
                if feats is not None and self.track.spread:
                    why = self._sweep(gray, feats)
                    if why:
                        feats = None
        if feats is None:
            feats = extract(gray, self.options)
            self.full_searches += 1
            self.last_full, self.last_reason = True, why or "full search"
            self._since = 1
            self._anchor(gray, feats, None)
        else:
            self.tracked_frames += 1
            self.last_full, self.last_reason = False, ""
            self._since += 1
        self._want_full = ""
        return feats

    # ---- internals -----------------------------------------------------------------------
    def _anchor(self, gray: np.ndarray, feats: Features, prev_xy) -> None:
        """Windows for the next frame from this frame's features (None state: not trackable)."""
        opts = self.options
        self._state = None
        if (len(feats) == 0 or opts.polarity == "auto" or np.any(feats.local_levels)
                or not gray.flags.c_contiguous):
            return
        m = 0 if opts.estimator == "binary" else int(opts.margin_px)
        reach = 2 * m + 1 + int(self.track.motion_px)
        bb = np.asarray(feats.bbox, np.int64)
        hh = int(bb[:, 3].max()) + 2 * reach
        ww = int(bb[:, 2].max()) + 2 * reach
        centre = bb[:, :2] + 0.5 * (bb[:, 2:] - 1)
        self._half = 0.5 * (bb[:, 2:].max(axis=0) - 1)           # (x, y) half size of the largest box
        self._state = (centre, prev_xy, hh, ww, gray.shape, feats.polarity, m)
        self._strip = 0
        n_pts = len(bb) * 8 * (hh + ww)                          # outline points: far more than a circle's
        if self._pts is None or len(self._pts) < n_pts:
            self._pts = np.empty((n_pts, 2), np.int32)

    def _sweep(self, gray: np.ndarray, feats: Features) -> str:
        """This frame's strip of the safety-net search: "" when it holds nothing new, else
        why the frame needs a full search (a blob that is none of the tracked circles and
        passes extract's candidate filters, or tiles whose levels no longer fit the image's)."""
        opts = self.options
        h_img, w_img = gray.shape
        n = int(self.track.full_every)
        s = self._strip % n
        self._strip += 1
        band = -(-h_img // n)
        bb = np.asarray(feats.bbox, np.int64)
        over = 2 * int(bb[:, 3].max()) + 2
        ya, yb = s * band, min(h_img, s * band + band + over)
        if ya >= h_img:
            return ""
        t, bright, levels = self._frame
        if opts.threshold == "auto":
            # this frame's share of the tracked circles (all in full_every frames): still lit
            # like the image, by extract's own rule for re-cutting a blob at its own levels
            k = len(bb)
            for i in range(s * k // n, (s + 1) * k // n):
                why = _own_levels(gray, bb[i], t, bright, levels)
                if why:
                    return why
        # the strip cut at the threshold, the tracked blobs (their boxes grown by a pixel) blanked:
        # they are not new
        binary = _kernels.cut_strip(gray, ya, yb, math.ceil(t) if bright else math.floor(t), bright, bb)
        if not binary.any():                  # nothing past the threshold but the tracked blobs
            return ""
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return ""
        lines = _Outlines(contours)
        rects = lines.rects.copy()
        rects[:, 1] += ya
        # a blob cut by the strip's edge is whole in the next or the last strip (the overlap)
        cut = ((rects[:, 1] == ya) & (ya > 0)) | ((rects[:, 1] + rects[:, 3] == yb) & (yb < h_img))
        keep, _ = _candidates_of(rects, lines.areas, lines.lengths, w_img, h_img, opts, dict.fromkeys(
            ("area", "border", "shape"), 0))
        new = [int(k) for k in keep if not cut[k]]
        if new:
            x, y, w, hgt = rects[new[0]].tolist()
            return f"new blob in view at x {x}-{x + w - 1}, y {y}-{y + hgt - 1} (strip {s + 1} of {n})"
        return ""

    def _tracked(self, gray: np.ndarray):
        """(Features, "") from the windows, or (None, why a full search is needed)."""
        centre, vel, hh, ww, shape, polarity, m = self._state
        opts = self.options
        if gray.shape != shape or not gray.flags.c_contiguous:
            return None, "image size or layout changed"
        h_img, w_img = shape
        pred = centre if vel is None else centre + vel
        half = self._half + self.track.motion_px
        x0, y0, core, inside = _track_kernels.place_windows(pred, hh, ww, float(half[0]), float(half[1]), w_img,
                                                            h_img)
        if not inside:
            return None, "a window reaches the image border"
        k = len(x0)
        # the frame's levels exactly as extract finds them (extract._levels_from_histogram of
        # extract._histogram, compiled: _track_kernels.frame_levels)
        bright = polarity == "bright"
        ok, bg, fg, thr = _track_kernels.frame_levels(gray, bright)
        if not ok:
            return None, "image is uniform"
        levels = GrayLevels(background=bg, foreground=fg, threshold=thr)
        scale = 1.0 if gray.dtype == np.uint8 else 257.0
        if abs(levels.foreground - levels.background) < opts.min_contrast * scale:
            return None, "no contrast"
        t = levels.threshold if opts.threshold == "auto" else float(opts.threshold)
        # Integer images: v >= t <=> v >= ceil(t); v <= t <=> v <= floor(t) (extract._cut).
        tv = math.ceil(t) if bright else math.floor(t)
        blobs = _window_blobs(gray, x0, y0, hh, ww, tv, bright, core, opts, self._pts)
        if blobs is None:                          # a blob with a hole: OpenCV's outlines measure it
            blobs = _window_blobs_cv(gray, x0, y0, hh, ww, tv, bright, core, opts)
        if isinstance(blobs, str):
            return None, blobs
        img, holes, rects, roundish = blobs
        keep = list(range(k))
        rejected = {"area": 0, "border": 0, "shape": 0}

        def window(ya, yb, xa, xb):
            return _cut(np.ascontiguousarray(gray[ya:yb, xa:xb]), t, bright)

        feats = _measure(gray, window, img, holes, keep, rects, roundish, opts, polarity, levels, None, rejected)
        if len(feats) != k:
            return None, "lost: a blob failed the shape filters"
        # this frame's windows -> next frame's, with each circle's velocity (its window: the
        # nearest; _track_kernels.follow)
        new_c, vel = _track_kernels.follow(feats.bbox, x0, y0, hh, ww, centre)
        self._state = (new_c, vel, hh, ww, shape, polarity, m)
        self._frame = (t, bright, levels)
        return feats, ""



def _window_blobs(gray, x0, y0, hh: int, ww: int, tv: int, bright: bool, core, opts: ExtractOptions, pts):
    """The one blob in each tracked window, compiled (``_track_kernels.window_blobs``: the same
    outlines as :func:`_window_blobs_cv`, point for point): (outlines in image px, hole areas,
    boxes, roundish), why a circle is lost (str), or None for a blob with a hole (the caller
    takes the OpenCV path, which measures the hole)."""
    k = len(x0)
    status, count, rects, areas, lengths, roundish, lens = _track_kernels.window_blobs(
        gray, x0, y0, hh, ww, tv, bright, core, float(opts.min_area_px), float(opts.max_area_px),
        float(opts.min_circularity), _ROUND, bool(opts.reject_border), pts)
    if status == _track_kernels.OK:
        # in cv2.findContours' order: the last window's outline first
        ends = np.cumsum(lens)[::-1]
        return _Points(pts, ends - lens[::-1], ends), np.zeros(k), rects[::-1], roundish[::-1].tolist()
    if status == _track_kernels.FALLBACK:
        return None
    return _lost(status, count, k)


def _lost(status: int, count: int, k: int) -> str:
    """The reason for a lost circle, by ``_track_kernels``' status code."""
    return {_track_kernels.NO_BLOB: "lost: no blob in the windows",
            _track_kernels.COUNT: f"lost: {count} blobs in {k} windows",
            _track_kernels.WINDOW: "lost: a window without its one blob",
            _track_kernels.EDGE: "lost: a blob reaches its window's edge (moved beyond it)",
            _track_kernels.FILTER: "lost: a blob failed the area/shape filters"}[status]


def _window_blobs_cv(gray, x0, y0, hh: int, ww: int, tv: int, bright: bool, core, opts: ExtractOptions):
    """:func:`_window_blobs` by OpenCV: ``cv2.findContours`` on the windows stacked into one
    image, a blank row between them, cut at the threshold; each window sees its neighbours'
    blobs too where windows overlap: those pixels (the neighbours' predicted boxes grown by
    motion_px, outside this circle's own) are left out of the search for this window's one
    blob (each neighbour's own window sees them)."""
    k = len(x0)
    h_img, w_img = gray.shape
    step = hh + 1
    binary = _kernels.cut_windows(gray, x0, y0, hh, ww, tv, bright, core)
    contours, hier = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return _lost(_track_kernels.NO_BLOB, 0, k)
    hier = hier[0]
    outer = np.nonzero(hier[:, 3] < 0)[0]
    if len(outer) != k:
        return _lost(_track_kernels.COUNT, len(outer), k)
    # every outline's box, area and length at once, from the outlines' points end to end
    # (OpenCV's boundingRect, contourArea and arcLength to the last bit: module _Outlines)
    lines = _Outlines(contours)
    rects = lines.rects[outer]
    win = rects[:, 1] // step
    top = rects[:, 1] - win * step
    if (np.bincount(win, minlength=k) != 1).any():
        return _lost(_track_kernels.WINDOW, k, k)
    if ((rects[:, 0] == 0) | (top == 0) | (rects[:, 0] + rects[:, 2] >= ww)
            | (top + rects[:, 3] >= hh)).any():
        return _lost(_track_kernels.EDGE, k, k)
    holes = np.zeros(len(contours))
    inner = np.nonzero(hier[:, 3] >= 0)[0]
    if inner.size:
        np.add.at(holes, hier[inner, 3], lines.areas[inner])
    # outlines into image coordinates: each outer outline by its window's offset
    off = np.zeros((len(contours), 2), np.int64)
    off[outer, 0] = x0[win]
    off[outer, 1] = y0[win] - win * step
    img = lines.moved(off, outer)
    rects = rects + np.concatenate([off[outer], np.zeros((k, 2), np.int64)], axis=1)
    keep, roundish = _candidates_of(rects, lines.areas[outer], lines.lengths[outer], w_img, h_img, opts,
                                    dict.fromkeys(("area", "border", "shape"), 0))
    if len(keep) != k:
        return _lost(_track_kernels.FILTER, k, k)
    return img, holes[outer], rects, roundish


class _Points:
    """Outlines end to end (``pts`` (P, 2) int32, outline ``i`` the rows ``starts[i]:ends[i]``):
    outline ``i`` as cv2's (n, 1, 2) int32 array, made when asked for."""

    def __init__(self, pts: np.ndarray, starts: np.ndarray, ends: np.ndarray):
        self.pts, self.starts, self.ends = pts, starts, ends

    def __len__(self) -> int:
        return len(self.starts)

    def __getitem__(self, i):
        return self.pts[self.starts[i]:self.ends[i]].reshape(-1, 1, 2)


class _Outlines:
    """``cv2.findContours``' outlines end to end: per outline its bounding box (x, y, w, h),
    polygon area and closed length, all at once. The same numbers as ``cv2.boundingRect``,
    ``cv2.contourArea`` and ``cv2.arcLength(c, True)`` bit for bit: integer points make the
    box exact, and the area's sums (integer products in float64) too; the steps of an
    unapproximated outline are 1 or sqrt(2) px, which OpenCV takes as float32 square roots
    summed in float64, and sums of those stay exact whatever the order (24-bit values, far
    under float64's 53)."""

    def __init__(self, contours):
        self.contours = contours
        n = np.fromiter(map(len, contours), np.int64, len(contours))
        pts = np.concatenate(contours).reshape(-1, 2)
        self.pts = pts
        self.ends = np.cumsum(n)
        self.starts = self.ends - n
        self.rects, self.areas, self.lengths = _kernels.outlines(pts, n)

    def moved(self, off: np.ndarray, which: np.ndarray) -> "_Moved":
        """The outlines ``which``, each shifted by its ``off`` (x, y): a sequence of int32
        (n, 1, 2) arrays, each made when asked for (``_measure`` looks at few of them)."""
        return _Moved(self, off, which)


class _Moved:
    """``_Outlines.moved``: outline ``i`` is outline ``which[i]`` shifted by its offset."""

    def __init__(self, lines: _Outlines, off: np.ndarray, which: np.ndarray):
        self.lines, self.off, self.which = lines, off.astype(np.int32), np.asarray(which)

    def __len__(self) -> int:
        return len(self.which)

    def __getitem__(self, i):
        n = int(self.which[i])
        a, b = self.lines.starts[n], self.lines.ends[n]
        return (self.lines.pts[a:b] + self.off[n]).reshape(-1, 1, 2)


def _candidates_of(rects, areas, lengths, w_img: int, h_img: int, opts: ExtractOptions, rejected: dict):
    """:func:`vps_centroid.extract._candidates` on outlines given by their boxes, areas and
    lengths (:class:`_Outlines`): the same rules, the same arithmetic, all outlines at once."""
    box = rects[:, 2] * rects[:, 3]
    size_ok = (box >= opts.min_area_px) & (box * 0.5 <= opts.max_area_px)
    border = ((rects[:, 0] == 0) | (rects[:, 1] == 0) | (rects[:, 0] + rects[:, 2] >= w_img)
              | (rects[:, 1] + rects[:, 3] >= h_img)) if opts.reject_border else np.zeros(len(rects), bool)
    a_pix = areas + 0.5 * lengths + 1.0
    circ = 4.0 * math.pi * a_pix / (lengths + math.pi) ** 2
    cand = size_ok & ~border
    bad_area = cand & ((a_pix < opts.min_area_px) | (a_pix > opts.max_area_px))
    bad_shape = cand & ~bad_area & (circ < opts.min_circularity)
    rejected["area"] += int((~size_ok).sum() + bad_area.sum())
    rejected["border"] += int((size_ok & border).sum())
    rejected["shape"] += int(bad_shape.sum())
    keep = np.nonzero(cand & ~bad_area & ~bad_shape)[0]
    return keep.tolist(), (circ[keep] >= _ROUND).tolist()


def _own_levels(gray: np.ndarray, box, t: float, bright: bool, levels) -> str:
    """Why the blob in ``box`` (x, y, w, h) would be cut at its own levels by a full search
    (``extract._recut``'s rule: the median of its pixels one in from its edge, or of the plate
    2-6 px outside it with other blobs left out, differs from the image's level by more than
    10 % of the contrast), or "" when it would not. The medians: ``_kernels.own_levels``."""
    bg, fg, ok = _kernels.own_levels(gray, box, 6, math.ceil(t) if bright else math.floor(t), bright)
    if not ok:
        return ""
    same = 0.1 * abs(levels.foreground - levels.background)
    if abs(bg - levels.background) > same or abs(fg - levels.foreground) > same:
        x, y, bw, bh = (int(v) for v in box)
        return (f"light changed: the circle at x {x}-{x + bw - 1}, y {y}-{y + bh - 1} has its own levels "
                f"(plate {bg:g}, circle {fg:g}; the image's {levels.background:g}, {levels.foreground:g})")
    return ""
