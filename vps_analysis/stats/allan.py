"""Overlapping Allan deviation of a centroid series, with its log-log slopes named.

The centroid positions are passed to allantools as *frequency-type* data (``data_type=
"freq"``): each position is one sample y(i) of the quantity whose stability is asked,
exactly the series the paper block-averages in Fig. 7. The overlapping ADEV at tau = m
frames is then close to the std of m-frame block means (white noise), and the slopes of
log ADEV vs log tau read as for frequency data: white -1/2, flicker 0, random walk +1/2,
linear drift +1. (Phase-type data would shift every slope by -1.)

References
----------
Seed paper section 3.2.2 (block averaging, Fig. 7); IEEE Std 1139; allantools.oadev.
"""
from __future__ import annotations

from dataclasses import dataclass

import allantools
import numpy as np

from vps_centroid.errors import ParameterError

from .timebase import fill_gaps

__all__ = ["NOISE_SLOPES", "AllanDeviation", "allan_deviation", "name_slope", "oadev_columns",
           "octave_taus"]

NOISE_SLOPES = {"white": -0.5, "flicker": 0.0, "random walk": 0.5, "drift": 1.0}
#: slopes near -1 are not one of the four: a period being averaged out, or anti-correlated
#: (phase-like) noise
ANTI_SLOPE = -1.0


def name_slope(slope: float) -> str:
    """The noise type whose ADEV slope is nearest ``slope`` (frequency-type data)."""
    if not np.isfinite(slope):
        return "unknown"
    if slope < -0.75:
        return "periodic or anti-correlated"
    return min(NOISE_SLOPES, key=lambda k: abs(NOISE_SLOPES[k] - slope))


@dataclass(frozen=True)
class AllanDeviation:
    """Overlapping ADEV at octave taus.

    Attributes
    ----------
    tau_frames : (K,) float, averaging time in frames
    tau_s : (K,) float, seconds
    adev : (K,) float, px
    n_pairs : (K,) int, terms in each estimate
    slopes : (K-1,) float, d log adev / d log tau between successive taus
    regimes : tuple of (tau_from_frames, tau_to_frames, slope, name): runs of successive
        slopes with one name, over taus up to N/10 (beyond, too few averages to name one)
    filled_frames : int, dropped slots filled by interpolation before the computation
    """

    tau_frames: np.ndarray
    tau_s: np.ndarray
    adev: np.ndarray
    n_pairs: np.ndarray
    slopes: np.ndarray
    regimes: tuple
    filled_frames: int = 0

    def to_dict(self) -> dict:
        return {"tau_frames": self.tau_frames, "tau_s": self.tau_s, "adev": self.adev,
                "slopes": self.slopes, "filled_frames": self.filled_frames,
                "regimes": [{"tau_from_frames": a, "tau_to_frames": b, "slope": s, "noise": n}
                            for a, b, s, n in self.regimes]}


def allan_deviation(series, *, rate_hz: float = 1.0, taus="octave") -> AllanDeviation:
    """Overlapping Allan deviation of a position series (frequency-type data).

    Parameters
    ----------
    series : (N,) float, px; NaN slots are linearly interpolated and counted
    rate_hz : float, frame rate
    taus : "octave" or array of tau in frames

    Returns
    -------
    AllanDeviation
    """
    y, filled = fill_gaps(series)
    if y.size < 4:
        raise ParameterError(f"Allan deviation needs at least 4 frames, got {y.size}")
    if not rate_hz > 0:
        raise ParameterError(f"rate_hz must be > 0, got {rate_hz!r}")
    t_arg = taus if isinstance(taus, str) else np.asarray(taus, float) / rate_hz
    tau_s, adev, _err, n = allantools.oadev(y, rate=float(rate_hz), data_type="freq", taus=t_arg)
    tau_s, adev, n = np.asarray(tau_s), np.asarray(adev), np.asarray(n)
    ok = np.isfinite(adev) & (adev > 0)
    tau_s, adev, n = tau_s[ok], adev[ok], n[ok]
    tau_f = tau_s * rate_hz
    slopes = np.diff(np.log(adev)) / np.diff(np.log(tau_f)) if adev.size > 1 else np.zeros(0)
    regimes = []
    for k, s in enumerate(slopes):
        if tau_f[k + 1] > y.size / 10:  # fewer than 10 independent averages: slope not named
            break
        nm = name_slope(s)
        if regimes and regimes[-1][3] == nm:
            a, _b, _s, _n = regimes[-1]
            s_run = float(np.log(adev[k + 1] / adev[int(np.searchsorted(tau_f, a))])
                          / np.log(tau_f[k + 1] / a))
            regimes[-1] = (a, float(tau_f[k + 1]), s_run, nm)
        else:
            regimes.append((float(tau_f[k]), float(tau_f[k + 1]), float(s), nm))
    return AllanDeviation(tau_f, tau_s, adev, n.astype(np.int64), slopes, tuple(regimes), filled)


def octave_taus(n: int) -> np.ndarray:
    """Octave averaging times 1, 2, 4, ... frames with at least one overlapping pair (as
    allantools ``taus="octave"``)."""
    k = int(np.floor(np.log2(max((n - 1) / 2, 1)))) + 1
    return 2 ** np.arange(k)


def oadev_columns(v, taus_frames) -> np.ndarray:
    """Overlapping ADEV (frequency-type data) of every column of a gap-free (N, F) array.

    Same estimator as ``allantools.oadev(..., data_type="freq")`` (tested against it),
    vectorised over columns: phase x = cumsum(y) tau0; sigma^2(m tau0) = sum_i
    (x[i+2m] - 2 x[i+m] + x[i])^2 / (2 (m tau0)^2 (N + 1 - 2m)). Unit of ``v``; rate-free.

    Returns (K, F) float64.
    """
    y = np.asarray(v, dtype=np.float64)
    x = np.vstack([np.zeros((1, y.shape[1])), np.cumsum(y, axis=0)])
    out = []
    for m in np.asarray(taus_frames, int):
        d = x[2 * m:] - 2 * x[m:-m] + x[:-2 * m]
        out.append(np.sqrt(np.mean(d * d, axis=0) / (2.0 * m * m)))
    return np.array(out)
