"""The report's figures, reproducing the seed paper's for a recording (PNG, labelled with
units). Each function takes the analysis results and a path and returns the path.

References
----------
Seed paper Fig. 5 (x, y, area vs time), Fig. 6 (ACF with the 0.02 level), Fig. 7 (std vs
number of images averaged), Fig. 10 (block-averaged x of the VCR configuration).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plotting import plt, save_figure
from ..stats.analysis import RecordingAnalysis
from ..stats.basic import IDENTICAL_STD_PX

__all__ = ["fig_timeseries", "fig_acf", "fig_block_std", "fig_allan", "fig_periodogram", "fig_drift",
           "representative_feature", "all_figures"]

COLORS = {"x": "tab:blue", "y": "tab:orange", "area": "tab:green"}


def representative_feature(ra: RecordingAnalysis) -> int:
    """Column of the feature whose std x is the median (a typical circle, as Fig. 5 shows one)."""
    s = np.array([f.std_x for f in ra.repeatability.features], float)
    ok = np.flatnonzero(np.isfinite(s))
    if ok.size == 0:
        return 0
    return int(ok[np.argsort(s[ok])[ok.size // 2]])


def _running_mean(v: np.ndarray, w: int) -> np.ndarray:
    ok = np.isfinite(v)
    z = np.where(ok, v, 0.0)
    k = np.ones(w)
    num = np.convolve(z, k, mode="same")
    den = np.convolve(ok.astype(float), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0.5 * w, num / den, np.nan)


#: Fig. 5 adds "first 30 s" panels only for recordings at least this long (s): for shorter
#: ones they would repeat the main panels
ZOOM_S = 30.0
ZOOM_MIN_RECORDING_S = 4 * ZOOM_S


def fig_timeseries(ra: RecordingAnalysis, x, y, area, path: Path) -> Path:
    """Fig. 5: x(t), y(t), area(t) of one feature (deviation from its mean): the whole
    record with a 1 s running mean, and, for recordings much longer than 30 s, the first
    30 s in detail."""
    k = representative_feature(ra)
    f = ra.repeatability.features[k]
    t = ra.timebase.slot_t_s
    rate = ra.timebase.rate_hz
    w = max(int(round(rate)), 1)
    zoomed = t[-1] >= ZOOM_MIN_RECORDING_S
    zoom = t <= ZOOM_S
    if zoomed:
        fig, axes = plt.subplots(3, 2, figsize=(10, 6.8), dpi=110, sharex="col",
                                 gridspec_kw={"width_ratios": [2.2, 1]})
    else:
        fig, axes = plt.subplots(3, 1, figsize=(8, 6.8), dpi=110, sharex=True, squeeze=False)
    for row, (name, v, mean, unit) in enumerate((("x", x, f.mean_x, "px"), ("y", y, f.mean_y, "px"),
                                                  ("area", area, f.mean_area, "px²"))):
        col = v[:, k] - mean
        if np.isfinite(col).any() and np.nanstd(col) < IDENTICAL_STD_PX:
            col = np.where(np.isfinite(col), 0.0, np.nan)       # identical frames: rounding is not a signal
        a0 = axes[row][0]
        a1 = axes[row][1] if zoomed else None
        if np.isfinite(col).any():
            a0.plot(t, col, lw=0.3 if zoomed else 0.6, color=COLORS[name], alpha=0.45 if zoomed else 0.7,
                    marker="" if len(t) > 200 else ".", ms=3, label="each frame")
            if len(t) >= 3 * w:
                a0.plot(t, _running_mean(col, w), lw=0.9, color="k", label=f"{w}-frame (1 s) mean")
            if a1 is not None:
                a1.plot(t[zoom], col[zoom], lw=0.5, color=COLORS[name], alpha=0.6)
                a1.plot(t[zoom], _running_mean(col, w)[zoom], lw=1.0, color="k")
        else:
            a0.text(0.5, 0.5, "no data", transform=a0.transAxes, ha="center")
        a0.set_ylabel(f"{name} − mean ({unit})")
        std = getattr(f, f"std_{name}")
        a0.set_title(f"{name}: mean {mean:.3f} {unit}, std {std:.4f} {unit}", fontsize=9, loc="left")
        for a in (a0, a1):
            if a is not None:
                a.grid(True, alpha=0.3)
        if a1 is not None:
            a1.set_title(f"first {ZOOM_S:.0f} s", fontsize=9, loc="left")
        if row == 0 and a0.get_legend_handles_labels()[0]:
            a0.legend(fontsize=7, loc="upper right")
    for a in axes[-1]:
        a.set_xlabel("time from the first frame (s)")
    fig.suptitle(f"Fig. 5 style: feature id {f.id} over {ra.timebase.n_frames} frames", fontsize=11)
    return save_figure(fig, path)


def fig_acf(ra: RecordingAnalysis, path: Path) -> Path:
    """Fig. 6: eq. (1) autocorrelation of x, y, area with the eq. (2) 95 % band."""
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
    sig = None
    for name in ("x", "y", "area"):
        a = ra.axes[name].acf
        if a is None:
            continue
        ax.plot(a.lags, a.paper, lw=1.0, color=COLORS[name], label=f"{name} (eq. 1)")
        ax.plot(a.lags, a.standard, lw=0.6, ls="--", color=COLORS[name], alpha=0.6,
                label=f"{name} (standard, r(0)=1)")
        sig = a.significance
    if sig is not None:
        ax.axhspan(-sig, sig, color="gray", alpha=0.25, label=f"95 % level ±{sig:.4f} (eq. 2)")
        rest = [np.nanmax(np.abs(ra.axes[k].acf.standard[1:])) for k in ("x", "y", "area")
                if ra.axes[k].acf is not None and ra.axes[k].acf.lags.size > 1]
        top = max(max(rest) if rest else 0.0, 2 * sig) * 1.25
        if top < 0.6:  # zoom on lags >= 1; r(0) is off scale
            ax.set_ylim(-top, top)
            r0 = ", ".join(f"{k} {ra.axes[k].acf.paper[0]:.3f}" for k in ("x", "y", "area")
                           if ra.axes[k].acf is not None)
            ax.annotate(f"r(0) off scale (eq. 1: {r0})", (0.01, 0.97), xycoords="axes fraction",
                        fontsize=7, va="top")
    else:
        ax.text(0.5, 0.5, "too few frames for an autocorrelation", transform=ax.transAxes,
                ha="center")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel(f"lag (frames; {ra.timebase.frame_period_s:.4f} s per frame)")
    ax.set_ylabel("autocorrelation r(u) (dimensionless)")
    ax.set_title("Fig. 6 style: autocorrelation, mean over features", fontsize=10)
    ax.grid(True, alpha=0.3)
    _legend(ax, fontsize=7, ncol=2)
    return save_figure(fig, path)


def fig_block_std(ra: RecordingAnalysis, path: Path, paper=None) -> Path:
    """Fig. 7: std of block means vs M, x and y, beside white-noise 1/sqrt(M)."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 4), dpi=110)
    b = ra.block
    for ax, name in zip(axes, ("x", "y")):
        if b is None:
            ax.text(0.5, 0.5, "too few frames", transform=ax.transAxes, ha="center")
        else:
            s = getattr(b, f"std_{name}")
            ax.plot(b.block_sizes, s, "o-", ms=3, color=COLORS[name], label="this recording")
            ax.plot(b.block_sizes, b.white_expectation(name), ":", color="k",
                    label="white noise: std(1)/√M")
            red = getattr(b, f"reduction_{name}")
            ax.set_title(f"{name}: std(M={b.block_sizes[-1]}) is {100 * red:.0f} % below std(1)" if np.isfinite(red)
                         else f"{name}: std 0 (identical frames): nothing for averaging to reduce", fontsize=9)
        if paper:
            for c in paper:
                v = getattr(c, f"std_{name}_px")
                if v is not None:
                    ax.plot([1], [v], "s", mfc="none", ms=6, label=f"paper {c.name} (M=1)")
        ax.set_xlabel("images averaged M")
        ax.set_ylabel(f"std of {name} block means (px)")
        ax.grid(True, alpha=0.3)
        _legend(ax, fontsize=7)
    fig.suptitle("Fig. 7 style: effect of averaging M images", fontsize=11)
    return save_figure(fig, path)


