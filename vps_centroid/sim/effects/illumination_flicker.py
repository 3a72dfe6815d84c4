"""``illumination_flicker``: mains light beating against the frame rate (see
:class:`IlluminationFlicker`) and ``GAP`` (its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, FitPlan, GapModel, LineContext, RenderedModel, check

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

    Moves: the plate and circle levels from frame to frame, the binary areas (a gain moves
    each rim's crossing of a threshold that does not follow it: 4.5x the area repeatability
    at 9 % depth, r = 8 px), weighted centroids barely; and the gray-level std measured over
    time by Fig. 3's method, unless each frame's gain is removed first (as
    :mod:`vps_analysis.gap.measure` does).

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
#: flicker is a candidate when the frame gain's sine stands this many standard errors out (the
#: largest of 100 frequencies on steady light: 2.9-4.2 on five recordings; 7,500 at 9 % depth)
FLICKER_Z = 8.0
#: ... and its depth is at least this: a gain of 0.1 % moves a rim's threshold crossing by
#: ~5e-4 px, a binary area (r = 8 px) by ~0.02 px^2, a fifth of its repeatability (JPEG's
#: quantized frames gave a 0.03 % "flicker" at 9 se)
FLICKER_MIN_DEPTH = 1e-3


def frame_gain_sine(t_s: np.ndarray, plate: np.ndarray, circle: np.ndarray, fps: float) -> dict | None:
    """The frame gain's sinusoid from the per-frame plate and circle levels (NaN where not
    measured): ``gain_n = (circle_n - plate_n) / mean``, fitted by ``1 + depth sin(2 pi f t +
    phi)`` over f in (0, fps / 2] (least squares on a grid of 0.005 fps, refined).

    Frame samples cannot tell f from ``k fps +- f``: the beat is identified only as its alias
    in [0, fps / 2] (with the phase that alias has at t = 0: the same gain at every frame).
    Returns dict ``depth``, ``alias_hz``, ``phase_rad`` (``sin(2 pi f t + phase)``), ``z``
    (the amplitude over its standard error from the residual scatter), ``n`` frames; None
    with fewer than 16 frames.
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
    return {"depth": amp, "alias_hz": f, "phase_rad": float(math.atan2(co[1], co[0])),
            "z": amp / se if se > 0 else float("inf"), "n": int(t.size)}


def _levels(fc, frames=None):
    """The frame gain's sinusoid of the recording (of ``frames``, a boolean mask, only)."""
    rec = fc.rec
    pix = getattr(rec, "pix", {}) or {}
    if "plate_level" not in pix or "circle_level" not in pix:
        return None
    p, c = pix["plate_level"], pix["circle_level"]
    if frames is not None:
        p, c = np.where(frames, p, np.nan), np.where(frames, c, np.nan)
    return frame_gain_sine(rec.t_s, p, c, fc.fps)


def _screen(zs, fc):
    """A candidate when the frame levels show a flicker: the frame gain's sinusoid (from the
    circle-minus-plate level of every frame that has levels) stands :data:`FLICKER_Z`
    standard errors out."""
    m = _levels(fc)
    if m is None or not (m["z"] > FLICKER_Z and m["depth"] >= FLICKER_MIN_DEPTH):
        seen = "" if m is None else f" (frame gain steady: largest sine {100 * m['depth']:.2g} %, {m['z']:.1f} se)"
        return False, (f"not fitted: no sign in this recording{seen}; a flicker moves no weighted centroid much "
                       f"(a gain on plate and circles alike), only the frame levels and the binary areas")
    return True, ""


def _key(params) -> tuple:
    return tuple(round(float(params[k]), 9) for k in ("depth", "beat_hz", "phase_rad"))


_RENDERED = RenderedModel("illumination_flicker", _key)


def _fit(fc):
    """Measured from the frame levels of the fit selection's frames, then simulated (method
    ``none``): the frame gain's sinusoid (:func:`frame_gain_sine`) gives ``depth``,
    ``beat_hz`` (its alias in [0, fps / 2]: frame samples cannot tell ``k fps +- f`` apart,
    and the alias gives the same gain at every frame) and ``phase_rad``; all three are
    identifiable (the levels are means over thousands of pixels). Each replica is then
    rendered with that flicker (the same seed: the same gray noise), and its change of
    positions, areas and pixel statistics is the model (a gain moves the binary areas: the
    threshold stays where the first frame's levels put it)."""
    t_fit = getattr(fc, "t", None)
    frames = None if t_fit is None else np.isin(fc.rec.t_s, t_fit)
    m = _levels(fc, frames)
    params = {"depth": float(min(m["depth"], 0.99)), "beat_hz": float(m["alias_hz"]),
              "phase_rad": float(m["phase_rad"])}
    if fc.baseline is not None:
        _RENDERED.render(fc, IlluminationFlicker(**params), params)
    return FitPlan(np.zeros(1), lambda v: dict(params), method="none")


def _words(p):
    return (f"an illumination flicker: a frame gain of +-{100 * float(p['depth']):.3g} % beating at "
            f"{float(p['beat_hz']):.3g} Hz (the beat's alias: frame samples cannot tell k x fps +- "
            f"{float(p['beat_hz']):.3g} Hz apart), read from the frame levels")


EFFECT = IlluminationFlicker
#: measured (depth, beat alias, phase from the frame levels of the fit blocks) and simulated
#: (the baseline rendered with it: areas, positions, pixel statistics); held out by time
#: blocks: the held-out blocks test the sinusoid's continuation (its phase and beat)
GAP = GapModel(kind="centroid", stats=("std_area", "plate_level", "circle_level"), split="time", fit=_fit,
               proxy=_RENDERED.proxy, screen=_screen, words=_words, area_proxy=_RENDERED.area_proxy,
               pixel_proxy=_RENDERED.pixel_proxy)
