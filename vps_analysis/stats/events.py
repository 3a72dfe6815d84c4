"""Step events (VCR/TBC dropouts, camera sag), warm-up trends and long-period drift.

Change points
-------------
D(t) = median(x[t : t+w]) - median(x[t-w : t]) with a window w of ``window_s`` (medians:
robust to jitter spikes). Runs where |D| exceeds ``k`` robust sigmas of D (1.4826 MAD) and
an absolute floor ``min_offset_px`` are change candidates; each is located at the split
that maximises the two-segment mean difference (a CUSUM split) within the run. Two
successive changes of opposite sign and comparable size are a *dropout* (start, duration,
offset); a change not undone is a *shift* (a sagging camera, a bumped target).

Warm-up
-------
An exponential settling ``c + a exp(-t / tau)`` fitted to block means; claimed when the
amplitude is many standard errors from zero and tau is within the record. The settling
time is when the exponential falls below the single-frame jitter std.

References
----------
Seed paper section 3.2.2.4 (y drops about 1 px for about 30 s; x drift with a period of
about 400 groups of 25 images, Fig. 10) and section 3 introduction (x unstable 25-30 min
after switch-on; a pulled cable makes the camera sag).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, optimize

from vps_centroid.errors import ParameterError

from .basic import block_means
from .timebase import fill_gaps

__all__ = ["StepEvent", "Shift", "Warmup", "Drift", "find_steps", "warmup", "drift"]


@dataclass(frozen=True)
class StepEvent:
    """An interval where the series left its level and came back (a dropout).

    start_s, duration_s in seconds from the first frame; offset_px = level inside minus
    level around (negative: a drop).
    """

    axis: str
    start_s: float
    duration_s: float
    offset_px: float

    def to_dict(self) -> dict:
        return {"axis": self.axis, "start_s": self.start_s, "duration_s": self.duration_s,
                "offset_px": self.offset_px}


@dataclass(frozen=True)
class Shift:
    """A sudden lasting change of level (camera sag, bumped target): time (s), offset (px)."""

    axis: str
    time_s: float
    offset_px: float

    def to_dict(self) -> dict:
        return {"axis": self.axis, "time_s": self.time_s, "offset_px": self.offset_px}


def _rolling_median_diff(y: np.ndarray, w: int) -> np.ndarray:
    """D(t) = median(y[t:t+w]) - median(y[t-w:t]), 0 where a window does not fit (w odd)."""
    n = y.size
    if w % 2 == 0:
        raise ParameterError(f"median window must be odd, got {w}")
    med = ndimage.median_filter(y, size=w, mode="nearest", origin=-(w // 2))
    # med[t] = median(y[t : t + w]) (window starting at t)
    d = np.zeros(n)
    if n >= 2 * w:
        d[w:n - w + 1] = med[w:n - w + 1] - med[0:n - 2 * w + 1]
    return d


def _best_split(y: np.ndarray, lo: int, hi: int, w: int) -> int:
    """Index in [lo, hi] that best splits y[lo-w:hi+w] into two constant levels."""
    a, b = max(lo - w, 0), min(hi + w, y.size)
    seg = y[a:b]
    c = np.cumsum(seg)
    n = seg.size
    k = np.arange(1, n)
    left = c[:-1] / k
    right = (c[-1] - c[:-1]) / (n - k)
    stat = np.abs(left - right) * np.sqrt(k * (n - k) / n)
    lo_k, hi_k = max(lo - a, 1), min(hi - a, n - 1)
    j = lo_k + int(np.argmax(stat[lo_k - 1:hi_k]))
    return a + j


def find_steps(series, *, rate_hz: float, axis: str = "x", window_s: float = 5.0,
               k_sigma: float = 8.0, min_offset_px: float = 0.05,
               max_dropout_s: float = 600.0) -> tuple[tuple, tuple]:
    """Dropouts and shifts in one regular-grid series.

    Parameters
    ----------
    series : (N,) float, px (NaN slots interpolated)
    rate_hz : float, frame rate
    window_s : float, median window each side of a change (s)
    k_sigma : float, threshold in robust sigmas of D
    min_offset_px : float, smallest step reported (px)
    max_dropout_s : float, longest excursion still called a dropout (else two shifts)

    Returns
    -------
    (dropouts, shifts): tuple of StepEvent, tuple of Shift
    """
    if not rate_hz > 0:
        raise ParameterError(f"rate_hz must be > 0, got {rate_hz!r}")
    y, _ = fill_gaps(series)
    n = y.size
    w = max(int(round(window_s * rate_hz)), 3)
    if n < 4 * w:
        w = max(n // 4, 2)
    w |= 1
    if n < 8:
        return (), ()
    d = _rolling_median_diff(y, w)
    core = d[w:n - w + 1]
    if core.size == 0:
        return (), ()
    sig = 1.4826 * float(np.median(np.abs(core - np.median(core))))
    thr = max(k_sigma * sig, min_offset_px)
    hot = np.abs(d) > thr
    lab, nlab = ndimage.label(hot)
    changes = []  # (index, signed step)
    for j in range(1, nlab + 1):
        idx = np.flatnonzero(lab == j)
        s = _best_split(y, int(idx[0]), int(idx[-1]), w)
        lvl_before = float(np.median(y[max(s - w, 0):s]))
        lvl_after = float(np.median(y[s:min(s + w, n)]))
        changes.append((s, lvl_after - lvl_before))
    # merge changes closer than w (one physical edge found twice)
    merged = []
    for s, st in changes:
        if merged and s - merged[-1][0] < w and np.sign(st) == np.sign(merged[-1][1]):
            continue
        merged.append((s, st))
    dropouts, shifts = [], []
    i = 0
    while i < len(merged):
        s, st = merged[i]
        if i + 1 < len(merged):
            s2, st2 = merged[i + 1]
            dur = (s2 - s) / rate_hz
            if np.sign(st2) != np.sign(st) and 0.5 < abs(st2 / st) < 2.0 and dur <= max_dropout_s:
                inside = y[s:s2]
                around = np.concatenate([y[max(s - w, 0):s], y[s2:min(s2 + w, n)]])
                dropouts.append(StepEvent(axis, float(s / rate_hz), float(dur),
                                          float(np.median(inside) - np.median(around))))
                i += 2
                continue
        shifts.append(Shift(axis, float(s / rate_hz), float(st)))
        i += 1
    return tuple(dropouts), tuple(shifts)


@dataclass(frozen=True)
class Warmup:
    """Exponential settling at the start of a record.

    Attributes
    ----------
    detected : bool
    amplitude_px : float, a (initial offset from the settled level)
    tau_s : float, time constant
    settling_s : float, time until |a| exp(-t/tau) < jitter std (0 when not detected)
    z : float, |a| / standard error
    """

    detected: bool
    amplitude_px: float
    tau_s: float
    settling_s: float
    z: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def warmup(series, *, rate_hz: float, jitter_px: float | None = None, z_min: float = 6.0,
           n_blocks: int = 200) -> Warmup:
    """Fit ``c + a exp(-t/tau)`` to block means and say whether the start is settling.

    Parameters
    ----------
    series : (N,) float, px
    rate_hz : float
    jitter_px : float, single-frame std used for the settling time (default: the robust
        std of the last half's first differences / sqrt 2)
    z_min : float, |a|/se above which a settling is claimed
    """
    y, _ = fill_gaps(series)
    n = y.size
    none = Warmup(False, 0.0, float("nan"), 0.0, 0.0)
    if n < 50:
        return none
    m = max(n // n_blocks, 1)
    bm = block_means(y, m)
    t = (np.arange(bm.size) + 0.5) * m / rate_hz
    T = n / rate_hz
    if jitter_px is None:
        dd = np.diff(y[n // 2:])
        jitter_px = 1.4826 * float(np.median(np.abs(dd - np.median(dd)))) / np.sqrt(2)
    c0 = float(np.median(bm[bm.size // 2:]))
    a0 = float(bm[:max(bm.size // 20, 1)].mean() - c0)
    if a0 == 0:
        return none
    best = None
    for tau0 in (T / 20, T / 8, T / 3):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optimize.OptimizeWarning)
                p, cov = optimize.curve_fit(lambda t, c, a, tau: c + a * np.exp(-t / tau), t, bm,
                                            p0=(c0, a0, tau0),
                                            bounds=([-np.inf, -np.inf, T / 200], [np.inf, np.inf, T]))
        except (RuntimeError, ValueError):
            continue
        res = float(np.sum((bm - (p[0] + p[1] * np.exp(-t / p[2]))) ** 2))
        if best is None or res < best[0]:
            best = (res, p, cov)
    if best is None:
        return none
    _, p, cov = best
    se = float(np.sqrt(cov[1, 1])) if np.isfinite(cov[1, 1]) and cov[1, 1] > 0 else np.inf
    z = abs(p[1]) / se
    tau = float(p[2])
    det = bool(z > z_min and tau < T / 2.5 and abs(p[1]) > 2 * jitter_px / np.sqrt(m))
    settle = float(tau * np.log(abs(p[1]) / jitter_px)) if det and abs(p[1]) > jitter_px else 0.0
    return Warmup(det, float(p[1]), tau, max(settle, 0.0), float(z))


@dataclass(frozen=True)
class Drift:
    """Long-period behaviour of a series (Fig. 10).

    Attributes
    ----------
    block_size : int, frames per block
    block_t_s : (B,) float, block centre time (s from the first frame)
    block_mean_px : (B,) float
    peak_to_peak_px : float, of the block means
    std_block_px : float
    slope_px_per_min : float, linear trend
    slope_se_px_per_min : float, standard error of the slope (from the block means'
        scatter about the line, inflated for their lag-1 correlation)
    """

    block_size: int
    block_t_s: np.ndarray
    block_mean_px: np.ndarray
    peak_to_peak_px: float
    std_block_px: float
    slope_px_per_min: float
    slope_se_px_per_min: float

    @property
    def slope_significant(self) -> bool:
        return bool(abs(self.slope_px_per_min) > 3 * self.slope_se_px_per_min)

    def to_dict(self) -> dict:
        return {"block_size": self.block_size, "peak_to_peak_px": self.peak_to_peak_px,
                "std_block_px": self.std_block_px, "slope_px_per_min": self.slope_px_per_min,
                "slope_se_px_per_min": self.slope_se_px_per_min,
                "slope_significant": self.slope_significant}


def drift(series, *, rate_hz: float, block_size: int | None = None) -> Drift:
    """Block-averaged series (default block: 25 frames as Fig. 10, or N/1000 if larger,
    or N/10 if smaller) with its spread and linear trend (NaN with fewer than 10 blocks)."""
    v = np.asarray(series, float)
    n = v.size
    m = int(block_size or max(25, n // 1000))
    m = max(1, min(m, max(n // 10, 1)))  # at least 10 blocks for a trend
    bm = block_means(v, m)
    t = (np.arange(bm.size) + 0.5) * m / rate_hz
    ok = np.isfinite(bm)
    bm_ok, t_ok = bm[ok], t[ok]
    if bm_ok.size < 10:
        return Drift(m, t, bm, float("nan"), float("nan"), float("nan"), float("nan"))
    tm = t_ok / 60.0
    A = np.column_stack([np.ones_like(tm), tm - tm.mean()])
    coef, *_ = np.linalg.lstsq(A, bm_ok, rcond=None)
    r = bm_ok - A @ coef
    s2 = float(r @ r) / max(bm_ok.size - 2, 1)
    rho = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if r.size > 3 and np.std(r) > 0 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    se = np.sqrt(s2 / np.sum((tm - tm.mean()) ** 2) * (1 + rho) / (1 - rho))
    return Drift(m, t, bm, float(np.ptp(bm_ok)), float(np.std(bm_ok, ddof=1)), float(coef[1]),
                 float(se))
