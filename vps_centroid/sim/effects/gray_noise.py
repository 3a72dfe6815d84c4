"""``gray_noise``: see :class:`GrayNoise` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._base import Effect, GapModel, check

__all__ = ['GrayNoise']


@dataclass(frozen=True)
class GrayNoise(Effect):
    """Gray-level noise (section 3.2.1, Fig. 3): independent Gaussian noise per pixel and
    frame whose std falls linearly with intensity,
    ``sigma(g) = sigma_gray + slope_per_gray * (g - reference_gray)`` (clipped at 0).
    The paper: about 1 gray level or less, decreasing from gray 55 to 245.

    Moves: the per-pixel temporal std (Fig. 3), the binary area's std (pixels near the
    threshold flip) and slightly the centroids' std; not their means.

    Parameters
    ----------
    sigma_gray : float
        Std at ``reference_gray`` (8-bit gray levels), >= 0.
    slope_per_gray : float
        Change of std per gray level (any sign; the paper's trend is negative).
    reference_gray : float
        8-bit gray level where the std is ``sigma_gray``, in [0, 255].
    """

    name: ClassVar[str] = "gray_noise"
    stage: ClassVar[str] = "digitizer"
    sigma_gray: float = 0.8
    slope_per_gray: float = 0.0
    reference_gray: float = 128.0

    def __post_init__(self):
        check("gray_noise.sigma_gray", self.sigma_gray, lo=0.0)
        check("gray_noise.slope_per_gray", self.slope_per_gray)
        check("gray_noise.reference_gray", self.reference_gray, lo=0.0, hi=255.0)

    def sigma_at(self, gray) -> np.ndarray:
        """Noise std (gray levels) at 8-bit gray level(s) ``gray``."""
        return np.maximum(self.sigma_gray + self.slope_per_gray * (np.asarray(gray, np.float64)
                                                                   - self.reference_gray), 0.0)

    def apply_gray(self, gray: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        e = rng.standard_normal(gray.shape, dtype=np.float32)
        if self.slope_per_gray == 0.0:
            return gray + e * np.float32(self.sigma_gray)
        return gray + e * self.sigma_at(gray).astype(np.float32)


EFFECT = GrayNoise
GAP = GapModel(kind="measured",
               not_fitted="measured from the images (section 3.2.1) and part of the baseline, not fitted")
