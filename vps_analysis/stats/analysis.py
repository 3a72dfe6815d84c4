"""Everything section 3.2.2 computes, on one recording's per-feature series.

Which series each statistic uses:

* mean/std, block std (Fig. 7), Allan deviation and autocorrelation (Fig. 6): per
  feature, then averaged over features — each feature is one of the paper's experiments,
  and the paper reports "average standard deviations";
* period, randomness, dropouts/shifts, warm-up and drift: on the *common-mode* series,
  the mean over features of each feature's deviation from its own mean. Sync wobble,
  VCR drift and TBC dropouts move the whole frame, and the mean over F features has the
  per-feature noise (quantization, line jitter) reduced, so it shows them best. When the
  common mode shows no period, features are also searched one by one (Bonferroni over
  them): the binary area's wobble has a sign that depends on each circle's sub-pixel
  phase and cancels in the mean. Two tests at ``alpha`` each: false claims <= 2 alpha.

References
----------
Seed paper section 3.2.2 (all sub-sections), eq. (1)-(2), Fig. 5-10.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vps_centroid.errors import ParameterError

from .acf import Autocorrelation, acf_columns, acf_paper, acf_standard, significance_level
from .allan import AllanDeviation, name_slope, oadev_columns, octave_taus
from .basic import BlockStd, Repeatability, block_std, repeatability
from .events import Drift, Warmup, drift, find_steps, warmup
from .period import PeriodResult, dominant_period, dominant_period_columns
from .randomness import Randomness, randomness
from .timebase import TimeBase, fill_gaps

__all__ = ["AxisAnalysis", "RecordingAnalysis", "analyse", "common_mode", "summary_dict"]

AXES = ("x", "y", "area")


@dataclass(frozen=True)
class AxisAnalysis:
    """Time-structure results for one axis (x, y px; area px^2)."""

    axis: str
    acf: Autocorrelation | None
    allan: AllanDeviation | None
    period: PeriodResult | None
    randomness: Randomness | None
    dropouts: tuple = ()
    shifts: tuple = ()
    warmup: Warmup | None = None
    drift: Drift | None = None


@dataclass(frozen=True)
class RecordingAnalysis:
    """All of section 3.2.2 for one recording.

    Attributes
    ----------
    timebase : TimeBase
    repeatability : Repeatability
    block : BlockStd
    axes : dict axis -> AxisAnalysis
    max_lag : int, frames
    common : dict axis -> (n_slots,) float, the common-mode series (dropouts masked)
    warnings : tuple of str
    repeatability_clean : Repeatability or None, with dropout intervals left out (None
        when there is no dropout)
    """

    timebase: TimeBase
    repeatability: Repeatability
    block: BlockStd | None
    axes: dict
    max_lag: int
    common: dict = field(repr=False, default_factory=dict)
    warnings: tuple = ()
    repeatability_clean: Repeatability | None = None


def common_mode(v: np.ndarray) -> np.ndarray:
    """(N, F) -> (N,): mean over features of the deviation from each feature's mean."""
    v = np.asarray(v, float)
    if v.ndim == 1:
        v = v[:, None]
    ok = np.isfinite(v)
    cnt = ok.sum(axis=0)
    mu = np.where(cnt > 0, np.where(ok, v, 0).sum(axis=0) / np.maximum(cnt, 1), 0.0)
    d = np.where(ok, v - mu, 0.0)
    n = ok.sum(axis=1)
    out = np.full(v.shape[0], np.nan)
    out[n > 0] = d[n > 0].sum(axis=1) / n[n > 0]
    return out


def _usable(v: np.ndarray, need: int) -> np.ndarray:
    ok = np.isfinite(v)
    cnt = ok.sum(axis=0)
    spread = np.where(ok, v, -np.inf).max(axis=0) - np.where(ok, v, np.inf).min(axis=0)
    return (cnt >= need) & (cnt > 0) & (spread > 0)


def _mean_acf(v: np.ndarray, m: int):
    """Average over features of eq. (1) and of the standard ACF."""
    use = _usable(v, m + 3)
    if not use.any():
        return None
    full = use & np.all(np.isfinite(v), axis=0)
    ps, ss = [], []
    if full.any():
        p, s = acf_columns(v[:, full], m)
        ps.append(p)
        ss.append(s)
    for k in np.flatnonzero(use & ~full):
        ps.append(acf_paper(v[:, k], m)[:, None])
        ss.append(acf_standard(v[:, k], m)[:, None])
    return np.hstack(ps).mean(axis=1), np.hstack(ss).mean(axis=1)


def _local_slopes(tau: np.ndarray, adev: np.ndarray) -> np.ndarray:
    """(K-1,) log-log slope between successive taus, each from a least-squares line over
    the two octaves around it (one octave alone is too noisy to name)."""
    if tau.size < 2:
        return np.zeros(0)
    lt, la = np.log(tau), np.log(adev)
    out = []
    for j in range(tau.size - 1):
        lo, hi = max(j - 1, 0), min(j + 3, tau.size)
        if hi - lo > 3:
            lo, hi = (j, j + 3) if j + 3 <= tau.size else (hi - 3, hi)
        out.append(np.polyfit(lt[lo:hi], la[lo:hi], 1)[0])
    return np.array(out)


