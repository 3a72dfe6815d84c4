"""``defocus``: optical blur that changes over time (see :class:`Defocus`) and ``GAP``."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from ...errors import RecordingError
from ._base import Effect, FitPlan, GapModel, LineContext, RenderedModel, check

__all__ = ["Defocus", "pillbox_sigma_px"]


@dataclass(frozen=True)
class Defocus(Effect):
    """A Gaussian blur of the formed picture whose std changes over time: ``sigma(t) =
    sigma_px + amplitude_px * sin(2 pi t / period_s + phi)`` (autofocus hunting, a lens
    breathing as it warms), clipped at 0. Acts in the signal stage (before the sensor's
    noise), on the whole picture, with OpenCV's separable Gaussian (kernel to 4 sigma,
    borders replicated).

    Moves: the edge width of every circle (along and across the lines alike, unlike a cable
    low-pass) from frame to frame; weighted centroids barely (a symmetric blur keeps the
    centre), binary areas through the threshold's crossing, and the gray-level std near edges.

    Convention: ``sigma_px`` is the std of a *Gaussian* PSF, and the gap diagnosis reads it
    from the binary areas, i.e. from how far the half-level contour of a circle of radius
    ``r`` moves in: by ``<y^2> / 2r`` to first order in blur / r, ``<y^2>`` the PSF's second
    moment along its central chord (tangent to the rim). For a Gaussian that is ``sigma^2``;
    for a geometric defocus, a pillbox (uniform disc) of radius ``R``, it is ``R^2 / 3``. So a
    pillbox of radius ``R`` (per-axis std ``R / 2``) is this effect's ``sigma_px = R / sqrt(3)``
    (:func:`pillbox_sigma_px`, 1.155 x its std), and a breathing radius ``R0 +- dR`` is
    ``sigma_px = R0 / sqrt(3)``, ``amplitude_px = dR / sqrt(3)``.

    Parameters
    ----------
    sigma_px : float
        Mean blur std (px), >= 0.
    amplitude_px : float
        Amplitude of its change (px), >= 0.
    period_s : float
        Period of the change (s), > 0.
    phase_rad : float or None
        Phase at t = 0; None: drawn from the effect's generator.
    """

    name: ClassVar[str] = "defocus"
    stage: ClassVar[str] = "signal"
    sigma_px: float = 0.8
    amplitude_px: float = 0.3
    period_s: float = 10.0
    phase_rad: float | None = None

    def __post_init__(self):
        check("defocus.sigma_px", self.sigma_px, lo=0.0)
        check("defocus.amplitude_px", self.amplitude_px, lo=0.0)
        check("defocus.period_s", self.period_s, lo=0.0, lo_open=True)
        check("defocus.phase_rad", self.phase_rad, allow_none=True)

    def sigma_at(self, t_s: float, phase_rad: float) -> float:
        """Blur std (px) at time ``t_s`` (s)."""
        return max(self.sigma_px + self.amplitude_px * math.sin(2.0 * math.pi * t_s / self.period_s + phase_rad), 0.0)

    def apply_signal(self, volts: np.ndarray, ctx: LineContext, rng: np.random.Generator) -> np.ndarray:
        phi = 2.0 * math.pi * ctx.phase(self, rng) if self.phase_rad is None else float(self.phase_rad)
        s = self.sigma_at(ctx.frame_start_s, phi)
        if s <= 0.0:
            return volts
        k = 2 * int(math.ceil(4.0 * s)) + 1
        return cv2.GaussianBlur(np.ascontiguousarray(volts, dtype=np.float64), (k, k), s, sigmaY=s,
                                borderType=cv2.BORDER_REPLICATE)


def pillbox_sigma_px(radius_px):
    """The ``sigma_px`` of a pillbox PSF (a uniform disc, geometric defocus) of ``radius_px``:
    the Gaussian std that moves a circle's half-level contour as much, ``R / sqrt(3)`` (see
    :class:`Defocus`, "Convention"; to first order in blur / circle radius)."""
    return np.asarray(radius_px, np.float64) / math.sqrt(3.0)


# -- gap diagnosis ------------------------------------------------------------------------
#: the areas' breathing is a candidate when its sinusoid stands this many standard errors out
AREA_SINE_Z = 6.0
#: blur stds (px) of the calibration renders (area against blur), and their frames
CALIBRATION_SIGMAS = (0.0, 0.4, 0.8, 1.2, 1.6, 2.0, 2.5, 3.0)
CALIBRATION_FRAMES = 6


def area_common_mode(area: np.ndarray) -> np.ndarray:
    """(F,) px^2 mean over features of each feature's binary area minus its mean over the
    recording (a blur that changes over time moves every circle's area alike)."""
    r = area - np.nanmean(area, 0)
    return np.nanmean(np.where(np.isfinite(r), r, np.nan), 1)


def _area_sine(fc):
    t = np.asarray(fc.rec.t_s, np.float64)
    a = area_common_mode(fc.rec.area)
    ok = np.isfinite(a)
    T = float(fc.duration_s)
    periods = np.geomspace(4.0 / fc.fps, T, 240)
    P, amp, ph = fc.sine_fit(t[ok], a[ok], periods, np.ones((int(ok.sum()), 1)))
    w = 2 * math.pi / P
    A = np.stack([np.sin(w * t[ok]), np.cos(w * t[ok]), np.ones(int(ok.sum()))], 1)
    co, *_ = np.linalg.lstsq(A, a[ok], rcond=None)
    res = a[ok] - A @ co
    se = float(np.std(res)) * math.sqrt(2.0 / max(ok.sum(), 1))
    return {"period_s": P, "amplitude_px2": amp, "z": amp / se if se > 0 else float("inf"), "t": t, "a": a}


def _screen(zs, fc):
    """A candidate when every circle's area breathes together (a sinusoid of the areas'
    common mode, > :data:`AREA_SINE_Z` standard errors) and the area repeatability stands out."""
    z_area = zs.get("std_area", 0.0)
    m = _area_sine(fc)
    if z_area > 3.0 and m["z"] > AREA_SINE_Z:
        return True, ""
    return False, (f"not fitted: no sign in this recording (the circles' areas do not breathe together: "
                   f"{fc.zt('std_area')}, areas' sinusoid {m['z']:.1f} se); a blur changing over time moves "
                   f"no centroid of a symmetric circle, only its binary area and edge widths")


def _calibrate(fc):
    """(sigmas, mean area) of the baseline rendered at each of :data:`CALIBRATION_SIGMAS` (a
    steady blur, the first replica's seed, a few frames): area against blur for this scene, up
    to the largest blur at which the target is still found (a circle of a few px blurred by
    2-3 px is lost: matrix row 70, r 6.8 px, saturated, was an error of the whole diagnosis)."""
    seed = fc.proxies[0].seed
    # the same for every fit of one diagnosis (the baseline and the first replica's seed):
    # rendered once, kept on the first replica's proxy helper (each greedy round fits again)
    cache = fc.proxies[0].shared.setdefault("defocus_calibration", {})
    if seed in cache:
        return cache[seed]
    out = []
    for s_ in CALIBRATION_SIGMAS:
        fx = (Defocus(sigma_px=s_, amplitude_px=0.0, period_s=1.0, phase_rad=0.0),) if s_ > 0 else ()
        try:
            obs = fc.simulate_replica(seed, fx, n_frames=CALIBRATION_FRAMES)
        except RecordingError:
            if not out:                              # the baseline itself: not a blur's doing
                raise
            break
        out.append(float(np.nanmean(obs.area)))
    cache[seed] = (np.array(CALIBRATION_SIGMAS[:len(out)]), np.array(out))
    return cache[seed]


def _key(params) -> tuple:
    return tuple(round(float(params[k]), 9) for k in ("sigma_px", "amplitude_px", "period_s", "phase_rad"))


_RENDERED = RenderedModel("defocus", _key, own_phase=True)


def _fit(fc):
    """Measured from the areas, then simulated (method ``none``): the baseline rendered at a
    few steady blurs gives area against blur (:func:`_calibrate`); the recording's mean area
    reads the mean blur, every frame's area its blur, and a sinusoid of those the breathing
    (period, amplitude, phase). Each replica is then rendered with that ``Defocus`` (the same
    seed: the same gray noise), and its change of positions and areas is the model."""
    sig, area = _calibrate(fc)
    order = np.argsort(area)                         # area falls as the blur grows
    m = _area_sine(fc)
    t, a = m["t"], m["a"]
    mean_area = float(np.nanmean(fc.rec.area))
    # the area falls as the blur's variance grows (a rim's threshold crossing moves by
    # sigma^2 / 2r): interpolated in sigma^2, linear in the area
    per_frame = np.sqrt(np.interp(mean_area + np.nan_to_num(a), area[order], sig[order] ** 2))
    P = m["period_s"]
    w = 2 * math.pi / P
    A = np.stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)], 1)
    co, *_ = np.linalg.lstsq(A, per_frame, rcond=None)
    params = {"sigma_px": float(max(co[2], 0.0)), "amplitude_px": float(math.hypot(co[0], co[1])),
              "period_s": float(P), "phase_rad": float(math.atan2(co[1], co[0]))}
    _RENDERED.render(fc, Defocus(**params), params)
    return FitPlan(np.zeros(1), lambda v: dict(params), method="none")


def _words(p):
    return (f"a breathing blur (defocus): std {p['sigma_px']:.3g} +- {p['amplitude_px']:.3g} px with a period of "
            f"{p['period_s']:.3g} s (read from the circles' areas)")


EFFECT = Defocus
#: held out by time blocks: the blur is read from every frame's areas, the held-out blocks
#: test the rendered model's positions and areas there
GAP = GapModel(kind="centroid", stats=("std_area",), split="time", fit=_fit, proxy=_RENDERED.proxy, screen=_screen,
               words=_words, area_proxy=_RENDERED.area_proxy)
