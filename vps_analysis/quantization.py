"""Spatial quantization error of circle centroids (seed paper section 3.1, Fig. 2).

A circle of radius R is rendered with its true centre moved over a grid of sub-pixel
offsets (-0.5..0.5 px in x and y, default step 0.05: 21 x 21 = 441 positions); each
estimator's centroid error is measured at every position, and the standard deviation
of the errors in x and in y is reported per radius.

Conventions (printed with every result): pixel centres at integer coordinates; the
circle has gray level 255 on a background of 0; ``pathre16`` rendering (perimeter pixels
divided into 16 x 16 sub-pixels, output = sub-pixel count capped at 255) as the paper
did, or ``exact`` analytic area; the binary threshold at half coverage (a pixel belongs
to the blob when its output is >= 128).

The estimators are those of :mod:`vps_centroid.extract`, applied through
:func:`vps_centroid.extract.estimate_windows` to a stack of all offsets at once, by
:func:`vps_centroid.quantization.quantization_errors` (the same function gives the pose
covariance its quantization floor).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vps_centroid.errors import ParameterError
from vps_centroid.extract import ESTIMATORS
from vps_centroid.quantization import quantization_errors, subpixel_offsets
from vps_centroid.sim.render import RENDER_MODES

__all__ = ["QuantizationResult", "quantization_study", "PAPER_STD_R20", "CONVENTIONS", "loglog_slope"]

#: The paper's quantization std at R = 20 px (section 3.3), used in its eq. (3) budget.
PAPER_STD_R20 = 0.033835
BINARY_THRESHOLD = 127.5     # >= 128 of 255: half coverage
CONVENTIONS = ("pixel centres at integer coordinates; circle 255 on background 0; "
               "binary threshold at half coverage (>= 128 of the 16x16 count, capped at 255); "
               "true centre moved -0.5..0.5 px in x and y")


@dataclass(frozen=True)
class QuantizationResult:
    """Std of the centroid error per radius and estimator.

    Attributes
    ----------
    radius_px : (R,) float64
    offsets_px : (P,) float64, the offsets used along each axis
    std_x, std_y : dict estimator -> (R,) float64, px
    max_abs : dict estimator -> (R,) float64, px (largest |error| in x or y)
    render : dict estimator -> render mode used
    """

    radius_px: np.ndarray
    offsets_px: np.ndarray
    std_x: dict
    std_y: dict
    max_abs: dict
    render: dict

    def at(self, estimator: str, radius_px: float) -> tuple[float, float]:
        """(std_x, std_y) at the radius nearest ``radius_px``."""
        k = int(np.argmin(np.abs(self.radius_px - radius_px)))
        return float(self.std_x[estimator][k]), float(self.std_y[estimator][k])

    def to_json(self) -> dict:
        return {
            "radius": self.radius_px.tolist(),
            "estimators": {e: {"std_x": self.std_x[e].tolist(), "std_y": self.std_y[e].tolist(),
                               "max_abs": self.max_abs[e].tolist(), "render": self.render[e]}
                           for e in self.std_x},
            "conventions": CONVENTIONS,
            "offsets": self.offsets_px.tolist(),
            "paper": {"radius": 20.0, "std": PAPER_STD_R20},
        }


def _offsets(step: float) -> np.ndarray:
    return subpixel_offsets(step)


def quantization_study(radii_px, *, step: float = 0.05, estimators=ESTIMATORS,
                       render: str | dict = "pathre16", progress=None) -> QuantizationResult:
    """Run the section 3.1 sweep.

    Parameters
    ----------
    radii_px : sequence of float, px (each >= 0.5)
    step : float
        Offset step (px); must divide 1 px evenly.
    estimators : sequence of {"binary", "weighted", "ellipse"}
    render : str or dict
        Render mode (``pathre16`` or ``exact``), for all estimators or per estimator.
    progress : callable, optional
        Called with each radius done (for a progress bar).

    References
    ----------
    Seed paper section 3.1 and Fig. 2; C. B. Bose and I. Amir, IEEE PAMI 12(12), 1990.
    """
    radii = np.asarray(list(radii_px), dtype=np.float64)
    if radii.size == 0 or not np.all(np.isfinite(radii)) or radii.min() < 0.5:
        raise ParameterError(f"radii must be >= 0.5 px, got {radii.tolist()!r}")
    for e in estimators:
        if e not in ESTIMATORS:
            raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {e!r}")
    modes = {e: (render if isinstance(render, str) else render.get(e, "pathre16")) for e in estimators}
    for m in modes.values():
        if m not in RENDER_MODES:
            raise ParameterError(f"render mode must be one of {RENDER_MODES}, got {m!r}")
    off = _offsets(step)
    std_x = {e: np.empty(radii.size) for e in estimators}
    std_y = {e: np.empty(radii.size) for e in estimators}
    mx = {e: np.empty(radii.size) for e in estimators}
    for n, r in enumerate(radii):
        errs = quantization_errors(r, tuple(estimators), step=step, render=modes)
        for e in estimators:
            err = errs[e]
            std_x[e][n] = np.std(err[:, 0])
            std_y[e][n] = np.std(err[:, 1])
            mx[e][n] = np.nanmax(np.abs(err))
        if progress is not None:
            progress(r)
    return QuantizationResult(radii, off, std_x, std_y, mx, modes)


def loglog_slope(radius_px, std_px) -> float:
    """Least-squares slope of log(std) against log(radius)."""
    r = np.asarray(radius_px, dtype=np.float64)
    s = np.asarray(std_px, dtype=np.float64)
    ok = (s > 0) & np.isfinite(s)
    return float(np.polyfit(np.log(r[ok]), np.log(s[ok]), 1)[0])
