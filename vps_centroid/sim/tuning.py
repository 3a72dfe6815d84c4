"""Measuring what the simulator gives: the repeatability statistics of section 3.2.2.

:func:`measure_stationary` runs a stationary target through a chain of effects and
measures, from the images, every feature's centroid and area per frame with the binary
estimator (the paper's) and, as an independent cross-check, OpenCV's thresholded
connected-component centroid. :func:`summarize` turns those series into the paper's
numbers (std of x, y and area averaged over the features, autocorrelation, the effect of
averaging blocks of M images, the dominant period).

``python -m vps_centroid.sim.tuning`` prints the preset table (the tuning result written
down in :mod:`vps_centroid.sim.presets`).

References
----------
Seed paper section 3.2.2 (eq. 1 autocorrelation, eq. 2 significance, Fig. 7 averaging).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ParameterError
from ..extract import estimate_windows, gray_levels
from .scene import Scene, full_scale
from .simulator import Simulator

__all__ = ["Series", "measure_stationary", "summarize", "autocorrelation", "block_std", "dominant_period",
           "measure_placements", "coupling_study"]


@dataclass(frozen=True)
class Series:
    """Per-frame measurements of every feature.

    Attributes
    ----------
    x, y, area : (F, N) float64
        Binary-estimator centroid (px) and pixel count (px^2).
    cv_x, cv_y, cv_area : (F, N) float64
        OpenCV thresholded connected-component centroid and area (NaN when unmatched).
    truth : (N, 2) float64
        True projected centres (px).
    fps : float
    """

    x: np.ndarray
    y: np.ndarray
    area: np.ndarray
    cv_x: np.ndarray
    cv_y: np.ndarray
    cv_area: np.ndarray
    truth: np.ndarray
    fps: float


def measure_stationary(scene: Scene, effects, n_frames: int, *, seed=0, opencv: bool = True) -> Series:
    """Run ``n_frames`` of a stationary scene and measure every visible feature.

    The binary centroid is computed on each feature's formation region with
    :func:`vps_centroid.extract.estimate_windows` (the extractor's own arithmetic) at a
    fixed threshold: ``extract``'s ``auto`` threshold (midway between the histogram's plate
    and circle modes, section 3.2.1) found on the first frame, so it follows gain and
    level changes made by the signal effects.
    """
    sim = Simulator(scene, effects, seed=seed)
    form = sim.formation(0)
    vis = form.visible[form.index]
    ids = form.index[vis]
    origins = form.origins[vis]
    h, w = form.shape
    plate, circle = scene.levels
    bright = circle > plate
    thr = None
    truth = form.centres_px[ids]
    F, N = int(n_frames), len(ids)
    out = {k: np.full((F, N), np.nan) for k in ("x", "y", "area", "cv_x", "cv_y", "cv_area")}
    rows = origins[:, 1, None] + np.arange(h)[None, :]
    cols = origins[:, 0, None] + np.arange(w)[None, :]
    for n, frame in enumerate(sim.run(F)):
        img = frame.image
        if thr is None:
            lv = gray_levels(img, polarity="bright" if bright else "dark")
            fs = full_scale(scene.dtype, scene.bit_depth)
            thr = lv.threshold if lv is not None else 0.5 * (plate + circle) * fs / 255.0
        win = img[rows[:, :, None], cols[:, None, :]]
        xy, area = estimate_windows(win, estimator="binary", threshold=thr, background=plate, foreground=circle,
                                    polarity="bright" if bright else "dark")
        out["x"][n] = xy[:, 0] + origins[:, 0]
        out["y"][n] = xy[:, 1] + origins[:, 1]
        out["area"][n] = area
        if opencv:
            t = math.ceil(thr) - 1 if bright else math.floor(thr)
            mode = cv2.THRESH_BINARY if bright else cv2.THRESH_BINARY_INV
            src = img if img.dtype == np.uint8 else img.astype(np.float32)
            _, b = cv2.threshold(src, t, 255, mode)
            nlab, _, stats, cents = cv2.connectedComponentsWithStats(b.astype(np.uint8), connectivity=8)
            if nlab > 1:
                c = cents[1:]
                d = np.linalg.norm(c[None, :, :] - truth[:, None, :], axis=2)
                j = d.argmin(axis=1)
                ok = d[np.arange(N), j] < 3.0
                out["cv_x"][n, ok] = c[j[ok], 0]
                out["cv_y"][n, ok] = c[j[ok], 1]
                out["cv_area"][n, ok] = stats[1:, cv2.CC_STAT_AREA][j[ok]]
    return Series(truth=truth, fps=scene.fps, **out)


def autocorrelation(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Paper eq. (1): r(u) = sum_{i=1}^{N-M} (x_i - m)(x_{i+u} - m) / (N s^2), u = 0..M.

    x : (F,) or (F, N) (each column separately). Returns (M + 1,) or (M + 1, N)."""
    a = np.asarray(x, dtype=np.float64)
    one = a.ndim == 1
    a = a.reshape(a.shape[0], -1)
    F = a.shape[0]
    M = int(max_lag)
    if not 0 <= M < F:
        raise ParameterError(f"max_lag must be in [0, {F - 1}], got {max_lag!r}")
    d = a - a.mean(axis=0)
    var = (d * d).mean(axis=0)
    r = np.full((M + 1, a.shape[1]), np.nan)
    ok = var > 0                                          # a constant column has no autocorrelation
    for u in range(M + 1):
        r[u, ok] = (d[: F - M, ok] * d[u: F - M + u, ok]).sum(axis=0) / (F * var[ok])
    return r[:, 0] if one else r