def fig_allan(ra: RecordingAnalysis, path: Path) -> Path:
    """Overlapping Allan deviation of x and y with the named slopes as guides (each guide
    drawn only where it stays inside the axes, labelled inside them)."""
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    curves = [(k, ra.axes[k].allan) for k in ("x", "y") if ra.axes[k].allan is not None
              and ra.axes[k].allan.adev.size and np.any(ra.axes[k].allan.adev > IDENTICAL_STD_PX)]
    if curves:
        for name, a in curves:
            ok = a.adev > 0
            ax.loglog(a.tau_frames[ok], a.adev[ok], "o-", ms=3, color=COLORS[name], label=f"{name}")
        lo = min(float(np.min(a.adev[a.adev > 0])) for _, a in curves)
        hi = max(float(np.max(a.adev)) for _, a in curves)
        t0 = min(float(a.tau_frames[0]) for _, a in curves)
        t1 = max(float(a.tau_frames[-1]) for _, a in curves)
        y0 = float(curves[0][1].adev[0])
        ylo, yhi = lo / 3, hi * 3
        # falling guides start at the first point, rising ones at the curves' lowest point (where
        # random walk and drift take over); each stops a label's height inside the axes (x2.5 in y)
        a_min = min(curves, key=lambda c: float(np.min(c[1].adev[c[1].adev > 0])))[1]
        k_min = int(np.argmin(np.where(a_min.adev > 0, a_min.adev, np.inf)))
        for s, lab in ((-0.5, "white −½"), (0.0, "flicker 0"), (0.5, "random walk +½"), (1.0, "drift +1")):
            ts, ys = (t0, y0) if s <= 0 else (float(a_min.tau_frames[k_min]), float(a_min.adev[k_min]))
            t_end = t1 if s == 0 else min(t1, ts * ((yhi / 2.5 if s > 0 else ylo * 2.5) / ys) ** (1 / s))
            if t_end <= ts * 4:              # too short to show a slope (and to hold its label)
                continue
            tt = np.geomspace(ts, t_end, 20)
            ax.loglog(tt, ys * (tt / ts) ** s, lw=0.6, ls=":", color="gray")
            ax.annotate(lab, (t_end, ys * (t_end / ts) ** s), fontsize=7, color="gray", ha="right",
                        va="bottom", xytext=(-2, 2), textcoords="offset points")
        ax.set_ylim(ylo, yhi)
        ax.set_xlim(t0 / 1.3, t1 * 1.3)
        _legend(ax, fontsize=8, loc="lower left")
    else:
        ax.text(0.5, 0.5, "too few frames, or no scatter (identical frames)", transform=ax.transAxes,
                ha="center")
    ax.set_xlabel("averaging time τ (frames)")
    ax.set_ylabel("overlapping Allan deviation (px)")
    ax.set_title("Allan deviation (positions as frequency-type data), mean over features", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    return save_figure(fig, path)


def fig_periodogram(ra: RecordingAnalysis, path: Path) -> Path:
    """Periodogram of the common-mode x and y, background and the family-wise threshold."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
    rate = ra.timebase.rate_hz
    for ax, name in zip(axes, ("x", "y")):
        p = ra.axes[name].period
        if p is None or p.periodogram is None:
            ax.text(0.5, 0.5, "too few frames", transform=ax.transAxes, ha="center")
            continue
        pg = p.periodogram
        f_hz = pg.freq_per_frame * rate
        ax.loglog(f_hz, pg.power / rate, lw=0.4, color=COLORS[name], label="periodogram (Hann)")
        ax.loglog(f_hz, pg.background / rate, lw=1.0, color="k", label="red-noise background")
        thr = np.log(max(p.n_frequencies, 1) / p.alpha)
        ax.loglog(f_hz, pg.background / rate * thr, lw=0.8, ls="--", color="red",
                  label=f"significance (p={p.alpha:g}, {p.n_frequencies} freqs)")
        if p.significant:
            ax.axvline(rate / p.period_frames, color="red", lw=0.8, alpha=0.6)
            ttl = f"{name}: period {p.period_frames:.1f} frames = {p.period_s:.2f} s (p={p.p_value:.1e})"
        else:
            ttl = f"{name}: no significant period (best p={p.p_value:.2f})"
        ax.set_title(ttl, fontsize=9)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("power spectral density (px²/Hz)")
        ax.grid(True, which="both", alpha=0.3)
        _legend(ax, fontsize=7)
    fig.suptitle("Periodogram of the common-mode series (mean over features)", fontsize=11)
    return save_figure(fig, path)


def _nan_spans(t: np.ndarray, v: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of runs of NaN in ``v`` sampled at ``t``."""
    bad = ~np.isfinite(v)
    spans, k = [], 0
    while k < len(v):
        if bad[k]:
            j = k
            while j + 1 < len(v) and bad[j + 1]:
                j += 1
            dt = (t[1] - t[0]) if len(t) > 1 else 1.0
            spans.append((t[k] - dt / 2, t[j] + dt / 2))
            k = j + 1
        else:
            k += 1
    return spans


def fig_drift(ra: RecordingAnalysis, path: Path, x=None, y=None) -> Path:
    """Fig. 10: block-averaged common-mode position vs time over the per-frame series (so a
    wave shorter than a few blocks still reads as a wave), with dropouts (red bands), lasting
    shifts (purple lines), warm-up and stretches without data (gray) marked; the caption
    (:func:`vps_analysis.report.text.figure_text`) says what was marked, or that nothing was."""
    from ..stats import common_mode

    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), dpi=110, sharex=True)
    t = ra.timebase.slot_t_s
    for ax, name, v in zip(axes, ("x", "y"), (x, y)):
        a = ra.axes[name]
        d = a.drift
        if d is None:
            ax.text(0.5, 0.5, "too few frames", transform=ax.transAxes, ha="center")
            ax.set_ylabel(f"{name} (px)")
            continue
        masked = ra.common.get(name)
        if v is not None:
            cm = common_mode(v)
            if masked is not None and np.isfinite(masked).any():
                # the same reference as the block means (which leave dropout intervals out)
                cm = cm - np.nanmean(cm[np.isfinite(masked)]) + np.nanmean(masked)
            ax.plot(t, cm, lw=0.4, color=COLORS[name], alpha=0.35, label="each frame")
        own = [(ev.start_s, ev.start_s + ev.duration_s) for ev in a.dropouts]
        if masked is not None:
            spans = [sp for sp in _nan_spans(t, masked)
                     if not any(s0 - 1.0 <= sp[0] and sp[1] <= s1 + 1.0 for s0, s1 in own)]
            for k, (s0, s1) in enumerate(spans):
                ax.axvspan(s0, s1, color="0.6", alpha=0.3, lw=0,
                           label="not in the blocks (dropped frames, or the other axis's dropout)" if k == 0 else None)
        ax.plot(d.block_t_s, d.block_mean_px, "o-", ms=2.5, lw=0.9, color="k",
                label=f"mean of {d.block_size} frames")
        for k, ev in enumerate(a.dropouts):
            ax.axvspan(ev.start_s, ev.start_s + ev.duration_s, color="red", alpha=0.2, lw=0,
                       label="dropout" if k == 0 else None)
            ax.annotate(f"dropout {ev.offset_px:+.2f} px, {ev.duration_s:.0f} s", (ev.start_s, 0.02),
                        xycoords=("data", "axes fraction"), fontsize=7, color="red", va="bottom")
        for k, sh in enumerate(a.shifts):
            ax.axvline(sh.time_s, color="purple", lw=0.8, label="lasting shift" if k == 0 else None)
            ax.annotate(f"shift {sh.offset_px:+.3f} px", (sh.time_s, 0.9), xycoords=("data", "axes fraction"),
                        fontsize=7, color="purple")
        if a.warmup is not None and a.warmup.detected:
            ax.axvline(a.warmup.settling_s, color="gray", ls="--", lw=0.8)
            ax.annotate(f"settled after {a.warmup.settling_s / 60:.1f} min", (a.warmup.settling_s, 0.8),
                        xycoords=("data", "axes fraction"), fontsize=7, color="gray")
        ax.set_ylabel(f"{name} − mean (px)")
        ax.set_title(f"{name}: blocks of {d.block_size} frames, peak-to-peak {d.peak_to_peak_px:.4f} px, "
                     f"trend {d.slope_px_per_min:+.5f} px/min", fontsize=9)
        ax.grid(True, alpha=0.3)
        _legend(ax, fontsize=7, loc="best", ncol=3)
    axes[-1].set_xlabel("time from the first frame (s)")
    fig.suptitle("Fig. 10 style: common-mode position (mean over features), block-averaged", fontsize=11)
    return save_figure(fig, path)


def _legend(ax, **kw) -> None:
    """A legend only when something is labelled (matplotlib warns otherwise)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def all_figures(ra: RecordingAnalysis, x, y, area, out: Path, paper=None) -> dict:
    """Write every figure into ``out``; returns {key: path}."""
    out = Path(out)
    return {
        "timeseries": fig_timeseries(ra, x, y, area, out / "fig5_timeseries.png"),
        "acf": fig_acf(ra, out / "fig6_acf.png"),
        "block_std": fig_block_std(ra, out / "fig7_block_std.png", paper),
        "allan": fig_allan(ra, out / "allan.png"),
        "periodogram": fig_periodogram(ra, out / "periodogram.png"),
        "drift": fig_drift(ra, out / "fig10_drift.png", x, y),
    }
