"""Residual mode decomposition: where an unexplained gap lies, in physical modes.

When no catalogue effect explains a recording, its feature positions still say *how* they
move. The residual ``r[f, n] = xy[f, n] - (the mean of feature n over its time block)``
(F frames x N features x 2) is fitted, frame by frame, by least squares on the linear modes
of a rigid/affine image motion about the features' centre ``(xc, yc)``:

- ``translation``: ``(tx, ty)``, every feature alike;
- ``rotation``: ``w(t) * (-(y - yc), x - xc)``; about a point ``p`` it is this plus the
  translation ``w * (-(yc - py), xc - px)``, so regressing the fitted translation on ``w``
  over the frames gives the point (and that translation is counted as the rotation's);
- ``scale``: ``s(t) * (x - xc, y - yc)``; about ``p`` plus ``s * (xc - px, yc - py)``, idem;
- ``row shift``: ``k(t) * (y - yc)`` in x only (a row-dependent shift: a rolling shutter
  or a skewed line timing; the part of it a rotation also has is the rotation's when the
  matching y term ``x - xc`` is there);
- ``per line``: after those, the mean x residual of features that share image rows (line
  jitter-like: rows move together but not linearly in y);
- ``per feature``: what is left (independent per feature: noise, or motion no mode has).

Each mode's energy (sum of squares of its fitted displacement) is measured on the recording
and on every baseline replica; its share is its excess over the replicas' mean energy
divided by the total excess, so the baseline's own noise (per feature, mostly) is not
counted. Each mode's time series (``w``, ``s``, ``k``, the translation, the per-line mean)
gives its period: the best single sinusoid over periods from 2.5 frames to half the
recording (:func:`vps_analysis.gap.diagnose._sine_fit`'s search, passed in), or its
correlation time when no line stands out.

Written by hand (a small least-squares basis): no library decomposes centroid motion this
way.
"""
from __future__ import annotations

import numpy as np

__all__ = ["MODES", "decompose", "mode_sentence"]

MODES = ("translation", "rotation", "scale", "row shift", "per line", "per feature")
#: features whose y differ by less than this many radii share image rows (one "line" group)
ROW_GROUP_RADII = 1.0


def _residual(xy: np.ndarray, blocks) -> np.ndarray:
    r = np.full_like(xy, np.nan)
    for a, b in blocks:
        r[a:b] = xy[a:b] - np.nanmean(xy[a:b], 0)
    return np.nan_to_num(r)


def _groups(y: np.ndarray, radius: float) -> np.ndarray:
    """Group index of each feature: features on the same image rows (sorted y, a gap of more
    than ``ROW_GROUP_RADII`` radii starts a new group)."""
    o = np.argsort(y)
    g = np.zeros(y.size, int)
    gap = np.diff(y[o]) > ROW_GROUP_RADII * radius
    g[o] = np.concatenate([[0], np.cumsum(gap)])
    return g


def _fit_modes(r: np.ndarray, ref: np.ndarray, radius: float) -> dict:
    """Energies (sum of squares) and time series of each mode of one residual (F, N, 2)."""
    F, N, _ = r.shape
    xc, yc = ref.mean(0)
    X, Y = ref[:, 0] - xc, ref[:, 1] - yc
    one, zero = np.ones(N), np.zeros(N)
    # columns over the stacked (x of N features, y of N features)
    cols = {"tx": np.r_[one, zero], "ty": np.r_[zero, one], "rot": np.r_[-Y, X], "scale": np.r_[X, Y],
            "shear": np.r_[Y, zero]}
    A = np.stack(list(cols.values()), 1)                                  # (2N, 5)
    V = np.concatenate([r[:, :, 0], r[:, :, 1]], 1).T                     # (2N, F)
    C, *_ = np.linalg.lstsq(A, V, rcond=None)                             # (5, F)
    tx, ty, w, s, k = C
    # the rotation / scale centres: the translation explained by w and s over the frames
    R = np.stack([w, s], 1)
    cx_, *_ = np.linalg.lstsq(R, tx, rcond=None) if np.any(R) else (np.zeros(2),)
    cy_, *_ = np.linalg.lstsq(R, ty, rcond=None) if np.any(R) else (np.zeros(2),)
    # tx = -w (yc - py) + s (xc - px); ty = w (xc - px) + s (yc - py)
    rot_p = (xc - cy_[0], yc + cx_[0])
    sc_p = (xc - cx_[1], yc - cy_[1])
    t_rot = np.stack([cx_[0] * w, cy_[0] * w], 1)
    t_sc = np.stack([cx_[1] * s, cy_[1] * s], 1)
    t_rest = np.stack([tx, ty], 1) - t_rot - t_sc
    e = {"translation": float(np.sum(t_rest ** 2) * N),
         "rotation": float(np.sum((np.outer(w, cols["rot"]) + np.repeat(t_rot, N, 1)) ** 2)),
         "scale": float(np.sum((np.outer(s, cols["scale"]) + np.repeat(t_sc, N, 1)) ** 2)),
         "row shift": float(np.sum(np.outer(k, cols["shear"]) ** 2))}
    res = V - A @ C                                                       # (2N, F)
    rx = res[:N].T                                                        # (F, N)
    g = _groups(ref[:, 1], radius)
    line = np.zeros_like(rx)
    series_line = np.zeros(F)
    for gi in np.unique(g):
        m = g == gi
        if m.sum() >= 2:
            line[:, m] = rx[:, m].mean(1, keepdims=True)
    e["per line"] = float(np.sum(line ** 2))
    e["per feature"] = float(np.sum(res ** 2) - e["per line"])
    if np.any(line):
        series_line = line[:, np.argmax(np.sum(line ** 2, 0))]
    series = {"translation": t_rest[:, int(np.argmax(np.sum(t_rest ** 2, 0)))], "rotation": w, "scale": s,
              "row shift": k, "per line": series_line}
    return {"energy": e, "series": series, "rotation_point": rot_p, "scale_point": sc_p}


