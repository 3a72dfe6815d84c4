"""``defocus``: optical blur that changes over time (see :class:`Defocus`) and ``GAP``."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from ._base import Effect, GapModel, LineContext, check

__all__ = ["Defocus"]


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


EFFECT = Defocus
GAP = GapModel(kind="none", not_fitted="not fitted by this version (a time-varying blur: the signature's edge "
                                       "statistics are averaged over the recording)")