def block_std(x: np.ndarray, block: int) -> np.ndarray:
    """Std of the means of consecutive blocks of ``block`` frames (Fig. 7), per column."""
    a = np.asarray(x, dtype=np.float64)
    a = a.reshape(a.shape[0], -1)
    nb = a.shape[0] // int(block)
    if nb < 2:
        raise ParameterError(f"need at least 2 blocks of {block}, got {a.shape[0]} frames")
    m = a[: nb * block].reshape(nb, block, -1).mean(axis=1)
    return m.std(axis=0, ddof=1)


def dominant_period(x: np.ndarray, *, min_period: float = 10.0) -> float:
    """Period (frames) of the strongest spectral line of the feature-mean series, ignoring
    periods shorter than ``min_period``; NaN when the series is too short."""
    a = np.asarray(x, dtype=np.float64)
    a = a.reshape(a.shape[0], -1)
    m = a.mean(axis=1)
    m = m - m.mean()
    F = len(m)
    if F < 4 * min_period:
        return math.nan
    pad = 8 * F                                          # zero-padded: periods between the FFT bins
    spec = np.abs(np.fft.rfft(m * np.hanning(F), n=pad)) ** 2
    f = np.fft.rfftfreq(pad)
    ok = (f > 0) & (f <= 1.0 / min_period)
    if not ok.any() or np.ptp(m) < 1e-9:
        return math.nan
    k = np.nonzero(ok)[0][np.argmax(spec[ok])]
    return float(1.0 / f[k])


def summarize(s: Series, *, max_lag: int = 30, block: int = 32) -> dict:
    """The paper's numbers from a :class:`Series`: means over the features of the std of x,
    y, area (binary and OpenCV), the block-of-``block`` std reduction, the autocorrelation
    of x at lags up to ``max_lag`` (mean over features), and the dominant periods."""
    def fmean(a):
        a = np.asarray(a, dtype=np.float64)
        return float(np.nanmean(a)) if np.isfinite(a).any() else math.nan

    def fstd(a):
        a = np.asarray(a, dtype=np.float64)
        if not np.isfinite(a).any():
            return np.full(a.shape[1], np.nan)
        ok = np.isfinite(a).sum(axis=0) > 1
        out = np.full(a.shape[1], np.nan)
        out[ok] = np.nanstd(a[:, ok], axis=0, ddof=1)
        return out

    def fmeancol(a):
        a = np.asarray(a, dtype=np.float64)
        ok = np.isfinite(a).any(axis=0)
        out = np.full(a.shape[1], np.nan)
        out[ok] = np.nanmean(a[:, ok], axis=0)
        return out
    out = {
        "frames": int(s.x.shape[0]), "features": int(s.x.shape[1]),
        "std_x": fmean(fstd(s.x)),
        "std_y": fmean(fstd(s.y)),
        "std_area": fmean(fstd(s.area)),
        "cv_std_x": fmean(fstd(s.cv_x)),
        "cv_std_y": fmean(fstd(s.cv_y)),
        "cv_std_area": fmean(fstd(s.cv_area)),
        "mean_error_x": fmean(fmeancol(s.x) - s.truth[:, 0]),
        "mean_error_y": fmean(fmeancol(s.y) - s.truth[:, 1]),
    }
    moving = out["std_x"] > 1e-9 and out["std_y"] > 1e-9
    F = s.x.shape[0]
    if F >= 2 * block and moving:
        for ax in ("x", "y"):
            b = block_std(getattr(s, ax), block)
            one = np.nanstd(getattr(s, ax), axis=0, ddof=1)
            out[f"block{block}_reduction_{ax}"] = float(1.0 - np.nanmean(b) / np.nanmean(one))
    else:
        out[f"block{block}_reduction_x"] = out[f"block{block}_reduction_y"] = math.nan
    if F > max_lag + 10 and moving:
        for ax in ("x", "y", "area"):
            r = autocorrelation(getattr(s, ax), max_lag)
            out[f"acf_{ax}"] = (np.nanmean(r, axis=1) if np.isfinite(r).any() else r[:, 0]).tolist()
    for ax in ("x", "y", "area"):
        out[f"period_{ax}_frames"] = dominant_period(getattr(s, ax))
    return out


