"""``illumination_flicker``: mains light beating against the frame rate (see
:class:`IlluminationFlicker`) and ``GAP`` (its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, GapModel, LineContext, check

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


EFFECT = IlluminationFlicker
GAP = GapModel(kind="none", not_fitted="not fitted by this version: the baseline uses the measured levels, and the "
                                       "signature has no frame-to-frame level statistic yet")
