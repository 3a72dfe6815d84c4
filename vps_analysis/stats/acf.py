"""Autocorrelation: the seed paper's eq. (1) exactly as written, beside the standard estimate.

Eq. (1):  r(u) = sum_{i=1}^{N-M} [x(i) - xbar][x(i+u) - xbar] / (N sigma_x^2),  u = 0..M,
where M is the largest lag (``max_lag``). Every lag sums the same N - M products, so
r(0) = (N - M)/N on average (not 1) and the estimate is flat-weighted, unlike the standard
estimator (sum over N - u products, r(0) = 1; statsmodels ``acf``). sigma_x^2 is the
population variance (1/N) of the whole series.

Eq. (2): sigma_r = 1/sqrt(N - M - 1); the 95 % level is 1.96 sigma_r (0.0201 at N - M = 9500).

References
----------
Seed paper section 3.2.2.1, eq. (1)-(2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import fft as sp_fft
from statsmodels.tsa.stattools import acf as _sm_acf

from vps_centroid.errors import ParameterError

__all__ = ["Autocorrelation", "acf_paper", "acf_standard", "acf_columns", "significance_level",
           "autocorrelation"]


def significance_level(n: int, max_lag: int, *, z: float = 1.96) -> float:
    """Eq. (2): z / sqrt(N - M - 1), the level a truly random series exceeds with 5 % odds.

    >>> round(significance_level(10000, 500), 4)
    0.0201
    """
    pairs = int(n) - int(max_lag)
    if pairs < 2:
        raise ParameterError(f"need N - M >= 2 pairs, got N={n!r}, M={max_lag!r}")
    return float(z / np.sqrt(pairs - 1))


def _check(x, max_lag):
    v = np.asarray(x, dtype=np.float64).ravel()
    m = int(max_lag)
    if m != max_lag or m < 0:
        raise ParameterError(f"max_lag must be a whole number >= 0, got {max_lag!r}")
    if v.size < m + 2:
        raise ParameterError(f"max_lag {m} needs at least {m + 2} frames, got {v.size}")
    return v, m


def acf_paper(x, max_lag: int) -> np.ndarray:
    """Eq. (1) of the seed paper, exactly: N - M products at every lag, over N sigma^2.

    Parameters
    ----------
    x : (N,) float; NaN (dropped frames) contribute no product, and N counts finite values
    max_lag : int, the paper's M (largest lag)

    Returns
    -------
    (max_lag + 1,) float64, r(0..M); NaN if the series is constant.
    """
    v, m = _check(x, max_lag)
    ok = np.isfinite(v)
    n = int(np.count_nonzero(ok))
    d = np.where(ok, v - (v[ok].mean() if n else 0.0), 0.0)
    var = float(np.mean(d[ok] ** 2)) if n else 0.0
    if var == 0.0:
        return np.full(m + 1, np.nan)
    nm = v.size - m
    head = d[:nm]
    # sum_{i<N-M} d[i] d[i+u] for u=0..M via one correlation (FFT-free is fine for these sizes)
    out = np.array([np.dot(head, d[u:u + nm]) for u in range(m + 1)]) if m <= 64 else \
        _corr_fft(head, d, m)
    return out / (n * var)


def _corr_fft(head, d, m):
    nfft = 1 << int(np.ceil(np.log2(len(d) + len(head))))
    fa = np.fft.rfft(d, nfft)
    fb = np.fft.rfft(head, nfft)
    c = np.fft.irfft(fa * np.conj(fb), nfft)
    return c[: m + 1]


def acf_standard(x, max_lag: int) -> np.ndarray:
    """The standard estimate (statsmodels ``acf``, r(0) = 1); NaN slots handled conservatively."""
    v, m = _check(x, max_lag)
    if np.nanstd(v) == 0:
        return np.full(m + 1, np.nan)
    missing = "conservative" if not np.all(np.isfinite(v)) else "none"
    return np.asarray(_sm_acf(v, nlags=m, fft=True, missing=missing), dtype=np.float64)


@dataclass(frozen=True)
class Autocorrelation:
    """ACF of one series by eq. (1) and by the standard estimator.

    Attributes
    ----------
    lags : (M+1,) int, frames
    paper : (M+1,) float, eq. (1)
    standard : (M+1,) float, statsmodels
    significance : float, eq. (2) 95 % level
    n : int, frames (slots) in the series
    last_significant_lag : int, largest lag with |standard| above the level inside a run
        from lag 1 (-1 = none): "correlated up to lag L".
    """

    lags: np.ndarray
    paper: np.ndarray
    standard: np.ndarray
    significance: float
    n: int

    @property
    def last_significant_lag(self) -> int:
        above = np.abs(self.standard[1:]) > self.significance
        if not above.size or not above[0]:
            return -1
        return int(np.argmin(above)) if not above.all() else int(above.size)

    @property
    def fraction_significant(self) -> float:
        return float(np.mean(np.abs(self.paper[1:]) > self.significance)) if self.paper.size > 1 \
            else float("nan")


def autocorrelation(x, max_lag: int = 500) -> Autocorrelation:
    """Both ACF estimates of ``x`` up to ``max_lag`` and the eq. (2) level.

    ``max_lag`` is clipped to N - 2 (a short series cannot have lag 500).
    """
    v = np.asarray(x, dtype=np.float64).ravel()
    m = int(min(max_lag, max(v.size - 3, 0)))
    return Autocorrelation(np.arange(m + 1), acf_paper(v, m), acf_standard(v, m),
                           significance_level(v.size, m), int(v.size))


def acf_columns(v, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Both estimates for every column of a gap-free (N, F) array at once (FFT over axis 0).

    Returns (paper, standard), each (max_lag + 1, F); equal to :func:`acf_paper` and
    :func:`acf_standard` column by column (tested). Constant columns give NaN.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.ndim != 2 or not np.all(np.isfinite(v)):
        raise ParameterError(f"acf_columns needs a finite (N, F) array, got shape {v.shape}")
    n = v.shape[0]
    m = int(max_lag)
    if n < m + 2:
        raise ParameterError(f"max_lag {m} needs at least {m + 2} frames, got {n}")
    d = v - v.mean(axis=0)
    var = np.mean(d * d, axis=0)
    nfft = sp_fft.next_fast_len(n + m + 1, real=True)  # no wrap-around for lags 0..M
    fd = sp_fft.rfft(d, nfft, axis=0)
    full = sp_fft.irfft(fd * np.conj(fd), nfft, axis=0)[: m + 1]      # sum over N - u products
    nm = n - m
    fh = sp_fft.rfft(d[:nm], nfft, axis=0)
    head = sp_fft.irfft(fd * np.conj(fh), nfft, axis=0)[: m + 1]      # sum over N - M products
    with np.errstate(invalid="ignore", divide="ignore"):
        paper = np.where(var > 0, head / (n * var), np.nan)
        standard = np.where(var > 0, full / (n * var), np.nan)
    return paper, standard