def _mean_allan(v: np.ndarray, rate: float) -> AllanDeviation | None:
    """Overlapping ADEV per feature (vectorised, equal to allantools), averaged over features."""
    use = _usable(v, max(8, v.shape[0] // 2))
    if not use.any():
        return None
    cols = v[:, use].copy()
    filled = 0
    for k in range(cols.shape[1]):
        if not np.all(np.isfinite(cols[:, k])):
            cols[:, k], f = fill_gaps(cols[:, k])
            filled = max(filled, f)
    tau = octave_taus(cols.shape[0]).astype(float)
    adev = oadev_columns(cols, tau).mean(axis=1)
    n = (cols.shape[0] + 1 - 2 * tau).astype(np.int64)
    slopes = _local_slopes(tau, adev)
    nslots = v.shape[0]
    regimes = []
    for j, s in enumerate(slopes):
        if tau[j + 1] > nslots / 10:
            break
        nm = name_slope(s)
        if regimes and regimes[-1][3] == nm:
            a = regimes[-1][0]
            i0 = int(np.searchsorted(tau, a))
            regimes[-1] = (a, float(tau[j + 1]), float(np.log(adev[j + 1] / adev[i0])
                                                        / np.log(tau[j + 1] / a)), nm)
        else:
            regimes.append((float(tau[j]), float(tau[j + 1]), float(s), nm))
    return AllanDeviation(tau, tau / rate, adev, n, slopes, tuple(regimes), filled)


def analyse(x, y, area, timebase: TimeBase, *, ids=None, block_sizes=range(1, 33),
            max_lag: int = 500, alpha: float = 0.001) -> RecordingAnalysis:
    """Run every section 3.2.2 statistic on per-feature series on the regular frame grid.

    Parameters
    ----------
    x, y : (n_slots, F) float, px, NaN in dropped slots or where a feature was not seen
    area : (n_slots, F) float, px^2, or None
    timebase : TimeBase (its ``n_slots`` must match)
    ids : (F,) int
    block_sizes : iterable of int, the paper's M for block averaging (frames)
    max_lag : int, the paper's M in eq. (1) (frames); clipped to N / 4
    alpha : float, family-wise false-claim probability of the period search

    Returns
    -------
    RecordingAnalysis; statistics that need more frames than there are are None, with a
    warning saying which.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.ndim == 1:
        x, y = x[:, None], y[:, None]
    a = np.full_like(x, np.nan) if area is None else np.asarray(area, float).reshape(x.shape)
    if x.shape[0] != timebase.n_slots:
        raise ParameterError(f"series have {x.shape[0]} rows but the time base has "
                             f"{timebase.n_slots} slots")
    warnings = list(timebase.warnings)
    rate = timebase.rate_hz
    n = x.shape[0]
    rep = repeatability(x, y, a, ids)
    bs = [m for m in block_sizes if n // m >= 3]
    blk = block_std(x, y, a, bs) if bs else None
    if len(bs) < len(list(block_sizes)):
        warnings.append(f"block averaging limited to M <= {max(bs) if bs else 0}: "
                        f"{n} frames give fewer than 3 blocks beyond")
    m = int(min(max_lag, n // 4))  # lags beyond N/4 rest on too few pairs (eq. 2: N - M)
    if m < max_lag:
        warnings.append(f"max_lag clipped from {max_lag} to {m} frames (N/4 with N = {n})")
    # steps first: dropout intervals are masked out of every time-structure statistic
    steps, cms = {}, {}
    for name, v in (("x", x), ("y", y)):
        cm = cms[name] = common_mode(v)
        if n >= 32 and np.isfinite(cm).any() and np.nanstd(cm) > 0:
            steps[name] = find_steps(cm, rate_hz=rate, axis=name)
        else:
            steps[name] = ((), ())
    drop_mask = np.zeros(n, bool)
    for name in steps:
        for d in steps[name][0]:
            i0 = max(int(np.floor(d.start_s * rate)) - 2, 0)
            i1 = min(int(np.ceil((d.start_s + d.duration_s) * rate)) + 2, n)
            drop_mask[i0:i1] = True
    rep_clean = None
    if drop_mask.any():
        x, y, a = (np.where(drop_mask[:, None], np.nan, v) for v in (x, y, a))
        rep_clean = repeatability(x, y, a, ids)
        warnings.append(f"{int(drop_mask.sum())} frame(s) inside dropouts are left out of block "
                        "averaging, ACF, Allan, period, randomness and drift (not of the std)")
        bs = [m_ for m_ in block_sizes if n // m_ >= 3]
        blk = block_std(x, y, a, bs) if bs else None
    axes, common = {}, {}
    for name, v in (("x", x), ("y", y), ("area", a)):
        cm = cms[name] if (name in cms and not drop_mask.any()) else common_mode(v)
        common[name] = cm
        finite = bool(np.isfinite(cm).any() and np.nanstd(cm) > 0 and np.nanstd(v) > 0)
        ac = al = pr = rd = wu = dr = None
        drops, shifts = steps.get(name, ((), ()))
        if finite and n >= 5:
            mm = _mean_acf(v, m)
            if mm is not None:
                ac = Autocorrelation(np.arange(m + 1), mm[0], mm[1], significance_level(n, m), n)
            al = _mean_allan(v, rate) if name != "area" else None  # summary and Fig. have x, y
        if finite and n >= 16:
            pr = dominant_period(cm, rate_hz=rate, alpha=alpha)
            if not pr.significant and v.shape[1] > 1:
                # a period whose phase differs between features cancels in the common mode
                pc = dominant_period_columns(v, rate_hz=rate, alpha=alpha)
                if pc.significant:
                    pr = pc
        if finite and n >= 10:
            rd = randomness(cm)
        if finite and n >= 32 and name != "area":
            wu = warmup(cm, rate_hz=rate)
            dr = drift(cm, rate_hz=rate)
        axes[name] = AxisAnalysis(name, ac, al, pr, rd, drops, shifts, wu, dr)
    if n < 16:
        warnings.append(f"only {n} frame(s): no period, randomness, drift or step analysis")
    return RecordingAnalysis(timebase, rep, blk, axes, m, common, tuple(warnings), rep_clean)


def _period_frames(p: PeriodResult | None):
    return None if p is None or not p.significant else p.period_frames


def summary_dict(ra: RecordingAnalysis) -> dict:
    """The ``summary.json`` of ``report`` (keys fixed by issue 6), plus ``extra``."""
    rep = ra.repeatability
    ax = ra.axes
    acf = {"lags": ax["x"].acf.lags if ax["x"].acf else [],
           "x": ax["x"].acf.paper if ax["x"].acf else [],
           "y": ax["y"].acf.paper if ax["y"].acf else [],
           "area": ax["area"].acf.paper if ax["area"].acf else [],
           "significance": ax["x"].acf.significance if ax["x"].acf else None,
           "estimator": "eq. (1) of the seed paper (r(0) = (N-M)/N), mean over features",
           "standard": {k: (ax[k].acf.standard if ax[k].acf else []) for k in AXES}}
    drift_d = {}
    for k in ("x", "y"):
        a = ax[k]
        d = a.drift.to_dict() if a.drift else None
        if d is not None:
            p = a.period
            d["long_period_frames"] = (p.period_frames if p and p.significant
                                       and p.period_frames > ra.timebase.n_slots / 20 else None)
        drift_d[k] = {"drift": d, "warmup": a.warmup.to_dict() if a.warmup else None,
                      "shifts": [s.to_dict() for s in a.shifts]}
    return {
        "features": [{"id": f.id, "mean_x": f.mean_x, "mean_y": f.mean_y, "std_x": f.std_x,
                      "std_y": f.std_y, "std_area": f.std_area} for f in rep.features],
        "aggregate": {"std_x": rep.std_x, "std_y": rep.std_y, "std_area": rep.std_area},
        "block_std": ({"M": ra.block.block_sizes, "std_x": ra.block.std_x, "std_y": ra.block.std_y}
                      if ra.block else {"M": [], "std_x": [], "std_y": []}),
        "allan": {"tau_frames": ax["x"].allan.tau_frames if ax["x"].allan else [],
                  "adev_x": ax["x"].allan.adev if ax["x"].allan else [],
                  "adev_y": ax["y"].allan.adev if ax["y"].allan else []},
        "acf": acf,
        "period_frames": {"x": _period_frames(ax["x"].period), "y": _period_frames(ax["y"].period)},
        "randomness": {k: (ax[k].randomness.to_dict() if ax[k].randomness else None) for k in AXES},
        "drift": drift_d,
        "dropouts": [d.to_dict() for k in ("x", "y") for d in ax[k].dropouts],
        "extra": {
            "timebase": ra.timebase.to_dict(),
            "max_lag": ra.max_lag,
            "period": {k: (ax[k].period.to_dict() if ax[k].period else None) for k in AXES},
            "allan_regimes": {k: (ax[k].allan.to_dict()["regimes"] if ax[k].allan else None)
                              for k in ("x", "y")},
            "block_std_area": ra.block.std_area if ra.block else [],
            "aggregate_excluding_dropouts": (
                {"std_x": ra.repeatability_clean.std_x, "std_y": ra.repeatability_clean.std_y,
                 "std_area": ra.repeatability_clean.std_area} if ra.repeatability_clean else None),
            "warnings": list(ra.warnings),
        },
    }
