"""``rolling_shutter``: see :class:`RollingShutter` (physics, parameters, what it moves) and
``GAP`` (its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, FitPlan, GapModel, check

__all__ = ["RollingShutter", "TIME_CONTINUOUS"]

#: largest line time accepted (s): 1 ms per row, a frame of 480 rows read out in 0.48 s
MAX_LINE_TIME_S = 1e-3

#: built-in motion effects whose ``frame_shifts`` is a function of time once their first
#: draws (a phase) are made, so they can be evaluated at any row's time exactly; a user's
#: effect says so with a class attribute ``time_continuous = True``. Others (random
#: ``vibration``, the ``dropout`` window, which depends on the recording's span) are
#: sampled at the frame times and interpolated linearly between frames.
TIME_CONTINUOUS = ("sync_wobble", "slow_drift")


@dataclass(frozen=True)
class RollingShutter(Effect):
    """A CMOS rolling shutter: row ``j`` is exposed ``j * line_time_s`` after row 0.

    Every whole-frame motion of the image (``sync_wobble``, ``slow_drift``, ``vibration``,
    ``dropout``, a user's motion effect with ``frame_shifts``) is sampled per row at that
    row's own time ``t_n + j * line_time_s`` (``t_n`` = the frame's time = row 0), and each
    row is area-sampled where its shift puts it (the per-scan-line look-ups of
    :class:`~vps_centroid.sim.formation.Formation`, in x and in y). Periodic effects
    (:data:`TIME_CONTINUOUS`) are evaluated at the row times exactly; random ones are
    sampled at the frame times as without the shutter and interpolated linearly between
    frames (the rows of the last frame past its time hold its value). Per-scan-line effects
    (``line_jitter``) are per row already and unchanged. The frame's truth
    (``shift_px``) stays the row-0 value. ``line_time_s = 0`` gives the image without a
    rolling shutter, byte for byte. The scene's own pose motion is not resampled per row
    (poses are per frame).

    Its place in a diagnosis: the shutter is the effect, a whole-frame motion its input, and
    the gap model takes that input from the recording (its measured motion). The diagnosis
    orders the effects it names by their share of the gap. Against a baseline without the
    motion, the motion is itself unmodelled and the larger share (a 0.1 px vibration against
    the ~0.005 px row lag of 100 us), so it is named first (``vibration, rolling_shutter``):
    the order tells what to model first, and the shutter cannot be modelled without the
    motion. Against a baseline that has the motion (``gap --baseline sim.yaml`` with the
    mount's vibration; ``vibration``'s band-limited option for a mount's resonance) the
    shutter is what is left, and it is named first (test/gap/test_rolling_shutter_gap.py).

    Moves: a feature's motion is delayed by ``line_time_s`` times its centre row, so
    features on different rows move with a phase lag ``2 pi f dr line_time_s`` at motion
    frequency ``f`` (their difference is a row-dependent shear); a shift during the frame
    also shears each circle (a small change of its shape).

    Parameters
    ----------
    line_time_s : float
        Time from one row's exposure to the next's (s), in [0, 0.001]; typical CMOS sensors
        10-30 us.
    """

    name: ClassVar[str] = "rolling_shutter"
    stage: ClassVar[str] = "motion"
    line_time_s: float = 20e-6

    def __post_init__(self):
        check("rolling_shutter.line_time_s", self.line_time_s, lo=0.0, hi=MAX_LINE_TIME_S)

    def row_times(self, t_frames_s: np.ndarray, n_rows: int) -> np.ndarray:
        """(F, H) exposure time (s) of every row of every frame."""
        t = np.asarray(t_frames_s, dtype=np.float64)
        return t[:, None] + np.arange(n_rows)[None, :] * float(self.line_time_s)

    def row_shifts(self, motion, t_frames_s: np.ndarray, n_rows: int) -> np.ndarray:
        """(F, H, 2) float64 (dx, dy) px of every row: the sum over ``motion`` (pairs of a
        motion effect with ``frame_shifts`` and a fresh generator of its stream, the one the
        frame-time shifts are drawn from) evaluated at the row times, in the given order."""
        t = np.asarray(t_frames_s, dtype=np.float64)
        tr = self.row_times(t, n_rows)
        total = np.zeros(tr.shape + (2,))
        for e, rng in motion:
            if getattr(e, "time_continuous", e.name in TIME_CONTINUOUS):
                total += e.frame_shifts(tr.reshape(-1), rng).reshape(tr.shape + (2,))
            else:
                fs = e.frame_shifts(t, rng)
                total += np.stack([np.interp(tr, t, fs[:, a]) for a in (0, 1)], axis=-1)
        return total


# -- gap diagnosis ------------------------------------------------------------------------
#: the motion's rate is differentiated spectrally with a cosine taper over this span of the
#: Nyquist frequency (exact below 0.6 Nyquist: 4.5 Hz at 15 frames/s)
RATE_TAPER = (0.6, 0.9)
#: a rolling shutter is a candidate when its direct estimate stands this many null standard
#: deviations out (the null: the same regression on the motion's rate shifted in time)
SCREEN_Z = 5.0
#: time shifts (frames) of the null: beyond any correlation time of a whole-frame motion
#: a block of this recording holds
NULL_MIN_SHIFT = 20
NULL_SHIFTS = 24


def motion_rate(v: np.ndarray, fps: float) -> np.ndarray:
    """(F, 2) px/s rate of a whole-frame motion (F, 2) px sampled at ``fps``: spectral
    derivative of its even extension (no end jump), tapered near Nyquist (:data:`RATE_TAPER`)."""
    v = np.asarray(v, dtype=np.float64)
    n = v.shape[0]
    e = np.concatenate([v, v[::-1]], 0)
    f = np.fft.rfftfreq(2 * n, 1.0 / fps)
    u = np.clip((f / (fps / 2.0) - RATE_TAPER[0]) / (RATE_TAPER[1] - RATE_TAPER[0]), 0.0, 1.0)
    h = 2j * math.pi * f * 0.5 * (1.0 + np.cos(math.pi * u))
    return np.fft.irfft(np.fft.rfft(e, axis=0) * h[:, None], 2 * n, axis=0)[:n]


def common_motion(xy: np.ndarray) -> np.ndarray:
    """(F, 2) px whole-frame motion of positions (F, N, 2): the mean over features of each
    feature's position minus its mean over the recording (NaN-tolerant)."""
    r = np.nan_to_num(xy - np.nanmean(xy, 0))
    return r.mean(1)


def shutter_regression(xy: np.ndarray, ref_xy: np.ndarray, features, fps: float) -> dict:
    """Direct estimate of the line time from positions (F, N, 2).

    A rolling shutter delays each feature's motion by ``line_time_s`` times its row, so a
    feature's part of the motion apart from the common mode is ``(y_j - y_mean) line_time_s
    v'(t)`` (``v`` the whole-frame motion, ``y_mean`` the mean row of all features, which
    the common mode carries): a least-squares line through the origin over the selected
    features, x and y together. Its null spread comes from the same regression on ``v'``
    shifted in time by 20 frames and more (:data:`NULL_SHIFTS` shifts): it holds whatever
    correlation the per-feature residuals have (line jitter's between features on one row).

    Returns dict ``line_time_s`` (negative: read out bottom to top), ``null_std_s``, ``z``,
    ``rate`` ((F, 2) px/s, the motion's rate), ``rate_rms`` (px/s), ``rows`` ((N,) y - y_mean).
    """
    v = common_motion(xy)
    vd = motion_rate(v, fps)
    rows = ref_xy[:, 1] - np.nanmean(ref_xy[:, 1])
    fe = np.asarray(features)
    d = np.nan_to_num(xy - np.nanmean(xy, 0))[:, fe] - v[:, None, :]         # (F, K, 2)
    y = rows[fe]

    def est(rate):
        g = y[None, :, None] * rate[:, None, :]
        gg = float(np.sum(g * g))
        return float(np.sum(d * g) / gg) if gg > 0 else 0.0
    lt = est(vd)
    F = vd.shape[0]
    shifts = np.unique(np.linspace(NULL_MIN_SHIFT, max(F - NULL_MIN_SHIFT, NULL_MIN_SHIFT + 1), NULL_SHIFTS)
                       .round().astype(int)) if F > 2 * NULL_MIN_SHIFT + 4 else np.array([], int)
    null = np.array([est(np.roll(vd, int(k), axis=0)) for k in shifts])
    sd = float(np.sqrt(np.mean(null ** 2))) if null.size else float("inf")
    return {"line_time_s": lt, "null_std_s": sd, "z": lt / sd if sd > 0 else 0.0, "rate": vd,
            "rate_rms": float(np.sqrt(np.mean(vd ** 2))), "rows": rows}


def _screen(zs, fc):
    """A candidate when the per-feature residuals follow the row-proportional lag of the
    whole-frame motion (the direct estimate > :data:`SCREEN_Z` null std, and positive)."""
    r = shutter_regression(fc.rec.xy, fc.rec.ref_xy, range(len(fc.rec.ids)), fc.fps)
    if r["z"] > SCREEN_Z:
        return True, ""
    return False, (f"not fitted: no sign in this recording (the per-feature residuals do not lag the whole-frame "
                   f"motion in proportion to their row: line time {r['line_time_s'] * 1e6:.3g} us, "
                   f"{r['z']:.1f} null std; whole-frame motion {r['rate_rms']:.2g} px/s rms). A rolling shutter "
                   f"is seen from centroids only through motion: without whole-frame motion, or with rows all "
                   f"alike, it is not identifiable (a motion of known rate, e.g. a moved stage, would show it)")


def _proxy(px, params):
    """Each feature moved by ``line_time_s (y_j - y_mean) v'(t)``: the recording's own
    whole-frame motion (its rate, measured by the fit and left on the replica's proxy
    helper as ``shared["rolling_shutter_rate"]``) delayed by the feature's row. The common
    mode is the other effects' (vibration, wobble); this is only the row-dependent part."""
    lt = float(params.get("line_time_s", 0.0))
    rate = getattr(px, "shared", {}).get("rolling_shutter_rate")
    if lt == 0.0 or rate is None:
        return np.zeros((px.t.size, len(px.ids), 2))
    vd, rows = rate
    return lt * rows[None, :, None] * vd[:, None, :]


def _fit(fc):
    """The direct estimate (:func:`shutter_regression` on the fit features), kept as it is
    (method ``none``): the least-squares line through every frame's per-feature residuals is
    what identifies the line time; a 1-D search on the gap's block statistics moved it off
    (+20 % on the test recording, the direct estimate +1 %), trading it against the fitted
    vibration's spectrum. The motion's rate is left on the proxies for :func:`_proxy`."""
    feats = getattr(fc, "features", None)
    feats = range(len(fc.rec.ids)) if feats is None else feats
    r = shutter_regression(fc.rec.xy, fc.rec.ref_xy, feats, fc.fps)
    for px in fc.proxies:
        px.shared["rolling_shutter_rate"] = (r["rate"], r["rows"])

    def unpack(v):
        return {"line_time_s": float(np.clip(v[0], 0.0, MAX_LINE_TIME_S * 1e6)) * 1e-6}
    return FitPlan(np.array([r["line_time_s"] * 1e6]), unpack, method="none")


def _describe(p) -> str:
    lt = float(p["line_time_s"])
    return (f"a rolling shutter: each row exposed {lt * 1e6:.3g} us after the one above (the whole-frame "
            f"motion lags in proportion to each feature's row)")


EFFECT = RollingShutter
#: held out by features (a checkerboard): the line time is a constant of the sensor, the
#: motion is measured from all features, and the held-out ones lag by their own rows
GAP = GapModel(kind="centroid", stats=("corr_shared", "corr_apart"), split="features",
               fit=_fit, proxy=_proxy, screen=_screen, min_features_per_split=6, words=_describe)
