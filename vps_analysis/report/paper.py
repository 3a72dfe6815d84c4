"""What the seed paper states, as numbers to set beside ours.

References
----------
Seed paper section 3.2.2.1-3.2.2.4 (std of x, y, area; periods; Fig. 7's "about 30 % or
more" at M = 32), section 3.3 (Table 1), DESIGN.md "Paper presets".
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PaperConfig", "CONFIGS", "TABLE1_MOVES_PX", "TABLE1_STD_PX", "closest_config"]


@dataclass(frozen=True)
class PaperConfig:
    """One video configuration of Fig. 4 as section 3.2.2 reports it (None: not stated)."""

    name: str
    title: str
    std_x_px: float | None
    std_y_px: float | None
    std_area_px2: float | None
    period_frames: float | None
    structure: str


CONFIGS = (
    PaperConfig("camera_sync", "camera-driven sync (Fig. 4a, 3.2.2.1)", 0.0187, 0.0177, 1.128, 75.0,
                "periodic, about 75 images (5 s), x and y; area correlated to ~150 lags"),
    PaperConfig("board_sync", "board-driven sync (Fig. 4b, 3.2.2.2)", 0.0221, 0.0076, 0.813, None,
                "no periodicity; ACF slightly above 0.02 up to lag ~30"),
    PaperConfig("external_sync", "external sync (Fig. 4c, 3.2.2.3)", 0.0202, 0.0121, 1.078, 150.0,
                "slight periodicity, about 150 images (10 s)"),
    PaperConfig("vcr", "U-Matic VCR + TBC (Fig. 4d, 3.2.2.4)", 0.06, None, None, 10_000.0,
                "x drift, period ~400 groups of 25 (~12 min); y drops ~1 px for ~30 s"),
)

#: Table 1 (section 3.3): average horizontal move per point (px) and std of the moves (px)
TABLE1_MOVES_PX = np.array([0.6424, 0.6878, 0.6611, 0.6379, 0.6942, 0.6537, 0.6290, 0.6812, 0.6481])
TABLE1_STD_PX = np.array([0.04933, 0.01438, 0.06840, 0.03635, 0.03746, 0.06357, 0.04081, 0.02662,
                          0.02884])


def closest_config(std_x: float, std_y: float, std_area: float | None = None,
                   period_frames: float | None = None, dropout: bool = False) -> tuple[str, float]:
    """The paper configuration nearest to these numbers, and the distance (sum of squared
    log ratios of the stated stds, plus 1 for a period/dropout mismatch). A VCR-like
    dropout or a period over 2000 frames picks ``vcr``."""
    if dropout or (period_frames is not None and period_frames > 2000):
        return "vcr", 0.0
    best = ("", np.inf)
    for c in CONFIGS[:3]:
        d = 0.0
        for ours, theirs in ((std_x, c.std_x_px), (std_y, c.std_y_px), (std_area, c.std_area_px2)):
            if ours is not None and theirs is not None and ours > 0 and np.isfinite(ours):
                d += float(np.log(ours / theirs) ** 2)
        has_p = period_frames is not None
        if has_p != (c.period_frames is not None):
            d += 1.0
        elif has_p and c.period_frames:
            d += float(np.log(period_frames / c.period_frames) ** 2)
        if d < best[1]:
            best = (c.name, d)
    return best