def measure_placements(preset: str, *, n_frames: int, placements: int, seed: int = 0, radius_px: float = 15.0,
                       opencv: bool = True, max_lag: int = 30, blur_sigma_px: float = 0.0) -> dict:
    """Summaries of a preset at ``placements`` random sub-pixel placements of the 6 x 6 target
    (each placement gives every feature its own sub-pixel phase), with their spread.
    ``blur_sigma_px``: optical blur of the scene (Gaussian PSF, px; 0 = sharp)."""
    from .presets import preset_effects
    rng = np.random.default_rng(seed)
    runs = []
    for p in range(int(placements)):
        off = tuple(rng.uniform(0.0, 1.0, 2))
        scene = Scene.stationary(radius_px=radius_px, offset_px=off, blur_sigma_px=blur_sigma_px)
        ser = measure_stationary(scene, preset_effects(preset), n_frames, seed=seed * 1000 + p, opencv=opencv)
        runs.append(summarize(ser, max_lag=max_lag))
    keys = ["std_x", "std_y", "std_area", "cv_std_x", "cv_std_y", "cv_std_area", "block32_reduction_x",
            "block32_reduction_y", "period_x_frames", "period_y_frames"]
    res = {"preset": preset, "frames": n_frames, "placements": placements, "radius_px": radius_px,
           "blur_sigma_px": float(blur_sigma_px)}
    for k in keys:
        v = np.array([r.get(k, math.nan) for r in runs], dtype=np.float64)
        res[k] = float(np.nanmean(v))
        res[k + "_min"] = float(np.nanmin(v))
        res[k + "_max"] = float(np.nanmax(v))
    acf = np.array([r["acf_x"] for r in runs if "acf_x" in r])
    if acf.size and acf.ndim == 2:
        res["acf_x"] = acf.mean(axis=0).tolist()
    return res


def main(argv=None) -> int:
    from .presets import PAPER, PRESETS
    ap = argparse.ArgumentParser(prog="python -m vps_centroid.sim.tuning",
                                 description="Measure the presets against section 3.2.2.")
    ap.add_argument("--presets", nargs="*", default=[p for p in PRESETS if p != "vcr"])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--placements", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    ap.add_argument("--blur-px", type=float, default=0.0, help="optical blur of the scene (Gaussian PSF sigma, px)")
    ap.add_argument("--coupling", action="store_true",
                    help="instead: the binary y response to horizontal-only motion against optical blur")
    a = ap.parse_args(argv)
    if a.coupling:
        res = coupling_study(n_frames=a.frames, placements=a.placements, seed=a.seed)
        for row in res["rows"]:
            print(f"blur {row['blur_sigma_px']:.2f} px  std x {row['std_x']:.4f}  y {row['std_y']:.4f}  "
                  f"y/x {row['ratio']:.3f}  single circles y/x p10 {row['ratio_p10']:.2f} median "
                  f"{row['ratio_median']:.2f} p90 {row['ratio_p90']:.2f}", file=sys.stdout, flush=True)
        _write_json(a.json, res)
        return 0
    results = []
    for p in a.presets:
        r = measure_placements(p, n_frames=a.frames, placements=a.placements, seed=a.seed, blur_sigma_px=a.blur_px)
        results.append(r)
        ref = PAPER.get(p, {})
        print(f"{p:14s} std x {r['std_x']:.4f} [{r['std_x_min']:.4f}-{r['std_x_max']:.4f}] (paper "
              f"{ref.get('std_x', float('nan')):.4f})  y {r['std_y']:.4f} [{r['std_y_min']:.4f}-"
              f"{r['std_y_max']:.4f}] ({ref.get('std_y', float('nan')):.4f})  area {r['std_area']:.3f} "
              f"[{r['std_area_min']:.3f}-{r['std_area_max']:.3f}] ({ref.get('std_area', float('nan')):.3f})  "
              f"cv x/y/area {r['cv_std_x']:.4f}/{r['cv_std_y']:.4f}/{r['cv_std_area']:.3f}  "
              f"M=32 cut x {r['block32_reduction_x']:.2f} y {r['block32_reduction_y']:.2f}  "
              f"period x {r['period_x_frames']:.0f}", file=sys.stdout, flush=True)
    _write_json(a.json, results)
    return 0


def _write_json(path, data) -> None:
    if path:
        with open(path, "w") as fh:
            json.dump(data, fh, indent=2)


