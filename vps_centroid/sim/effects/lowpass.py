"""``lowpass``: see :class:`Lowpass` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.signal import lfilter

from ...errors import ParameterError
from ._base import Effect, FitPlan, GapModel, LineContext, VideoTiming, check

__all__ = ['Lowpass']


@dataclass(frozen=True)
class Lowpass(Effect):
    """Frequency attenuation of a long video cable (section 3.2.3.3).

    A first-order (RC) low-pass along each line at the pixel rate of
    :class:`VideoTiming`, -3 dB at ``cutoff_hz``; or, from ``cable_length_m``, at
    ``5e8 / L`` Hz (an order-of-magnitude rule for unequalised twisted pair: about 5 MHz
    per 100 m; the paper's 700 ft = 213 m gives 2.3 MHz). Give one of the two.

    Moves: blurs edges along x only and delays them (a constant x offset of
    ``(1 - alpha) / alpha`` px, about ``f_pixel / (2 pi f_c)``, in the mean); repeatability
    barely (the paper: < 0.007 px; measured on ``camera_sync`` with 213 m: +0.0003 px in x,
    +0.0005 px in y).

    Parameters
    ----------
    cutoff_hz : float or None
        -3 dB frequency (Hz), > 0.
    cable_length_m : float or None
        Cable length (m), > 0.
    """

    name: ClassVar[str] = "lowpass"
    stage: ClassVar[str] = "signal"
    cutoff_hz: float | None = None
    cable_length_m: float | None = None

    def __post_init__(self):
        check("lowpass.cutoff_hz", self.cutoff_hz, lo=0.0, lo_open=True, allow_none=True)
        check("lowpass.cable_length_m", self.cable_length_m, lo=0.0, lo_open=True, allow_none=True)
        if (self.cutoff_hz is None) == (self.cable_length_m is None):
            raise ParameterError("lowpass needs exactly one of cutoff_hz or cable_length_m, got "
                                 f"cutoff_hz={self.cutoff_hz!r}, cable_length_m={self.cable_length_m!r}")

    @property
    def effective_cutoff_hz(self) -> float:
        return float(self.cutoff_hz) if self.cutoff_hz is not None else 5.0e8 / float(self.cable_length_m)

    def apply_signal(self, volts: np.ndarray, ctx: "LineContext", rng: np.random.Generator) -> np.ndarray:
        fp = ctx.timing.pixel_rate_hz(volts.shape[1])
        alpha = 1.0 - math.exp(-2.0 * math.pi * self.effective_cutoff_hz / fp)
        zi = ((1.0 - alpha) * volts[:, :1])                # start settled on each line's first value
        out, _ = lfilter([alpha], [1.0, -(1.0 - alpha)], volts, axis=1, zi=zi)
        return out


def minus3db_hz(cutoff_hz: float, width: int, timing: VideoTiming | None = None) -> float:
    """The -3 dB frequency (Hz) of ``Lowpass(cutoff_hz)`` as the simulator applies it: a
    first-order recursive filter at the pixel rate, ``alpha = 1 - exp(-2 pi f_c / f_pixel)``,
    whose response ``alpha / |1 - (1 - alpha) e^{-i w}|`` reaches 1/sqrt 2 above ``f_c`` when
    ``f_c`` is a sizeable fraction of the pixel rate (Nyquist when never)."""
    fp = (timing or VideoTiming()).pixel_rate_hz(width)
    a = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz / fp)
    b = 1.0 - a
    if b <= 0:
        return fp / 2
    c = (1.0 + b * b - 2.0 * a * a) / (2.0 * b)
    if c <= -1.0:
        return fp / 2
    return math.acos(min(c, 1.0)) / (2.0 * math.pi) * fp


# -- gap diagnosis ------------------------------------------------------------------------
def _screen(zs, fc):
    """A candidate when the edges are wider along the lines than across (``edge_ratio``)."""
    if zs.get("edge_ratio", 0.0) > 3.0:
        return True, ""
    return False, (f"not fitted: no sign in this recording (edges along lines as wide as predicted, "
                   f"{fc.zt('edge_ratio')}); a cable low-pass shows only in the edge width along x (its "
                   f"constant x delay is absorbed by the pose fit)")


#: the cut-off's search range and start, in units of the pixel rate (a cable's blur is about
#: f_pixel / (2 pi f_c) px): 1/60 (0.2 MHz at 640 px, far below any video bandwidth) to 1 (no
#: visible effect: the filter passes 99.8 % of each pixel's step), from 0.41 (5 MHz at 640 px).
#: A range fixed in Hz (0.2-60 MHz) was mostly plateau at 320 px (6.08 MHz pixel rate), and
#: the search could stop there (matrix row 68: 3.21 MHz for a 1.5 MHz cable)
CUTOFF_RANGE_PER_PIXEL_RATE = (1.0 / 60.0, 1.0)
CUTOFF_START_PER_PIXEL_RATE = 5.0e6 / (640 / 52.6556e-6)


def _fit(fc):
    """The cut-off only (cable_length_m is its 5e8 / L rule): a bounded 1-D search of log f_c
    over :data:`CUTOFF_RANGE_PER_PIXEL_RATE` of the recording's pixel rate, each step
    rendering a few frame pairs through the simulator."""
    width = fc.width
    fp = VideoTiming().pixel_rate_hz(width)
    lo, hi = (math.log(k * fp) for k in CUTOFF_RANGE_PER_PIXEL_RATE)

    def unpack(v):
        c = float(math.exp(v[0]))
        # the filter it gives at this pixel rate has its -3 dB point at minus3db_hz
        return {"cutoff_hz": c, "cable_length_m": 5.0e8 / c, "minus3db_hz": minus3db_hz(c, width)}
    return FitPlan(np.array([math.log(CUTOFF_START_PER_PIXEL_RATE * fp)]), unpack, method="bounded",
                   bounds=(lo, hi), options={"xatol": 0.02, "maxiter": 22})


def _words(p):
    return (f"a low-pass video cable: -3 dB at {p['minus3db_hz'] / 1e6:.3g} MHz (about "
            f"{p['cable_length_m']:.0f} m of cable)")


EFFECT = Lowpass
GAP = GapModel(kind="signal", stats=("edge_ratio",), split="features", fit=_fit, screen=_screen, words=_words,
               split_text="interleaved features (checkerboard: the edge widths of one colour's circles fit, the "
                          "other's held out; the cut-off is a constant of the chain, so circles at other sub-pixel "
                          "phases test it)")
