"""``sync_wobble``: see :class:`SyncWobble` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, FitPlan, GapModel, check, check_amplitude_kind

__all__ = ['SyncWobble']


@dataclass(frozen=True)
class SyncWobble(Effect):
    """Periodic whole-frame shift from synchronisation (section 3.2.2.1 and 3.2.2.3).

    ``dx(t) = a_x sin(2 pi t / T + phi)``, ``dy(t) = a_y sin(2 pi t / T + phi + lag)``.
    Camera-driven sync: period about 5 s (75 images at 15/s), Fig. 5a's "amplitude about
    0.03" read as peak-to-peak; external sync: about 10 s.

    Moves: std of x and y (a sine of peak amplitude a has std a / sqrt 2), a periodic
    autocorrelation with the period, and less reduction by block averaging (Fig. 7) for
    blocks shorter than the period; binary area too, through the sub-pixel phase.

    Parameters
    ----------
    amplitude_x_px, amplitude_y_px : float
        Amplitude (px), >= 0, of the kind ``amplitude_kind``.
    period_s : float
        Period (s), > 0.
    amplitude_kind : {"peak", "peak_to_peak"}
    phase_rad : float or None
        Phase at t = 0; None: drawn uniformly from the effect's generator.
    y_lag_rad : float
        Phase of y behind x.
    """

    name: ClassVar[str] = "sync_wobble"
    stage: ClassVar[str] = "motion"
    amplitude_x_px: float = 0.015
    amplitude_y_px: float = 0.0
    period_s: float = 5.0
    amplitude_kind: str = "peak"
    phase_rad: float | None = None
    y_lag_rad: float = 0.0

    def __post_init__(self):
        check("sync_wobble.amplitude_x_px", self.amplitude_x_px, lo=0.0)
        check("sync_wobble.amplitude_y_px", self.amplitude_y_px, lo=0.0)
        check("sync_wobble.period_s", self.period_s, lo=0.0, lo_open=True)
        check_amplitude_kind("sync_wobble", self.amplitude_kind)
        check("sync_wobble.phase_rad", self.phase_rad, allow_none=True)
        check("sync_wobble.y_lag_rad", self.y_lag_rad)

    @property
    def peak_px(self) -> tuple[float, float]:
        f = 0.5 if self.amplitude_kind == "peak_to_peak" else 1.0
        return self.amplitude_x_px * f, self.amplitude_y_px * f

    @property
    def max_shift_px(self) -> float:
        return max(self.peak_px)

    def frame_shifts(self, t_s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(F, 2) float64 (dx, dy) px at frame times ``t_s`` (F,) s."""
        u = rng.uniform(0.0, 2.0 * math.pi)
        phi = u if self.phase_rad is None else float(self.phase_rad)
        w = 2.0 * math.pi * np.asarray(t_s, dtype=np.float64) / self.period_s + phi
        ax, ay = self.peak_px
        return np.stack([ax * np.sin(w), ay * np.sin(w + self.y_lag_rad)], axis=1)


# -- gap diagnosis ------------------------------------------------------------------------
def _fit(fc):
    """Period from a sine search of the residual common mode (periods 2.5 frames to half the
    recording, the coherent wave's aliases left out), fixed; log amplitudes x, y fitted."""
    periods = fc.no_alias(np.geomspace(2.5 / fc.fps, max(fc.duration_s / 2, 5.0 / fc.fps), 400))
    Px, ax, _ = fc.sine_fit(fc.t, fc.cm[:, 0], periods, fc.blk)
    Py, ay, _ = fc.sine_fit(fc.t, fc.cm[:, 1], periods, fc.blk)
    P = Px if ax >= ay else Py
    ax, ay = fc.amp_at(fc.t, fc.cm[:, 0], P, fc.blk), fc.amp_at(fc.t, fc.cm[:, 1], P, fc.blk)

    def unpack(v):
        return {"amplitude_x_px": float(math.exp(v[0])), "amplitude_y_px": float(math.exp(v[1])),
                "period_s": float(P), "amplitude_kind": "peak"}
    return FitPlan(np.log([max(ax, 1e-4), max(ay, 1e-4)]), unpack)


def _cannot_tell(params, fc):
    """A periodic common mode needs ``fc.cycles_per_block`` cycles in each time block to be a
    period rather than slow random motion."""
    P = float(params["period_s"])
    if P * fc.cycles_per_block <= fc.block_s:
        return None
    return {"effects": ["sync_wobble", "vibration", "slow_drift"],
            "reason": f"a whole-frame motion at periods near {P:.3g} s, longer than half of this "
                      f"recording's {fc.block_s:.3g} s time blocks: a sync wobble, slow random "
                      f"vibration and a drift look alike here",
            "seconds": fc.n_blocks * fc.cycles_per_block * P * 1.1}


def _words(p):
    f = "{:.3g}".format
    return (f"a sync wobble: the whole frame swings with a period of {f(p['period_s'])} s, "
            f"{f(p['amplitude_x_px'])} px in x and {f(p['amplitude_y_px'])} px in y (peak)")


EFFECT = SyncWobble
#: held out by time blocks (periods well below a block); a periodic common mode in the role
#: of a wobble (seconds, both axes, a sinusoid)
GAP = GapModel(kind="centroid", stats=("cm_std", "adev", "acf", "psd", "std_x", "std_y"), split="time",
               fit=_fit, periodic="wobble", cannot_tell=_cannot_tell, words=_words)
