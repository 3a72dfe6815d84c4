"""``line_jitter``: see :class:`LineJitter` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.signal import lfilter

from ...errors import ParameterError
from ._base import Effect, FitPlan, GapModel, check

__all__ = ['LineJitter']


@dataclass(frozen=True)
class LineJitter(Effect):
    """Random horizontal shift of each scan line (horizontal jitter, section 3.2.2).

    Each line ``i`` of a frame is moved by ``d_i`` px, an AR(1) sequence down the frame
    (``d_i = rho d_{i-1} + sqrt(1 - rho^2) sigma e_i``, stationary std ``sigma_px``);
    independent between frames.

    Moves: std of x (binary and weighted; weighted std ~ 0.74 sigma / sqrt(r px) for
    independent lines), std of the binary area (line ends cross pixel centres), a little
    std of binary y; the x std falls with radius (section 3.2.4); not the mean.

    Parameters
    ----------
    sigma_px : float
        Std of a line's shift (px), >= 0.
    line_correlation : float
        Correlation between consecutive lines, in [0, 1).
    """

    name: ClassVar[str] = "line_jitter"
    stage: ClassVar[str] = "motion"
    sigma_px: float = 0.05
    line_correlation: float = 0.0

    def __post_init__(self):
        check("line_jitter.sigma_px", self.sigma_px, lo=0.0)
        check("line_jitter.line_correlation", self.line_correlation, lo=0.0)
        if not self.line_correlation < 1.0:
            raise ParameterError(f"line_jitter.line_correlation must be < 1, got {self.line_correlation!r}")

    @property
    def max_shift_px(self) -> float:
        return 6.0 * self.sigma_px

    def line_shifts(self, rng: np.random.Generator, n_lines: int) -> np.ndarray:
        """(H,) float64 shift of each line of one frame (px), clipped at 6 sigma."""
        e = rng.standard_normal(n_lines)
        rho = self.line_correlation
        if rho > 0:
            e[0] /= math.sqrt(1.0 - rho * rho)             # start in the stationary state
            e = lfilter([math.sqrt(1.0 - rho * rho)], [1.0, -rho], e)
        m = self.max_shift_px
        return np.clip(e * self.sigma_px, -m, m)


# -- gap diagnosis ------------------------------------------------------------------------
def _proxy(px, params):
    """A feature moves by the mean of its scan lines' shifts weighted by each line's share of
    the circle's area (each line's first moment moves with the line)."""
    F, N = px.t.size, px.W.shape[1]
    sigma = float(params.get("sigma_px", 0.0))
    # (white_equivalent_sigma_px is derived, for reports)
    rho = float(params.get("line_correlation", 0.0))
    if rho > 0:
        e = px.line_normals()
        c = math.sqrt(1.0 - rho * rho)
        e = e.copy()
        e[:, 0] /= c
        e = np.clip(lfilter([c], [1.0, -rho], e, axis=1), -6, 6)
    else:
        e = px.line_normals_clipped()
    d = np.zeros((F, N, 2))
    d[:, :, 0] = sigma * (e @ px.W)
    return d


def _fit(fc):
    """Start sigma from the excess std of x differences between features (line jitter is
    independent between features, the common mode cancels); fit log sigma and a logit of
    the line correlation (0-0.98)."""
    ex2 = math.exp(2 * fc.rec_stat("dif_std_x")) - math.exp(2 * fc.base_stat("dif_std_x"))
    s0 = math.sqrt(max(ex2, 1e-8) / fc.line_gain)

    def unpack(v):
        s_, rho = float(math.exp(v[0])), float(0.98 / (1 + math.exp(-v[1])))
        # sigma and rho trade along a ridge at short correlation lengths; what a centroid
        # sees is the white-line equivalent sigma * sqrt((1 + rho) / (1 - rho))
        return {"sigma_px": s_, "line_correlation": rho,
                "white_equivalent_sigma_px": s_ * math.sqrt((1 + rho) / (1 - rho))}
    return FitPlan(np.array([math.log(s0), -3.0]), unpack)


def _words(p):
    f = "{:.3g}".format
    return (f"scan-line jitter: each video line shifted at random by {f(p['sigma_px'])} px "
            f"(correlation between lines {p.get('line_correlation', 0.0):.2g}; as white jitter "
            f"{f(p.get('white_equivalent_sigma_px', p['sigma_px']))} px)")


EFFECT = LineJitter
#: held out by time blocks: the jitter is independent between frames
GAP = GapModel(kind="centroid", stats=("dif_std_x", "corr_shared_x", "corr_apart_x", "std_x", "std_area"),
               split="time", fit=_fit, proxy=_proxy, words=_words)