def decompose(rec_xy: np.ndarray, rep_xys, t_s: np.ndarray, blocks, ref_xy: np.ndarray, radius_px: float,
              sine_fit) -> dict:
    """Split the recording's residual motion into :data:`MODES`.

    Parameters
    ----------
    rec_xy : (F, N, 2) px, the recording's positions
    rep_xys : list of (F, N, 2), the baseline replicas' positions (same features)
    t_s : (F,) s, frame times
    blocks : [(a, b)], the time blocks (each block's mean is removed)
    ref_xy : (N, 2) px, the features' mean positions
    radius_px : float, a typical circle radius (groups features into rows)
    sine_fit : callable(t, v, periods) -> (period, amplitude, phase)

    Returns
    -------
    dict: ``shares`` {mode: fraction of the excess residual energy}, ``top`` (the largest
    mode), ``period_s`` {mode: period of its time series, or None}, ``rotation_point`` and
    ``scale_point`` (px), ``excess_energy`` (px^2, summed over frames and features).
    """
    ok = np.all(np.isfinite(ref_xy), 1)
    rec = _fit_modes(_residual(rec_xy[:, ok], blocks), ref_xy[ok], radius_px)
    base = [_fit_modes(_residual(x[:, ok], blocks), ref_xy[ok], radius_px)["energy"] for x in rep_xys]
    ex = {m: max(rec["energy"][m] - (float(np.mean([b[m] for b in base])) if base else 0.0), 0.0) for m in MODES}
    tot = sum(ex.values())
    shares = {m: (ex[m] / tot if tot > 0 else 0.0) for m in MODES}
    top = max(MODES, key=lambda m: shares[m])
    T = float(t_s[-1] - t_s[0]) if len(t_s) > 1 else 0.0
    fps = (len(t_s) - 1) / T if T > 0 else 1.0
    periods = np.geomspace(2.5 / fps, max(T / 2, 5.0 / fps), 300)
    per = {}
    for m, v in rec["series"].items():
        per[m] = float(sine_fit(t_s, v - v.mean(), periods)[0]) if np.any(v) and shares[m] > 0.05 else None
    per["per feature"] = None
    return {"shares": shares, "top": top, "period_s": per, "rotation_point": [float(v) for v in rec["rotation_point"]],
            "scale_point": [float(v) for v in rec["scale_point"]], "excess_energy": float(tot)}


def mode_sentence(m: dict) -> str:
    """``the residual is 93 % a rotation about (160, 120) px with a period of 6.8 s``."""
    top = m["top"]
    what = {"translation": "a common translation", "rotation": "a rotation about ({:.0f}, {:.0f}) px",
            "scale": "a scale change about ({:.0f}, {:.0f}) px", "row shift": "a row-dependent shift in x",
            "per line": "a shift shared by features on the same lines", "per feature": "independent per feature"}[top]
    if top == "rotation":
        what = what.format(*m["rotation_point"])
    elif top == "scale":
        what = what.format(*m["scale_point"])
    p = m["period_s"].get(top)
    tail = f" with a period of {p:.3g} s" if p else ""
    return f"the residual is {100 * m['shares'][top]:.0f} % {what}{tail}"
