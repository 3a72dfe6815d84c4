"""``illumination_flicker``: mains light beating against the frame rate (see
:class:`IlluminationFlicker`) and ``GAP`` (its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, FitPlan, GapModel, LineContext, check

__all__ = ["IlluminationFlicker"]


@dataclass(frozen=True)
class IlluminationFlicker(Effect):
    """Frame gain ``1 + depth * sin(2 pi beat_hz t + phi)`` on plate and circles alike.

    Mains lamps flicker at twice the mains frequency (100 / 120 Hz); a camera integrating
    for an exposure at its frame rate samples that flicker, and the exposure-averaged light
    then beats at ``|100 Hz - k * fps|`` for the nearest k (a 15 frames/s camera under 100 Hz
    light at 7 * 15 = 105: a 5 Hz beat; at 30 frames/s under 120 Hz: none). ``depth`` is the
    modulation of the exposure-averaged light, smaller for longer exposures. Acts in the
    signal stage on the whole picture (volts), at the frame's start time ``t``; ``phi`` is
    random per recording unless ``phase_rad`` is given.

    Moves: the plate and circle levels from frame to frame (their temporal std), and the
    gray-level std measured over time (Fig. 3's method); centroids barely (the threshold sits
    midway between the measured levels, and a gain moves neither edge), binary areas a little.

    Parameters
    ----------
    depth : float
        Modulation depth of the frame gain, in [0, 1).
    beat_hz : float
        Beat frequency (Hz), > 0.
    phase_rad : float or None
        Phase at t = 0; None: drawn from the effect's generator.
    """

    name: ClassVar[str] = "illumination_flicker"
    stage: ClassVar[str] = "signal"
    depth: float = 0.02
    beat_hz: float = 5.0
    phase_rad: float | None = None

    def __post_init__(self):
        check("illumination_flicker.depth", self.depth, lo=0.0, hi=0.99)
        check("illumination_flicker.beat_hz", self.beat_hz, lo=0.0, lo_open=True)
        check("illumination_flicker.phase_rad", self.phase_rad, allow_none=True)

    def gain(self, t_s, phase_rad: float) -> np.ndarray:
        """Frame gain at times ``t_s`` (s)."""
        return 1.0 + self.depth * np.sin(2.0 * math.pi * self.beat_hz * np.asarray(t_s, np.float64) + phase_rad)

    def apply_signal(self, volts: np.ndarray, ctx: LineContext, rng: np.random.Generator) -> np.ndarray:
        phi = 2.0 * math.pi * ctx.phase(self, rng) if self.phase_rad is None else float(self.phase_rad)
        return volts * float(self.gain(ctx.frame_start_s, phi))


# -- gap diagnosis ------------------------------------------------------------------------
#: flicker is reported when the frame gain's sine stands this many standard errors out (the
#: largest of 100 frequencies on steady light: 2.9-4.2 on five recordings; 7,500 at 9 % depth)
FLICKER_Z = 8.0


def frame_gain_sine(t_s: np.ndarray, plate: np.ndarray, circle: np.ndarray, fps: float) -> dict | None:
    """The frame gain's sinusoid from the per-frame plate and circle levels (NaN where not
    measured): ``gain_n = (circle_n - plate_n) / mean``, fitted by ``1 + depth sin(2 pi f t +
    phi)`` over f in (0, fps / 2] (least squares on a grid of 0.005 fps, refined).

    Frame samples cannot tell f from ``k fps +- f``: the beat is identified only as its alias
    in [0, fps / 2]. Returns dict ``depth``, ``alias_hz``, ``z`` (the amplitude over its
    standard error from the residual scatter), ``n`` frames; None with fewer than 16 frames.
    """
    c = np.asarray(circle, np.float64) - np.asarray(plate, np.float64)
    ok = np.isfinite(c)
    if ok.sum() < 16 or not np.nanmean(c[ok]) != 0:
        return None
    t, g = np.asarray(t_s, np.float64)[ok], c[ok] / np.mean(c[ok]) - 1.0

    def fit(f):
        A = np.stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t), np.ones_like(t)], 1)
        co, *_ = np.linalg.lstsq(A, g, rcond=None)
        return float(np.sum((A @ co - g) ** 2)), co
    grid = np.arange(0.005, 0.5 + 1e-9, 0.005) * fps
    sse = [fit(f)[0] for f in grid]
    k = int(np.argmin(sse))
    from scipy.optimize import minimize_scalar
    r = minimize_scalar(lambda f: fit(f)[0], bounds=(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]),
                        method="bounded", options={"xatol": 1e-5 * fps})
    f = float(r.x) if r.fun <= sse[k] else float(grid[k])
    e, co = fit(f)
    amp = float(math.hypot(co[0], co[1]))
    se = math.sqrt(e / max(t.size - 3, 1)) * math.sqrt(2.0 / t.size)
    return {"depth": amp, "alias_hz": f, "z": amp / se if se > 0 else float("inf"), "n": int(t.size)}


def _screen(zs, fc):
    """Never fitted: reports the flicker the frame levels show and why centroids cannot
    identify it (see the module's ``GAP``)."""
    rec = fc.rec
    pix = getattr(rec, "pix", {}) or {}
    m = None
    if "plate_level" in pix and "circle_level" in pix:
        m = frame_gain_sine(rec.t_s, pix["plate_level"], pix["circle_level"], fc.fps)
    nm = getattr(rec, "noise", None)
    if m is None or not m["z"] > FLICKER_Z:
        seen = "" if m is None else f" (frame gain steady: largest sine {100 * m['depth']:.2g} %, {m['z']:.1f} se)"
        return False, (f"not fitted: no sign in this recording{seen}; a flicker moves no centroid (a gain on plate "
                       f"and circles alike keeps every weighted and binary centroid), only the frame levels")
    noise = ""
    if nm is not None and "noise_circle" in pix and np.isfinite(pix["noise_circle"]).any():
        noise = (f"; it inflates the baseline's gray noise, which the 3.2.1 method measures as each pixel's std "
                 f"over time ({nm.sigma_circle:.3g} gray in the circles, against {np.nanmean(pix['noise_circle']):.3g} "
                 f"frame to frame)")
    fa = m["alias_hz"]
    return False, (f"not identifiable from centroids: the frame levels show an illumination flicker, a gain of "
                   f"+-{100 * m['depth']:.3g} % beating at {fa:.3g} Hz (or k x {fc.fps:.3g} +- {fa:.3g} Hz: frame "
                   f"samples alias the beat), {m['z']:.0f} standard errors out; a gain on plate and circles alike "
                   f"moves no centroid{noise}. Telling it in the gap needs a flicker-robust noise measurement "
                   f"(each frame's region mean removed) or a steady light")


def _never(fc):                                   # pragma: no cover - the screen never passes
    return FitPlan(np.zeros(1), lambda v: {}, method="none")


EFFECT = IlluminationFlicker
#: screened only (never fitted): a gain moves no centroid; the frame levels show it, and the
#: report says so with the depth and the beat's alias
GAP = GapModel(kind="centroid", stats=("plate_level", "circle_level"), fit=_never, screen=_screen,
               proxy=lambda px, params: np.zeros((px.t.size, len(px.ids), 2)),
               not_fitted="not identifiable from centroids (a gain moves none); see the screen's text")
