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

from dataclasses import dataclass

import cv2
import numpy as np

from .errors import ParameterError
from .extract import ExtractOptions, Features, _candidates, _cut, _histogram, _levels_from_histogram, _measure, extract
from .image import to_gray

__all__ = ["FeatureTracker", "TrackOptions"]


@dataclass(frozen=True)
class TrackOptions:
    """How :class:`FeatureTracker` tracks.

    Attributes
    ----------
    full_every : int
        Frames between forced full searches (1: every frame is a full search, i.e. no
        tracking; the safety net that finds circles coming into view).
    motion_px : int
        How far (px) a circle may move beyond its predicted position before it is lost
        and the frame gets a full search.
    """

    full_every: int = 30
    motion_px: int = 4

    def __post_init__(self):
        for name, lo in (("full_every", 1), ("motion_px", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo or v > 100_000:
                raise ParameterError(f"{name} must be a whole number in [{lo}, 100000], got {v!r}")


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
        self._base = None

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
            if self._since >= self.track.full_every:
                why = f"every {self.track.full_every} frames"
            else:
                feats, why = self._tracked(gray)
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

    def _cores(self, pred: np.ndarray) -> np.ndarray:
        """(k, 4) x0, y0, x1, y1 (exclusive) of each circle's predicted box grown by motion_px."""
        half = self._half + self.track.motion_px
        return np.concatenate([np.floor(pred - half), np.ceil(pred + half) + 1], axis=1).astype(np.int64)

    def _tracked(self, gray: np.ndarray):
        """(Features, "") from the windows, or (None, why a full search is needed)."""
        centre, vel, hh, ww, shape, polarity, m = self._state
        opts = self.options
        if gray.shape != shape or not gray.flags.c_contiguous:
            return None, "image size or layout changed"
        h_img, w_img = shape
        pred = centre if vel is None else centre + vel
        x0 = np.rint(pred[:, 0] - 0.5 * (ww - 1)).astype(np.int64)
        y0 = np.rint(pred[:, 1] - 0.5 * (hh - 1)).astype(np.int64)
        if (x0 < 1).any() or (y0 < 1).any() or (x0 + ww > w_img - 1).any() or (y0 + hh > h_img - 1).any():
            return None, "a window reaches the image border"
        k = len(x0)
        # each window sees its neighbours' blobs too where windows overlap: those pixels (the
        # neighbours' predicted boxes grown by motion_px, outside this circle's own) are left
        # out of the search for this window's one blob (each neighbour's own window sees them)
        core = self._cores(pred)
        a0 = np.maximum(core[None, :, 0] - x0[:, None], 0)         # (k, j) in window k's coordinates
        a1 = np.minimum(core[None, :, 2] - x0[:, None], ww)
        b0 = np.maximum(core[None, :, 1] - y0[:, None], 0)
        b1 = np.minimum(core[None, :, 3] - y0[:, None], hh)
        meets = (a1 > a0) & (b1 > b0)
        np.fill_diagonal(meets, False)
        # the frame's levels exactly as extract finds them
        levels = _levels_from_histogram(*_histogram(gray), polarity)
        if levels is None:
            return None, "image is uniform"
        scale = 1.0 if gray.dtype == np.uint8 else 257.0
        if abs(levels.foreground - levels.background) < opts.min_contrast * scale:
            return None, "no contrast"
        t = levels.threshold if opts.threshold == "auto" else float(opts.threshold)
        bright = polarity == "bright"
        # windows stacked into one image, a blank row between them (one gather)
        step = hh + 1
        if self._base is None or self._base[0] != (step, ww, w_img):
            base = (np.arange(step)[:, None] * w_img + np.arange(ww)[None, :]).astype(np.intp)
            self._base = ((step, ww, w_img), base)
        tall = gray.ravel().take(self._base[1][None] + (y0 * w_img + x0)[:, None, None])
        binary = _cut(tall.reshape(k * step, ww), t, bright)
        binary[hh::step] = 0
        if meets.any():
            b3 = binary.reshape(k, step, ww)
            ox0 = np.clip(core[:, 0] - x0, 0, ww)
            ox1 = np.clip(core[:, 2] - x0, 0, ww)
            oy0 = np.clip(core[:, 1] - y0, 0, hh)
            oy1 = np.clip(core[:, 3] - y0, 0, hh)
            rows_k = np.nonzero(meets.any(axis=1))[0].tolist()
            saved = [b3[i, oy0[i]:oy1[i], ox0[i]:ox1[i]].copy() for i in rows_k]
            for i, j in zip(*(v.tolist() for v in np.nonzero(meets))):
                b3[i, b0[i, j]:b1[i, j], a0[i, j]:a1[i, j]] = 0
            for i, sv in zip(rows_k, saved):
                b3[i, oy0[i]:oy1[i], ox0[i]:ox1[i]] = sv
        contours, hier = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None, "lost: no blob in the windows"
        hier = hier[0]
        outer = np.nonzero(hier[:, 3] < 0)[0]
        if len(outer) != k:
            return None, f"lost: {len(outer)} blobs in {k} windows"
        rects = np.array([cv2.boundingRect(contours[n]) for n in outer], np.int64).reshape(-1, 4)
        win = rects[:, 1] // step
        top = rects[:, 1] - win * step
        if (np.bincount(win, minlength=k) != 1).any():
            return None, "lost: a window without its one blob"
        if ((rects[:, 0] == 0) | (top == 0) | (rects[:, 0] + rects[:, 2] >= ww)
                | (top + rects[:, 3] >= hh)).any():
            return None, "lost: a blob reaches its window's edge (moved beyond it)"
        holes = np.zeros(len(contours))
        for n in np.nonzero(hier[:, 3] >= 0)[0]:
            holes[hier[n, 3]] += cv2.contourArea(contours[n])
        offs = np.stack([x0[win], y0[win] - win * step], axis=1).astype(np.int32)
        img_contours = [contours[n] + offs[j] for j, n in enumerate(outer)]
        rejected = {"area": 0, "border": 0, "shape": 0}
        keep, all_rects, roundish = _candidates(img_contours, w_img, h_img, opts, rejected)
        if len(keep) != k:
            return None, "lost: a blob failed the area/shape filters"

        def window(ya, yb, xa, xb):
            return _cut(np.ascontiguousarray(gray[ya:yb, xa:xb]), t, bright)

        feats = _measure(gray, window, img_contours, holes[outer], keep, all_rects, roundish, opts, polarity,
                         levels, None, rejected)
        if len(feats) != k:
            return None, "lost: a blob failed the shape filters"
        # this frame's windows -> next frame's, with each circle's velocity
        new_c = feats.bbox[:, :2] + 0.5 * (feats.bbox[:, 2:] - 1)
        j = np.argmin(np.abs(new_c[:, None, 0] - (x0[None, :] + 0.5 * (ww - 1)))
                      + np.abs(new_c[:, None, 1] - (y0[None, :] + 0.5 * (hh - 1))), axis=1)
        vel = new_c - centre[j]
        self._state = (new_c, vel, hh, ww, shape, polarity, m)
        return feats, ""

