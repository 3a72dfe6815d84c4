"""Gray-level noise by the seed paper's section 3.2.1 method: the standard deviation of
each pixel over (typically 100) images, in regions of nearly constant gray level; the
average, maximum and minimum of those per-pixel stds per region (Fig. 3).

Integer gray levels add rounding noise: a pixel whose true value wanders with std s
reads with variance about s^2 + 1/12 (Sheppard). Both the raw std and the
Sheppard-corrected std sqrt(var - 1/12) are reported; the corrected one estimates the
analogue noise.

References
----------
Seed paper section 3.2.1, Fig. 3 (regions at gray levels 55, 135, 200, 245; about 1 gray
level or less, decreasing with intensity); W. F. Sheppard (1898) on grouping corrections.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vps_centroid.errors import ParameterError

__all__ = ["PixelMoments", "RegionNoise", "find_flat_regions", "region_noise"]


class PixelMoments:
    """Streaming per-pixel mean and variance (Welford, float64) over a sequence of images."""

    def __init__(self):
        self.n = 0
        self.mean = None
        self.m2 = None

    def add(self, image) -> None:
        g = np.asarray(image, dtype=np.float64)
        if g.ndim != 2:
            raise ParameterError(f"images must be 2-D gray, got shape {g.shape}")
        if self.mean is None:
            self.mean = np.zeros_like(g)
            self.m2 = np.zeros_like(g)
        elif g.shape != self.mean.shape:
            raise ParameterError(f"image shape changed from {self.mean.shape} to {g.shape}")
        self.n += 1
        d = g - self.mean
        self.mean += d / self.n
        self.m2 += d * (g - self.mean)

    @property
    def var(self) -> np.ndarray:
        if self.n < 2:
            raise ParameterError(f"a per-pixel std needs at least 2 images, got {self.n}")
        return self.m2 / (self.n - 1)


@dataclass(frozen=True)
class RegionNoise:
    """Per-pixel temporal std in one region (gray levels).

    Attributes
    ----------
    box : (x, y, w, h) px
    level : float, mean gray level of the region
    mean_std, max_std, min_std : float, of the raw per-pixel stds
    mean_std_corrected : float, sqrt(mean var - 1/12) (Sheppard), the analogue noise
    n_pixels, n_images : int
    """

    box: tuple
    level: float
    mean_std: float
    max_std: float
    min_std: float
    mean_std_corrected: float
    n_pixels: int
    n_images: int

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def region_noise(moments: PixelMoments, boxes, *, scale: float = 1.0) -> list[RegionNoise]:
    """Section 3.2.1 statistics in each box (x, y, w, h) px; ``scale`` converts to 8-bit
    gray levels (1/257 for 16-bit images)."""
    var = moments.var * scale ** 2
    mean = moments.mean * scale
    out = []
    H, W = var.shape
    for b in boxes:
        x, y, w, h = (int(v) for v in b)
        if w < 1 or h < 1 or x < 0 or y < 0 or x + w > W or y + h > H:
            raise ParameterError(f"region {b!r} is not inside the {W} x {H} image")
        v = var[y:y + h, x:x + w]
        s = np.sqrt(v)
        corr = float(np.sqrt(max(float(v.mean()) - 1.0 / 12.0, 0.0)))
        out.append(RegionNoise((x, y, w, h), float(mean[y:y + h, x:x + w].mean()), float(s.mean()),
                               float(s.max()), float(s.min()), corr, int(v.size), moments.n))
    return out


def find_flat_regions(mean_image, *, size: int = 30, max_spread: float = 1.0, min_separation: float = 15.0,
                      max_regions: int = 4, scale: float = 1.0) -> list[tuple]:
    """Boxes of ``size`` x ``size`` px where the mean image is nearly constant (spatial std
    below ``max_spread`` gray levels), at gray levels at least ``min_separation`` apart,
    flattest first, spread over the gray range.

    Returns a list of (x, y, w, h), sorted by gray level.
    """
    m = np.asarray(mean_image, np.float64) * scale
    H, W = m.shape
    if H < size or W < size:
        raise ParameterError(f"image {W} x {H} is smaller than a {size} px region")
    step = max(size // 3, 1)
    cands = []
    for y in range(0, H - size + 1, step):
        for x in range(0, W - size + 1, step):
            p = m[y:y + size, x:x + size]
            sp = float(p.std())
            if sp <= max_spread:
                cands.append((sp, float(p.mean()), (x, y, size, size)))
    cands.sort()
    chosen = []
    for sp, lvl, box in cands:
        if all(abs(lvl - l2) >= min_separation for _, l2, _ in chosen):
            chosen.append((sp, lvl, box))
        if len(chosen) >= max_regions:
            break
    return [b for _, _, b in sorted(chosen, key=lambda c: c[1])]
