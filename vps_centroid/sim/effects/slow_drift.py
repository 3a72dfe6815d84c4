"""``slow_drift``: see :class:`SlowDrift` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy import optimize

from ._base import Effect, FitPlan, GapModel, check, check_amplitude_kind

__all__ = ['SlowDrift']


@dataclass(frozen=True)
class SlowDrift(Effect):
    """Long-period horizontal drift (U-Matic VCR + time-base corrector, section 3.2.2.4).

    ``dx(t) = a sin(2 pi t / T + phi)``: the paper saw a period of 400 groups of 25 images
    (10,000 frames, "about 12 minutes"), with a phase that differed between playbacks of
    the same tape (so ``phase_rad`` None: random).

    Moves: std of x (a / sqrt 2 over whole periods), autocorrelation significant at every
    lag, the mean of x over runs shorter than the period; block averaging barely helps.

    Parameters
    ----------
    amplitude_px : float
        Peak (or peak-to-peak, see ``amplitude_kind``) drift (px), >= 0.
    period_s : float
        Period (s), > 0.
    amplitude_kind : {"peak", "peak_to_peak"}
    phase_rad : float or None
    """

    name: ClassVar[str] = "slow_drift"
    stage: ClassVar[str] = "motion"
    amplitude_px: float = 0.08
    period_s: float = 10000.0 / 15.0
    amplitude_kind: str = "peak"
    phase_rad: float | None = None

    def __post_init__(self):
        check("slow_drift.amplitude_px", self.amplitude_px, lo=0.0)
        check("slow_drift.period_s", self.period_s, lo=0.0, lo_open=True)
        check_amplitude_kind("slow_drift", self.amplitude_kind)
        check("slow_drift.phase_rad", self.phase_rad, allow_none=True)

    @property
    def max_shift_px(self) -> float:
        return self.amplitude_px * (0.5 if self.amplitude_kind == "peak_to_peak" else 1.0)

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        u = rng.uniform(0.0, 2.0 * math.pi)
        phi = u if self.phase_rad is None else float(self.phase_rad)
        dx = self.max_shift_px * np.sin(2.0 * math.pi * np.asarray(t_s, dtype=np.float64) / self.period_s + phi)
        return np.stack([dx, np.zeros_like(dx)], axis=1)


# -- gap diagnosis ------------------------------------------------------------------------
#: the period is refined within this fraction of the sine search's, with the waveform's 3rd
#: harmonic fitted beside the fundamental
REFINE = 0.15


def _refine(t, v, blk, P0):
    """(period, its relative standard error) of a drift of period near ``P0`` in ``v``: least
    squares of a fundamental and its 3rd harmonic (a tape transport's drift need not be a
    sine: the second generator's is a triangle, whose 3rd harmonic pulls a sine's period 7 %
    off when the recording holds 1.5 cycles and 25 s blocks lose their means) plus one offset
    per time block, the period searched within ``REFINE`` of ``P0`` (so a sine's own period
    stays, not its third multiple). The standard error is Gauss-Newton's from the residual
    (taken as white)."""
    def design(T):
        w = 2 * math.pi / T
        return np.concatenate([np.stack([f(k * w * t) for k in (1, 3) for f in (np.sin, np.cos)], 1), blk], 1)

    def rss(T):
        A = design(T)
        c, *_ = np.linalg.lstsq(A, v, rcond=None)
        return float(np.sum((v - A @ c) ** 2)), c
    grid = np.geomspace((1 - REFINE) * P0, (1 + REFINE) * P0, 41)
    k = int(np.argmin([rss(T)[0] for T in grid]))
    r = optimize.minimize_scalar(lambda T: rss(T)[0], bounds=(grid[max(k - 1, 0)], grid[min(k + 1, 40)]),
                                 method="bounded", options={"xatol": 1e-5 * P0})
    P = float(r.x)
    s2, c = rss(P)
    h = 1e-4 * P
    J = (design(P + h) @ c - design(P - h) @ c) / (2 * h)          # d model / d period
    A = design(P)
    # the period's standard error with the linear coefficients profiled out
    q, _ = np.linalg.qr(A)
    Jp = J - q @ (q.T @ J)
    dof = max(v.size - A.shape[1] - 1, 1)
    jj = float(Jp @ Jp)
    se = math.sqrt(s2 / dof / jj) if jj > 0 else float("inf")
    return P, se / P


def _fit(fc):
    """Period from a sine search of the x common mode (2.5 frames to 4x the recording),
    refined with the waveform's 3rd harmonic (:func:`_refine`), fixed; log amplitude fitted.
    A period longer than the recording is a trend (noted)."""
    periods = fc.no_alias(np.geomspace(2.5 / fc.fps, 4 * fc.duration_s, 500))
    P, a, _ = fc.sine_fit(fc.t, fc.cm[:, 0], periods, fc.blk)
    P, rel_se = _refine(fc.t, fc.cm[:, 0], fc.blk, P)
    note = ""
    if P > fc.duration_s:
        note = (f"fitted period {P:.3g} s is longer than the recording ({fc.duration_s:.3g} s): a trend, not a "
                f"visible periodic drift (warm-up drift or a longer period)")

    def unpack(v):
        return {"amplitude_px": float(math.exp(v[0])), "period_s": float(P), "amplitude_kind": "peak",
                "period_rel_se": float(rel_se)}
    return FitPlan(np.log([max(a, 1e-4)]), unpack, note=note)


def _words(p):
    f = "{:.3g}".format
    return f"a slow horizontal drift with a period of {f(p['period_s'])} s, {f(p['amplitude_px'])} px peak"


EFFECT = SlowDrift
#: held out by features: its period is comparable to the recording, so no time block is much
#: longer than it; the drift is shared by every feature
GAP = GapModel(kind="centroid", stats=("cm_std_x", "adev_x", "acf_x", "psd_x", "std_x", "step_x"),
               split="features", fit=_fit, periodic="drift", words=_words)
