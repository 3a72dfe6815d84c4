import allantools
import numpy as np
import pytest

from vps_analysis.stats import allan_deviation, name_slope
from vps_analysis.stats.allan import oadev_columns, octave_taus


def test_vectorised_oadev_equals_allantools():
    v = np.random.default_rng(0).normal(size=(3000, 2)).cumsum(axis=0) * 0.01
    tau_s, ad, _e, _n = allantools.oadev(v[:, 1], rate=15.0, data_type="freq", taus="octave")
    assert np.allclose(tau_s * 15, octave_taus(3000))
    # cumulative sums of 3000 values (ours) vs allantools' differences: ~N eps relative = 7e-13
    assert np.allclose(oadev_columns(v, octave_taus(3000))[:, 1], ad, rtol=1e-10)


@pytest.mark.parametrize("kind,slope", [("white", -0.5), ("random walk", 0.5), ("drift", 1.0)])
def test_slopes_are_named(kind, slope):
    rng = np.random.default_rng(1)
    n = 20_000
    if kind == "white":
        y = rng.normal(size=n)
    elif kind == "random walk":
        y = rng.normal(size=n).cumsum()
    else:
        y = np.arange(n) * 1e-3 + rng.normal(0, 1e-3, n)
    a = allan_deviation(y, rate_hz=15.0)
    long = a.regimes[-1]
    assert long[3] == kind
    assert long[2] == pytest.approx(slope, abs=0.15)


def test_white_adev_is_sigma_over_sqrt_tau():
    a = allan_deviation(np.random.default_rng(2).normal(0, 0.02, 32_000), rate_hz=15.0)
    assert np.allclose(a.adev[:8], 0.02 / np.sqrt(a.tau_frames[:8]), rtol=0.1)
    assert a.tau_s[1] == pytest.approx(2 / 15.0)


def test_name_slope_flicker():
    assert name_slope(0.1) == "flicker" and name_slope(float("nan")) == "unknown"
