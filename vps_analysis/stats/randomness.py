"""Randomness tests of a centroid series as p-values (small p: not a random sequence).

References
----------
Seed paper section 3.2.2 ("a test to check the randomness of x, y, and area"); Wald-
Wolfowitz runs test (statsmodels ``runstest_1samp``); Ljung-Box portmanteau test, the
statistic of statsmodels ``acorr_ljungbox`` computed from statsmodels' FFT ``acf`` (the
former correlates in O(N^2): 0.65 s at N = 25,000).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats as _st
from statsmodels.sandbox.stats.runs import runstest_1samp
from statsmodels.tsa.stattools import acf as _sm_acf

from vps_centroid.errors import ParameterError

from .timebase import fill_gaps

__all__ = ["Randomness", "randomness"]


@dataclass(frozen=True)
class Randomness:
    """Two randomness tests.

    Attributes
    ----------
    runs_p : float, runs above/below the median (two-sided)
    runs_z : float
    ljung_box_p : float, Ljung-Box at ``ljung_box_lags``
    ljung_box_lags : int
    filled_frames : int, dropped slots interpolated before testing
    """

    runs_p: float
    runs_z: float
    ljung_box_p: float
    ljung_box_lags: int
    filled_frames: int = 0

    def is_random(self, alpha: float = 0.01) -> bool:
        return bool(self.runs_p >= alpha and self.ljung_box_p >= alpha)

    def to_dict(self) -> dict:
        return {"runs_p": self.runs_p, "runs_z": self.runs_z, "ljung_box_p": self.ljung_box_p,
                "ljung_box_lags": self.ljung_box_lags, "filled_frames": self.filled_frames}


def randomness(series, *, lags: int | None = None) -> Randomness:
    """Runs test and Ljung-Box test on ``series``.

    Parameters
    ----------
    series : (N,) float; NaN slots are interpolated (counted in ``filled_frames``)
    lags : int, Ljung-Box lag, default min(20, N // 5)
    """
    y, filled = fill_gaps(series)
    if y.size < 10:
        raise ParameterError(f"randomness tests need at least 10 frames, got {y.size}")
    if np.ptp(y) == 0:
        return Randomness(float("nan"), float("nan"), float("nan"), 0, filled)
    L = int(lags or min(20, y.size // 5))
    med = float(np.median(y))
    z, p = runstest_1samp(y[y != med], cutoff=med, correction=True) if np.any(y != med) \
        else (np.nan, np.nan)
    r = np.asarray(_sm_acf(y, nlags=L, fft=True))[1:]
    q = y.size * (y.size + 2) * float(np.sum(r * r / (y.size - np.arange(1, L + 1))))
    return Randomness(float(p), float(z), float(_st.chi2.sf(q, L)), L, filled)
