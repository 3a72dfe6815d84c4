"""The signature: statistics computed the same way on a recording and on its simulations.

Every statistic is computed per contiguous time block and averaged over the blocks of a
selection (so a held-out set of alternating blocks is measured like the fit set), on a
selection of features. Std-like statistics are natural logs (their sampling error is then
nearly constant in relative terms); correlations, coefficients and levels are linear.

Centroid residuals ``r`` are each feature's position minus its mean over the block. The
common mode ``cm`` is the mean of ``r`` over the selected features (whole-frame motion:
sync wobble, drift, dropout, vibration); ``dif = r - cm`` is the per-feature part (line
jitter, gray noise, quantization).

Statistics (name: meaning -> the stage of the camera chain it points to)

- ``std_x``, ``std_y``, ``std_area``: the paper's average standard deviations.
- ``cm_std_x/y``: std of the common mode -> whole-frame motion (sync, TBC, mount).
- ``dif_std_x/y``: per-feature std -> per-line timing (jitter) or gray noise.
- ``corr_shared_x``, ``corr_apart_x``: mean correlation of ``dif`` x between features that
  share scan lines / that do not -> line jitter (shared) vs correlated-between-lines jitter.
- ``adev_{x,y}_{tau}``: overlapping Allan deviation of ``cm`` at tau frames.
- ``acf_{x,y}_{lag}``: autocorrelation of ``cm``.
- ``psd_{x,y}_{k}``: mean periodogram of ``cm`` in log-spaced period bands.
- ``psd_peak_{x,y}``: largest periodogram bin of ``cm`` over the median bin -> a periodic
  (line) component vs broadband motion.
- ``step_{x,y}``: largest difference of 1.5 s moving means of ``cm`` -> dropouts, sag.
- ``spatial_rms``, ``radial_coef``: mean residual of the block-mean positions after a pose
  fit through the CameraInfo; rms (px) and the coefficient (px at the farthest feature) of
  the radial part growing as rho^3 -> the lens model.
- ``plate_level``, ``circle_level``, ``noise_plate``, ``noise_circle``,
  ``line_coherence``, ``hcorr``, ``edge_ratio``: pixel domain (see
  :mod:`vps_analysis.gap.measure`) -> video signal amplitude, interference, cable.

References
----------
Seed paper eq. (1) (autocorrelation), sections 3.2.1-3.2.3; D. W. Allan (1966); IEEE
Std 1139 (overlapping Allan deviation).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from vps_centroid.camera import CameraModel
from vps_centroid.target import Target

from .measure import PIXEL_STATS, Observations

__all__ = ["Selection", "StatInfo", "signature", "stat_info", "flog", "log_floor", "LOG_FLOORS", "stat_label",
           "blocks_of", "ADEV_TAUS", "ACF_LAGS"]

ADEV_TAUS = (1, 2, 4, 8, 16, 32, 64, 128)
ACF_LAGS = (1, 2, 4, 8, 16, 32)
N_BANDS = 7
STEP_WINDOW_S = 1.5


@dataclass(frozen=True)
class Selection:
    """Which data a signature is computed on.

    Attributes
    ----------
    blocks : tuple of (start, stop) frame indices (contiguous time blocks)
    features : (K,) int indices into the observations' features
    name : str
    """

    blocks: tuple
    features: tuple
    name: str = "all"

    @property
    def block_len(self) -> int:
        return int(min(b - a for a, b in self.blocks))


def blocks_of(n_frames: int, n_blocks: int) -> list[tuple[int, int]]:
    edges = np.linspace(0, n_frames, n_blocks + 1).round().astype(int)
    return [(int(edges[i]), int(edges[i + 1])) for i in range(n_blocks)]


@dataclass(frozen=True)
class StatInfo:
    name: str
    log: bool
    stage: str
    text: str


def _stage(name: str) -> tuple[str, str]:
    if name.startswith(("cm_std", "adev", "acf", "psd")):
        ax = name.split("_")[1] if not name.startswith(("cm_", "psd_peak")) else name[-1]
        return "frame timing / mount (whole-frame motion)", f"common-mode {ax} motion"
    if name.startswith("step"):
        return "TBC / VCR or mount (one-off step)", f"step in {name[-1]}"
    if name.startswith(("dif_std", "corr")):
        return "line timing (scan-line jitter)", {"dif_std_x": "per-feature x scatter", "dif_std_y":
                                                  "per-feature y scatter", "corr_shared_x":
                                                  "x correlation of features sharing scan lines",
                                                  "corr_apart_x": "x correlation of features on different lines"}[name]
    if name.startswith("std_"):
        return "whole chain (repeatability)", {"std_x": "x repeatability", "std_y": "y repeatability",
                                               "std_area": "area repeatability"}[name]
    if name in ("spatial_rms", "radial_coef"):
        return "lens / camera model (static)", {"spatial_rms": "mean residual after the pose fit",
                                                "radial_coef": "radial (rho^3) residual pattern"}[name]
    return "video signal / digitizer (pixel domain)", {
        "plate_level": "plate gray level", "circle_level": "circle gray level",
        "noise_plate": "gray noise on the plate", "noise_circle": "gray noise in the circles",
        "line_coherence": "noise coherent along video lines", "hcorr": "noise correlation along lines",
        "edge_ratio": "edge width along lines vs across"}.get(name, name)


#: resolution of the std-like statistics (their units): a value is taken as hypot(value,
#: floor) before its log, so a predicted zero (a saturated circle's noise, a motion-free
#: axis) is a small number with an uncertainty, never a division by zero; far below any
#: value a recording or a replica gives (clean weighted centroids: ~3e-3 px per feature)
LOG_FLOORS = {"std_area": 1e-3, "std": 1e-4, "cm": 1e-5, "dif": 1e-5, "adev": 1e-6, "psd": 1e-6, "step": 1e-5,
              "noise": 0.01, "line": 1e-3, "psd_peak": 1e-3}


def log_floor(name: str, gray_scale: float = 1.0) -> float:
    """The floor (in the statistic's units; gray levels for noise: times ``gray_scale``)."""
    if name in LOG_FLOORS:
        return LOG_FLOORS[name]
    if name.startswith("psd_peak"):
        return LOG_FLOORS["psd_peak"]
    f = LOG_FLOORS.get(name.split("_")[0], 1e-9)
    return f * gray_scale if name.startswith("noise") else f


def flog(name: str, value: float, gray_scale: float = 1.0) -> float:
    """log of a std-like statistic above its floor (see :data:`LOG_FLOORS`); periodogram
    bands (px^2) take the floor squared."""
    f = log_floor(name, gray_scale)
    v = float(value)
    if not math.isfinite(v):
        return v
    if name.startswith("psd_") and not name.startswith("psd_peak"):
        return math.log(abs(v) + f * f)
    return math.log(math.hypot(v, f))


def stat_label(name: str, fps: float = 15.0, n_block: int = 0) -> str:
    """A short label of a statistic in words (for plots and tables), e.g. ``psd_x_3`` ->
    "x motion power, periods 1.2-2.5 s"."""
    parts = name.split("_")
    if name.startswith("adev_"):
        return f"{parts[1]} Allan deviation at {int(parts[2]) / fps:.2g} s"
    if name.startswith("acf_"):
        return f"{parts[1]} autocorrelation at {int(parts[2]) / fps:.2g} s"
    if name.startswith("psd_peak"):
        return f"{name[-1]} spectral line strength"
    if name.startswith("psd_"):
        if n_block:
            lo, hi = band_periods_s(n_block, fps)[int(parts[2])]
            return f"{parts[1]} motion power, periods {lo:.2g}-{hi:.2g} s"
        return f"{parts[1]} motion power, band {parts[2]}"
    if name.startswith("step_"):
        return f"largest {name[-1]} step"
    if name.startswith("cm_std"):
        return f"whole-frame {name[-1]} motion (std)"
    return _stage(name)[1]


def stat_info(name: str) -> StatInfo:
    log = name.startswith(("std_", "cm_std", "dif_std", "adev", "psd", "step", "noise_", "line_coh"))
    stage, text = _stage(name)
    return StatInfo(name, log, stage, text)


def _band_edges(n: int, fps: float) -> np.ndarray:
    """Frequency band edges (Hz) from 2 cycles per block to Nyquist, log-spaced."""
    return np.geomspace(2.0 * fps / n, fps / 2.0, N_BANDS + 1)


def band_periods_s(n: int, fps: float) -> list[tuple[float, float]]:
    e = _band_edges(n, fps)
    return [(1.0 / e[k + 1], 1.0 / e[k]) for k in range(N_BANDS)]


def _adev(v: np.ndarray, m: int, c: np.ndarray | None = None) -> np.ndarray:
    """Overlapping Allan deviation of columns of v (F, C) at tau = m frames (``c``: the
    cumulative sums of v with a leading zero row, when already computed)."""
    if c is None:
        c = np.concatenate([np.zeros((1, v.shape[1])), np.cumsum(v, 0)])
    avg = (c[m:] - c[:-m]) / m
    d = avg[m:] - avg[:-m]
    return np.sqrt(0.5 * np.mean(d * d, 0))


def _acf(v: np.ndarray, lags) -> np.ndarray:
    v = v - v.mean(0)
    n = v.shape[0]
    f = np.fft.rfft(v, 2 * n, axis=0)
    ac = np.fft.irfft(f * np.conj(f), axis=0)[:n]
    ac = ac / np.maximum(ac[0], 1e-300)
    return ac[list(lags)]


def _spatial(xy_mean: np.ndarray, ids: np.ndarray, camera: CameraModel, target: Target):
    ok = np.all(np.isfinite(xy_mean), 1)
    if ok.sum() < 6:
        return float("nan"), float("nan")
    obj = target.points()[ids[ok]].astype(np.float64)
    img = xy_mean[ok].reshape(-1, 1, 2)
    good, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.D, flags=cv2.SOLVEPNP_IPPE)
    good, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.D, rvec, tvec, True, cv2.SOLVEPNP_ITERATIVE)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.D)
    e = xy_mean[ok] - proj.reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum(e * e, 1))))
    c = np.array([camera.cx, camera.cy])
    d = xy_mean[ok] - c
    rho = np.linalg.norm(d, axis=1)
    u = d / np.maximum(rho, 1e-9)[:, None]
    er = np.sum(e * u, 1)
    b = (rho / max(rho.max(), 1e-9)) ** 3
    b = b - b.mean()
    coef = float(np.dot(b, er - er.mean()) / max(np.dot(b, b), 1e-12))
    return rms, coef