def coupling_study(*, blurs=(0.0, 0.3, 0.5, 0.7, 1.0, 1.5), n_frames: int = 300, placements: int = 4,
                   sigma_x_px: float = 0.022, seed: int = 0, radius_px: float = 15.0) -> dict:
    """The binary centroid's axis coupling against optical blur: purely horizontal white
    whole-frame motion (``Vibration(sigma_x_px, 0)``), std of the measured y over std of x,
    mean over the features of ``placements`` random placements of the 6 x 6 target (the same
    placements and draws at every blur), with the spread of the ratio over single circles.

    References
    ----------
    Seed paper section 3.2.2.2 (board-driven sync: std y 0.0076 against x 0.0221 px).
    """
    from .effects import Vibration
    rng = np.random.default_rng(seed)
    offs = [tuple(rng.uniform(0.0, 1.0, 2)) for _ in range(int(placements))]
    rows = []
    for b in blurs:
        sx, sy, ratios = [], [], []
        for p, off in enumerate(offs):
            scene = Scene.stationary(radius_px=radius_px, offset_px=off, blur_sigma_px=b)
            ser = measure_stationary(scene, [Vibration(sigma_x_px=sigma_x_px, sigma_y_px=0.0)], n_frames,
                                     seed=seed * 1000 + p, opencv=False)
            fx, fy = np.std(ser.x, axis=0, ddof=1), np.std(ser.y, axis=0, ddof=1)
            sx.append(fx.mean())
            sy.append(fy.mean())
            ratios.append(fy / fx)
        r = np.concatenate(ratios)
        rows.append({"blur_sigma_px": float(b), "std_x": float(np.mean(sx)), "std_y": float(np.mean(sy)),
                     "ratio": float(np.mean(sy) / np.mean(sx)), "ratio_p10": float(np.percentile(r, 10)),
                     "ratio_median": float(np.median(r)), "ratio_p90": float(np.percentile(r, 90))})
    return {"sigma_x_px": sigma_x_px, "frames": n_frames, "placements": placements, "rows": rows}


if __name__ == "__main__":
    sys.exit(main())


def vcr_study(*, n_frames: int = 25000, seed: int = 0, radius_px: float = 15.0, block: int = 25) -> dict:
    """Section 3.2.2.4 from the ``vcr`` preset: std of x over ``n_frames``, the drift period
    from ``block``-frame averages (the paper: 400 groups of 25), and the y drop (depth, length)."""
    from .presets import preset_effects
    scene = Scene.stationary(radius_px=radius_px, offset_px=(0.3, 0.6))
    ser = measure_stationary(scene, preset_effects("vcr"), n_frames, seed=seed, opencv=False)
    mx = ser.x.mean(axis=1)
    my = ser.y.mean(axis=1)
    nb = n_frames // block
    bx = mx[: nb * block].reshape(nb, block).mean(axis=1)
    by = my[: nb * block].reshape(nb, block).mean(axis=1)
    base = np.median(by)
    low = by < base - 0.5
    drop_blocks = int(low.sum())
    depth = float(np.median(by[low]) - base) if drop_blocks else 0.0
    return {
        "frames": n_frames,
        "std_x": float(np.std(ser.x, axis=0, ddof=1).mean()),
        "drift_period_frames": dominant_period(bx, min_period=20) * block,
        "drop_y_px": depth,
        "drop_duration_s": drop_blocks * block / scene.fps,
        "block32_reduction_x": float(1.0 - np.mean(block_std(ser.x, 32)) / np.mean(np.std(ser.x, axis=0, ddof=1))),
        "acf_x_min_to_500": float(autocorrelation(mx, 500).min()),
    }


def radius_study(*, radii=(28.0, 42.0, 56.0, 70.0, 84.0), preset: str = "camera_sync", n_frames: int = 400,
                 placements: int = 2, seed: int = 0) -> dict:
    """Section 3.2.4 (Fig. 11) from the simulator: std of x and y against circle radius for a
    2 x 2 target near the image centre, and the slopes of log std against log radius."""
    from ..target import Target
    from .presets import preset_effects
    rng = np.random.default_rng(seed)
    tgt = Target(2, 2, 0.0265, 0.01)                   # pitch / radius as the default target
    sx, sy = [], []
    for r in radii:
        vx, vy = [], []
        for p in range(placements):
            scene = Scene.stationary(radius_px=r, target=tgt, offset_px=tuple(rng.uniform(0, 1, 2)))
            s = summarize(measure_stationary(scene, preset_effects(preset), n_frames, seed=seed + p, opencv=False))
            vx.append(s["std_x"])
            vy.append(s["std_y"])
        sx.append(float(np.mean(vx)))
        sy.append(float(np.mean(vy)))
    lr = np.log(np.asarray(radii))
    slope_x = float(np.polyfit(lr, np.log(sx), 1)[0])
    slope_y = float(np.polyfit(lr, np.log(sy), 1)[0])
    return {"preset": preset, "radii_px": list(radii), "std_x": sx, "std_y": sy, "slope_x": slope_x,
            "slope_y": slope_y}
