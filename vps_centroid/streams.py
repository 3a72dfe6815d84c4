"""Per-stream helpers of the live node, pure (no rclpy): frames missing from a stream's
stamps, and block averages of identified centroids (``centroid_node``'s
``centroids_averaged``; offline code can run them over a recording's clouds alike).
"""
from __future__ import annotations

import collections
import warnings

import numpy as np

__all__ = ["StampGapCounter", "CentroidAverager", "AveragedCentroids"]


class StampGapCounter:
    """Frames missing from a stream, counted from its header stamps.

    The frame period comes from the last ``window`` positive stamp differences, gaps
    included: each difference divided by its whole number of periods counted from the
    smallest one, and the median of those. A difference of k periods (k >= 1.5 rounded) means
    k - 1 frames never arrived. The differences still in the window are counted with the
    period as it is now, so a stream that loses frames from its start is counted right once
    one whole-period difference arrives (a median of the raw differences, fixed as each one
    came, took a 1080p burst that lost 25 of 50 frames for a half-rate camera and counted
    none). Stamps that repeat or go backwards are counted separately and do not count as
    gaps; a stamp that goes backwards, or forwards by more than ``max_gap_periods`` periods (a
    clock reset, a wrapped or garbage stamp), is a *jump*: counted in ``jumps``, not as
    missing frames, and the count restarts from it.
    """

    def __init__(self, window: int = 31, max_gap_periods: int = 1000):
        self._deltas = collections.deque(maxlen=window)
        self._final = 0            # missing frames of the differences that left the window
        self.last_ns: int | None = None
        self.out_of_order = 0
        self.jumps = 0
        self.max_gap_periods = int(max_gap_periods)

    def _period_ns(self) -> float:
        d = self._deltas                   # <= window values: plain Python beats numpy here
        lo = min(d)
        r = sorted(x / max(1.0, round(x / lo)) for x in d)
        n = len(r)
        return r[n // 2] if n % 2 else 0.5 * (r[n // 2 - 1] + r[n // 2])

    @staticmethod
    def _lost(d: float, period: float) -> int:
        k = round(d / period)
        return k - 1 if d > 1.5 * period and k >= 2 else 0

    @property
    def period_s(self) -> float:
        return self._period_ns() * 1e-9 if self._deltas else float("nan")

    @property
    def missing(self) -> int:
        """Frames that never arrived, so far."""
        if not self._deltas:
            return self._final
        period = self._period_ns()
        return self._final + sum(self._lost(d, period) for d in self._deltas)

    def add(self, stamp_ns: int) -> None:
        """Record one arrival (read :attr:`missing` for the count: it recounts the window)."""
        if self.last_ns is not None:
            d = stamp_ns - self.last_ns
            if d <= 0:
                self.out_of_order += 1
                if self._deltas and -d > self.max_gap_periods * self._period_ns():
                    self.jumps += 1            # far back: a clock reset; count on from here
                    self.last_ns = stamp_ns
                return
            if self._deltas:
                period = self._period_ns()
                if d > self.max_gap_periods * period:
                    self.jumps += 1            # far forward: a wrapped or garbage stamp, not lost frames
                    self.last_ns = stamp_ns
                    return
                if len(self._deltas) == self._deltas.maxlen:
                    self._final += self._lost(self._deltas[0], period)
            self._deltas.append(d)
        self.last_ns = stamp_ns


class AveragedCentroids:
    """One block of averaged centroids (arrays in id order)."""

    def __init__(self, ids, xy, area, xy_corrected, n, std_xy, stamp_ns, frame_id, n_frames):
        self.ids, self.xy, self.area, self.xy_corrected = ids, xy, area, xy_corrected
        self.n, self.std_xy, self.stamp_ns, self.frame_id, self.n_frames = n, std_xy, stamp_ns, frame_id, n_frames


class CentroidAverager:
    """Per-feature averages of centroids over blocks of ``block_size`` frames.

    A block restarts (the frames collected so far are dropped) when told to (the pose
    tracker saw a move) or when the median displacement of the features common with the
    block's first frame exceeds ``move_threshold_px``: an average never straddles a move.
    """

    def __init__(self, block_size: int, move_threshold_px: float):
        self.block_size = int(block_size)
        self.move_threshold_px = float(move_threshold_px)
        self.restarts = 0
        self._frames: list = []

    def __len__(self) -> int:
        return len(self._frames)

    def reset(self) -> None:
        self._frames = []

    def _moved(self, ids, xy) -> bool:
        first_ids, first_xy = self._frames[0][0], self._frames[0][1]
        if len(first_ids) == len(ids) and np.array_equal(first_ids, ids):
            diff = xy - first_xy                  # the same features (the usual frame): no intersection
        else:
            common, a, b = np.intersect1d(first_ids, ids, return_indices=True)
            if len(common) == 0:
                return True
            diff = xy[b] - first_xy[a]
        d = np.sort(np.hypot(diff[:, 0], diff[:, 1]))
        k = len(d) // 2                           # the median, as np.median takes it
        median = d[k] if len(d) % 2 else (d[k - 1] + d[k]) / 2
        return bool(median > self.move_threshold_px)

    def add(self, ids, xy, area, xy_corrected, stamp_ns: int, frame_id: str = "", *, restart: bool = False):
        """Add one frame's identified centroids; returns :class:`AveragedCentroids` when the
        block is full, else None."""
        ids = np.asarray(ids, np.int64)
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        if self._frames and (restart or self._moved(ids, xy)):
            self._frames = []
            self.restarts += 1
        self._frames.append((ids, xy, np.asarray(area, np.float64), np.asarray(xy_corrected, np.float64),
                             int(stamp_ns)))
        if len(self._frames) < self.block_size:
            return None
        frames, self._frames = self._frames, []
        all_ids = np.unique(np.concatenate([f[0] for f in frames]))
        m, k = len(frames), len(all_ids)
        xs = np.full((m, k, 2), np.nan)
        ar = np.full((m, k), np.nan)
        xc = np.full((m, k, 2), np.nan)
        for j, (fi, fxy, fa, fc, _) in enumerate(frames):
            col = np.searchsorted(all_ids, fi)
            xs[j, col], ar[j, col], xc[j, col] = fxy, fa, fc
        n = np.sum(np.isfinite(xs[:, :, 0]), axis=0)
        with warnings.catch_warnings():       # all-NaN columns (x_corrected unknown) give NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(xs, axis=0)
            std = np.nanstd(xs, axis=0, ddof=1)
            area_m = np.nanmean(ar, axis=0)
            corr = np.nanmean(xc, axis=0)
        std[n < 2] = np.nan
        t0 = frames[0][4]
        stamp = t0 + int(round(float(np.mean([f[4] - t0 for f in frames]))))
        return AveragedCentroids(all_ids, mean, area_m, corr, n.astype(np.uint32), std, stamp, frame_id, m)