def signature(obs: Observations, sel: Selection, camera: CameraModel, target: Target, *, xy=None,
              pixel: bool = True, area: bool = True, resample=None, area_arr=None, spatial: bool = True) -> dict:
    """Statistics of ``obs`` (or of positions ``xy`` (F, N, 2) replacing its own) on ``sel``.

    Parameters
    ----------
    obs : Observations
    sel : Selection
    camera, target : for the pose fit of the spatial statistics
    xy : (F, N, 2) float64 px, optional
        Positions to use instead of ``obs.xy`` (a proxy model's).
    pixel : bool
        Include the pixel-domain statistics.
    area : bool
        Include ``std_area``.
    resample : callable(n) -> index array, optional
        Frame resampling within each block (block bootstrap).
    area_arr : (F, N) float64 px^2, optional
        Areas to use instead of ``obs.area`` (a proxy model's).
    spatial : bool
        Include the spatial statistics (a pose fit per call: left out when the positions
        differ from the observations' only by motion, whose block means a pose absorbs).

    Returns
    -------
    dict name -> float
    """
    xy_all = obs.xy if xy is None else xy
    fe = np.asarray(sel.features)
    fps = obs.fps
    acc: dict[str, list] = {}
    ref_rows = obs.ref_xy[fe, 1]
    rad = np.nanmedian(obs.radius_px[fe])
    dy = np.abs(ref_rows[:, None] - ref_rows[None, :])
    iu = np.triu_indices(len(fe), 1)
    shared = dy[iu] < 0.5 * rad
    apart = dy[iu] > 2.5 * rad
    means = []
    for a, b in sel.blocks:
        # a slice (a view) unless resampled: the same values, one copy fewer
        idx = slice(a, b) if resample is None else a + resample(b - a)
        xyb = xy_all[idx][:, fe]
        # (np.nan_to_num and np.nanmean were most of a fit's time; positions hold no inf)
        nanm = np.isnan(xyb)
        has_nan = bool(nanm.any())
        mu = np.nanmean(xyb, 0) if has_nan else xyb.mean(0)
        means.append((mu, b - a))
        r = xyb - mu
        if has_nan:
            r[nanm] = 0.0
        cm = r.mean(1)
        dif = r - cm[:, None]
        n = r.shape[0]
        s = acc.setdefault
        sd = r.std(0)
        s("std_x", []).append(flog("std_x", sd[:, 0].mean()))
        s("std_y", []).append(flog("std_y", sd[:, 1].mean()))
        if area:
            ar_all = obs.area if area_arr is None else area_arr
            s("std_area", []).append(flog("std_area", float(np.nanmean(np.nanstd(ar_all[idx][:, fe], 0)))))
        cs = cm.std(0)
        s("cm_std_x", []).append(flog("cm_std_x", cs[0]))
        s("cm_std_y", []).append(flog("cm_std_y", cs[1]))
        ds = dif.std(0)
        s("dif_std_x", []).append(flog("dif_std_x", ds[:, 0].mean()))
        s("dif_std_y", []).append(flog("dif_std_y", ds[:, 1].mean()))
        dx = dif[:, :, 0]
        z = (dx - dx.mean(0)) / np.maximum(dx.std(0), 1e-12)
        # einsum, not a BLAS product: a threaded BLAS spin-waits on a loaded machine (it was
        # most of each fit evaluation's CPU time on 2 shared cores)
        cc = np.einsum("tj,tk->jk", z, z) / n
        if shared.any():
            s("corr_shared_x", []).append(float(cc[iu][shared].mean()))
        if apart.any():
            s("corr_apart_x", []).append(float(cc[iu][apart].mean()))
        ccm = np.concatenate([np.zeros((1, 2)), np.cumsum(cm, 0)])
        for m in ADEV_TAUS:
            if 4 * m <= n:
                ad = _adev(cm, m, ccm)
                s(f"adev_x_{m}", []).append(flog("adev", ad[0]))
                s(f"adev_y_{m}", []).append(flog("adev", ad[1]))
        lags = [L for L in ACF_LAGS if L < n // 4]
        if lags:
            ac = _acf(cm, lags)
            for j, L in enumerate(lags):
                s(f"acf_x_{L}", []).append(float(ac[j, 0]))
                s(f"acf_y_{L}", []).append(float(ac[j, 1]))
        f = np.fft.rfftfreq(n, 1.0 / fps)
        p = np.abs(np.fft.rfft(cm - cm.mean(0), axis=0)) ** 2 / n
        edges = _band_edges(sel.block_len, fps)
        for k in range(N_BANDS):
            m_ = (f >= edges[k]) & (f < edges[k + 1] if k < N_BANDS - 1 else f <= edges[k + 1] + 1e-9)
            if m_.any():
                s(f"psd_x_{k}", []).append(flog("psd_x", float(p[m_, 0].mean())))
                s(f"psd_y_{k}", []).append(flog("psd_y", float(p[m_, 1].mean())))
        if p.shape[0] > 8:
            # line vs broadband: largest bin over the median bin (a sinusoid's line stands out)
            pk = p[1:].max(0) / np.maximum(np.median(p[1:], 0), 1e-30)
            s("psd_peak_x", []).append(flog("psd_peak_x", float(pk[0])))
            s("psd_peak_y", []).append(flog("psd_peak_y", float(pk[1])))
        w = max(2, int(round(STEP_WINDOW_S * fps)))
        if n > 3 * w:
            c = ccm
            mv = (c[w:] - c[:-w]) / w
            d = np.abs(mv[w:] - mv[:-w]).max(0)
            s("step_x", []).append(flog("step_x", d[0]))
            s("step_y", []).append(flog("step_y", d[1]))
        if pixel:
            for k in PIXEL_STATS:
                if k == "edge_ratio" and obs.fuzz is not None:
                    # the selection's own circles (a feature split holds edges out too)
                    fh, fv = obs.fuzz["h"][idx][:, fe], obs.fuzz["v"][idx][:, fe]
                    ok = np.isfinite(fh) & np.isfinite(fv)
                    cnt = ok.sum(1)
                    rows = cnt > 0
                    sv = np.where(ok, fv, 0.0).sum(1)[rows]
                    v = np.where(ok, fh, 0.0).sum(1)[rows] / np.where(sv > 0, sv, np.nan)
                else:
                    v = obs.pix[k][idx]
                v = v[np.isfinite(v)]
                if v.size:
                    val = float(v.mean())
                    s(k, []).append(flog(k, val, obs.gray_scale) if stat_info(k).log else val)
    out = {k: float(sum(v) / len(v)) for k, v in acc.items()}
    if not spatial:
        return out
    wsum = sum(w for _, w in means)
    mu = sum(m * w for m, w in means) / wsum
    rms, coef = _spatial(mu, obs.ids[fe], camera, target)
    if math.isfinite(rms):
        out["spatial_rms"] = rms
        out["radial_coef"] = coef
    return out
