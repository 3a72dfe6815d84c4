"""Dominant period of a centroid series: periodogram peak, refined below one bin, claimed
only when significant against a red-noise background after accounting for every
frequency tried.

Method
------
1. Hann-windowed periodogram of the mean-removed series (scipy), bins k = 1 .. (N-1)/2
   (the window keeps a drift of 2-3 cycles from leaking over the whole low band).
2. Background: white + AR(1) spectrum ``w + a / (1 + phi^2 - 2 phi cos 2 pi f)`` fitted by
   Whittle likelihood on log-grouped bins, refitted with candidate peaks masked, its
   correlation time capped at N/50 frames (slower structure is drift, reported, not noise
   absorbed); then the larger of that and a local running median (a smoothed
   periodogram, bias-corrected by 1/ln 2). Correlated noise such as board-driven sync
   (AR(1)-like) is background, not a period.
3. Under no period, ratio = P / background ~ Exp(1) in each bin. With K bins searched
   (periods from N/2 down to 2 frames), the family-wise p-value of the largest ratio R is
   1 - (1 - exp(-R))^K (Fisher/Bonferroni-exact for independent bins). A period is
   claimed when p < ``alpha`` (default 0.001).
4. Refinement: the frequency that maximises the least-squares fit of
   ``c + a cos 2 pi f t + b sin 2 pi f t`` within +-1 bin of the peak (sub-bin accuracy even
   with 2-3 cycles in the record); its amplitude is sqrt(a^2 + b^2) (peak, px).

References
----------
Seed paper section 3.2.2 (periods of about 75 and 150 images, about 10,000 frames on the
VCR); Fisher (1929) g test; Whittle (1953); Vaughan (2005) A&A 431, 391 (red-noise
background for periodogram peaks).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, optimize, signal

from vps_centroid.errors import ParameterError

from .timebase import fill_gaps

__all__ = ["Periodogram", "PeriodResult", "dominant_period", "dominant_period_columns", "periodogram",
           "sine_fit"]


@dataclass(frozen=True)
class Periodogram:
    """One-sided periodogram with its background.

    Attributes
    ----------
    freq_per_frame : (K,) float, cycles per frame
    power : (K,) float, px^2 per (cycle/frame)
    background : (K,) float, same unit
    """

    freq_per_frame: np.ndarray
    power: np.ndarray
    background: np.ndarray

    @property
    def ratio(self) -> np.ndarray:
        return self.power / self.background


@dataclass(frozen=True)
class PeriodResult:
    """The dominant period and whether it is significant.

    Attributes
    ----------
    significant : bool
    period_frames, period_s : float or None (None unless significant)
    candidate_period_frames : float, the largest peak whatever its significance
    amplitude_px : float, peak amplitude of the fitted sine at the candidate
    ratio : float, peak power over background
    p_value : float, family-wise (all K frequencies tried)
    n_frequencies : int, K
    alpha : float
    others : tuple of (period_frames, p_value), further significant peaks away from the
        dominant one (harmonics included)
    filled_frames : int
    periodogram : Periodogram
    """

    significant: bool
    period_frames: float | None
    period_s: float | None
    candidate_period_frames: float
    amplitude_px: float
    ratio: float
    p_value: float
    n_frequencies: int
    alpha: float
    others: tuple = ()
    filled_frames: int = 0
    periodogram: Periodogram | None = field(default=None, repr=False)
    method: str = "common-mode periodogram"
    effective_features: float = 1.0

    def to_dict(self) -> dict:
        return {"significant": self.significant, "period_frames": self.period_frames,
                "period_s": self.period_s, "candidate_period_frames": self.candidate_period_frames,
                "amplitude_px": self.amplitude_px, "ratio": self.ratio, "p_value": self.p_value,
                "n_frequencies": self.n_frequencies, "alpha": self.alpha,
                "others": [{"period_frames": p, "p_value": q} for p, q in self.others],
                "filled_frames": self.filled_frames, "method": self.method,
                "effective_features": self.effective_features}


def _groups(n_bins: int) -> np.ndarray:
    """Group labels: the first 16 bins alone, then about 120 log-spaced groups."""
    edges = np.unique(np.concatenate([np.arange(17),
                                      np.geomspace(16, n_bins, 120).astype(int)]))
    edges = edges[edges <= n_bins]
    if edges[-1] != n_bins:
        edges = np.append(edges, n_bins)
    return np.repeat(np.arange(edges.size - 1), np.diff(edges))


def _whittle_fit(f, p, mask, phi_max):
    """White + AR(1) spectrum ``w + a g_phi(f)`` by Whittle likelihood on grouped bins.

    For each phi on a grid, (w, a) >= 0 come from iteratively reweighted least squares of
    the group means on [1, g_phi] (weights count / S^2, the Whittle score equations); the
    phi of least Whittle deviance is kept.
    """
    g = _groups(f.size)
    wt = mask.astype(float)
    cnt = np.bincount(g, weights=wt)
    ok = cnt > 0
    pbar = np.bincount(g, weights=p * wt)[ok] / cnt[ok]
    fbar = np.bincount(g, weights=f * wt)[ok] / cnt[ok]
    cnt = cnt[ok]
    m = float(np.sum(pbar * cnt) / np.sum(cnt))
    floor = 1e-12 * m
    phis = 1.0 - np.geomspace(1.0, max(1.0 - phi_max, 1e-9), 28)[:, None]      # (P, 1)
    cosf = np.cos(2 * np.pi * fbar)[None, :]
    graw = 1.0 / (1 + phis * phis - 2 * phis * cosf)                             # (P, G)
    gk = graw / graw.mean(axis=1, keepdims=True)
    w_ = np.full((phis.shape[0], 1), 0.5 * m)
    a_ = np.full_like(w_, 0.5 * m)
    for _ in range(10):
        S = w_ + a_ * gk
        W = cnt / (S * S)
        s00, s01, s11 = W.sum(1, keepdims=True), (W * gk).sum(1, keepdims=True), \
            (W * gk * gk).sum(1, keepdims=True)
        r0, r1 = (W * pbar).sum(1, keepdims=True), (W * gk * pbar).sum(1, keepdims=True)
        det = s00 * s11 - s01 * s01
        with np.errstate(invalid="ignore", divide="ignore"):
            wn = (s11 * r0 - s01 * r1) / det
            an = (s00 * r1 - s01 * r0) / det
        pure_ar = ~(wn >= floor)
        pure_w = ~(an >= floor)
        wn = np.where(pure_ar, floor, wn)
        an = np.where(pure_ar, np.maximum(r1 / s11, floor), an)
        an = np.where(pure_w, floor, an)
        wn = np.where(pure_w, np.maximum(r0 / s00, floor), wn)
        w_, a_ = wn, an
    S = w_ + a_ * gk
    dev = np.sum(cnt * (np.log(S) + pbar / S), axis=1)
    j = int(np.nanargmin(dev))
    w_, a_, phi = float(w_[j, 0]), float(a_[j, 0]), float(phis[j, 0])
    gmean = float(graw[j].mean())
    gfull = 1.0 / (1 + phi * phi - 2 * phi * np.cos(2 * np.pi * f))
    return w_ + a_ * gfull / gmean


def _fwp(ratio, k):
    """Family-wise p-value of a max ratio among k Exp(1) bins."""
    return float(-np.expm1(k * np.log1p(-np.exp(-ratio)))) if ratio < 700 else 0.0


#: Longest correlation time of the red-noise background, as a fraction of the record:
#: slower structure than N/50 frames is drift to be reported, not noise to be absorbed.
MAX_CORRELATION_FRACTION = 1.0 / 50.0


def periodogram(series, *, alpha: float = 0.001) -> tuple[Periodogram, np.ndarray]:
    """Hann-windowed periodogram and its background of a gap-free series (see module doc).

    Also returns the mask of bins searched (at least 2 cycles in the record).
    """
    y = np.asarray(series, float)
    n = y.size
    f, p = signal.periodogram(y, fs=1.0, window="hann", detrend="constant", scaling="density")
    kmax = (n - 1) // 2
    f, p = f[1:kmax + 1], p[1:kmax + 1]
    k_search = np.arange(f.size) >= 1  # bin 1 = one cycle in the record: not a period
    thr = np.log(max(int(k_search.sum()), 1) / alpha)
    phi_max = float(np.exp(-1.0 / max(MAX_CORRELATION_FRACTION * n, 1.0)))
    mask = np.ones(f.size, bool)
    bg = None
    for _ in range(4):
        if mask.sum() < 8:
            break
        bg = _whittle_fit(f, p, mask, phi_max)
        hot = (p / bg) > 0.5 * thr
        if not hot.any():
            break
        new = ~ndimage.binary_dilation(hot, iterations=3)
        if np.array_equal(new, mask):
            break
        mask = new
    if bg is None:
        bg = np.full(f.size, max(float(np.mean(p)), 1e-300))
    # local smoothed background, excluding the bin and its two neighbours each side
    w = 12
    fp = np.concatenate([p[w:0:-1], p, p[-2:-w - 2:-1]])
    footprint = np.ones(2 * w + 1, bool)
    footprint[w - 2:w + 3] = False
    local = ndimage.median_filter(fp, footprint=footprint, mode="nearest")[w:w + p.size] / np.log(2)
    bg = np.maximum(np.maximum(bg, local), 1e-300)
    return Periodogram(f, p, bg), k_search


def sine_fit(series, f0: float, f_lo: float, f_hi: float) -> tuple[float, float, float]:
    """Least-squares sine ``c + a cos + b sin`` with the frequency refined in [f_lo, f_hi],
    on the finite samples only (dropped or masked frames are not invented).

    Returns (frequency cycles/frame, amplitude px (peak), explained sum of squares).
    """
    y_all = np.asarray(series, float)
    ok = np.isfinite(y_all)
    y = y_all[ok]
    t = np.flatnonzero(ok).astype(float)
    yc = y - y.mean()

    def ess(f):
        X = np.column_stack([np.ones_like(t), np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)])
        coef, *_ = np.linalg.lstsq(X, yc, rcond=None)
        return coef, float(np.sum((X @ coef) ** 2))

    res = optimize.minimize_scalar(lambda f: -ess(f)[1], bounds=(f_lo, f_hi), method="bounded",
                                   options={"xatol": 1e-4 * (f_hi - f_lo) + 1e-12})
    f = float(res.x) if -res.fun >= ess(f0)[1] else float(f0)
    coef, e = ess(f)
    return f, float(np.hypot(coef[1], coef[2])), e


def dominant_period(series, *, rate_hz: float = 1.0, alpha: float = 0.001, refine: bool = True) -> PeriodResult:
    """Find the dominant period of ``series`` and say whether it is significant.

    Parameters
    ----------
    series : (N,) float, px, regular frame grid (NaN slots interpolated and counted)
    rate_hz : float, frame rate (for ``period_s``)
    alpha : float, family-wise false-claim probability
    refine : bool, refine the candidate below one bin even when it is not significant
        (a significant period is always refined)

    Returns
    -------
    PeriodResult
    """
    if not 0 < alpha < 1:
        raise ParameterError(f"alpha must be in (0, 1), got {alpha!r}")
    y, filled = fill_gaps(series)
    n = y.size
    if n < 16:
        raise ParameterError(f"a period search needs at least 16 frames, got {n}")
    if np.ptp(y) == 0:
        return PeriodResult(False, None, None, float("nan"), 0.0, 0.0, 1.0, 0, alpha,
                            filled_frames=filled)
    pg, search = periodogram(y, alpha=alpha)
    K = int(search.sum())
    r = np.where(search, pg.ratio, 0.0)
    i = int(np.argmax(r))
    R = float(r[i])
    pv = _fwp(R, K)
    df = 1.0 / n
    sig = pv < alpha
    if sig or refine:
        f_ref, amp, _ = sine_fit(np.asarray(series, float), float(pg.freq_per_frame[i]),
                                 max(pg.freq_per_frame[i] - df, 0.5 * df), pg.freq_per_frame[i] + df)
    else:
        f_ref, amp = float(pg.freq_per_frame[i]), float("nan")
    period = 1.0 / f_ref
    others = []
    if sig:
        order = np.argsort(r)[::-1]
        for j in order[1:50]:
            if r[j] <= 0 or _fwp(float(r[j]), K) >= alpha:
                break
            if abs(j - i) <= 2 or any(abs(j - jj) <= 2 for jj, _ in others):
                continue
            others.append((int(j), _fwp(float(r[j]), K)))
            if len(others) >= 3:
                break
        others = [(float(1.0 / pg.freq_per_frame[j]), q) for j, q in others]
    return PeriodResult(bool(sig), float(period) if sig else None,
                        float(period / rate_hz) if sig else None, float(period), amp, R, pv, K,
                        float(alpha), tuple(others), filled, pg)


def dominant_period_columns(values, *, rate_hz: float = 1.0, alpha: float = 0.001,
                            max_columns: int = 4) -> PeriodResult:
    """Period search feature by feature, for periods whose phase differs between features.

    The binary area under a whole-frame wobble is periodic in every feature, but its sign
    depends on each circle's sub-pixel phase, so it cancels in the common-mode series.
    Up to ``max_columns`` features, spread over the set, are each searched as
    :func:`dominant_period` does, at level ``alpha / n`` (Bonferroni over the features
    tried, so the family-wise false-claim probability stays <= alpha). The reported
    p-value is the smallest feature p-value times n; the period is the most significant
    feature's, refined below one bin.

    Parameters
    ----------
    values : (N, F) float (NaN slots interpolated per column)
    """
    v = np.asarray(values, float)
    if v.ndim != 2:
        raise ParameterError(f"values must be (N, F), got shape {v.shape}")
    usable = [k for k in range(v.shape[1])
              if np.count_nonzero(np.isfinite(v[:, k])) >= 16 and np.nanstd(v[:, k]) > 0]
    if not usable:
        raise ParameterError("no usable feature column for a period search")
    pick = [usable[int(round(j))] for j in np.linspace(0, len(usable) - 1, min(max_columns, len(usable)))]
    pick = list(dict.fromkeys(pick))
    m = len(pick)
    best = None
    n_sig = 0
    for k in pick:
        r = dominant_period(v[:, k], rate_hz=rate_hz, alpha=alpha / m, refine=False)
        n_sig += r.significant
        if best is None or r.p_value < best[1].p_value:
            best = (k, r)
    k, r = best
    pv = min(1.0, r.p_value * m)
    if r.significant:
        r = dominant_period(v[:, k], rate_hz=rate_hz, alpha=alpha / m, refine=True)
    return PeriodResult(bool(pv < alpha), r.period_frames, r.period_s, r.candidate_period_frames, r.amplitude_px,
                        r.ratio, pv, r.n_frequencies, float(alpha), r.others, r.filled_frames, r.periodogram,
                        f"feature by feature ({m} features, Bonferroni); {n_sig} significant; best: column {k}",
                        float(m))
