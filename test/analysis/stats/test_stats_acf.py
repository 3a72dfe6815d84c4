import numpy as np
import pytest
from statsmodels.tsa.stattools import acf as sm_acf

from vps_analysis.stats import acf_paper, acf_standard, autocorrelation, significance_level
from vps_analysis.stats.acf import acf_columns
from vps_centroid.errors import ParameterError


def _eq1_loop(x, m):
    n = x.size
    d = x - x.mean()
    var = np.mean(d * d)
    return np.array([sum(d[i] * d[i + u] for i in range(n - m)) for u in range(m + 1)]) / (n * var)


def test_eq2_level_is_0_0201_at_9500_pairs():
    assert significance_level(10_000, 500) == pytest.approx(1.96 / np.sqrt(9499), rel=1e-12)
    assert round(significance_level(10_000, 500), 4) == 0.0201


@pytest.mark.parametrize("m", [5, 64, 65, 200])
def test_acf_paper_is_eq1_term_by_term(m):
    x = np.random.default_rng(m).normal(size=400).cumsum()
    # FFT (ours) vs a loop of N - M products on a random walk (|d| up to ~40, var ~100): the FFT's error is
    # ~eps log2(N) * max|d|^2 / var relative to r(0): ~1e-14; rtol 1e-10 leaves room for other FFT kernels
    assert np.allclose(acf_paper(x, m), _eq1_loop(x, m), rtol=1e-10, atol=1e-12)


def test_acf_paper_r0_is_n_minus_m_over_n_not_one():
    x = np.random.default_rng(1).normal(size=10_000)
    r = acf_paper(x, 500)
    assert r[0] == pytest.approx(9500 / 10_000, abs=0.01)
    assert acf_standard(x, 500)[0] == pytest.approx(1.0)


def test_standard_estimate_is_statsmodels():
    x = np.random.default_rng(2).normal(size=3000).cumsum()
    assert np.allclose(acf_standard(x, 100), sm_acf(x, nlags=100, fft=False), atol=1e-10)   # FFT vs sums: ~1e-14


def test_columns_equal_single_series():
    v = np.random.default_rng(3).normal(size=(1500, 4)).cumsum(axis=0)
    p, s = acf_columns(v, 300)
    for k in range(4):
        # the same FFT per column or on the stack: a few eps of r <= 1 (pocketfft is not BLAS-threaded)
        assert np.allclose(p[:, k], acf_paper(v[:, k], 300), atol=1e-12)
        assert np.allclose(s[:, k], acf_standard(v[:, k], 300), atol=1e-12)


def test_periodic_series_correlates_at_its_period():
    t = np.arange(10_000)
    x = np.sin(2 * np.pi * t / 75) + np.random.default_rng(4).normal(0, 1.0, t.size)
    a = autocorrelation(x, 500)
    assert a.standard[75] > 0.3 and a.standard[37] < -0.3
    assert a.significance == pytest.approx(0.0201, abs=1e-4)


def test_white_noise_mostly_inside_the_band():
    x = np.random.default_rng(5).normal(size=10_000)
    a = autocorrelation(x, 500)
    frac = np.mean(np.abs(a.standard[1:]) > a.significance)
    assert frac < 0.09


def test_acf_rejects_too_short():
    with pytest.raises(ParameterError, match="max_lag 50"):
        acf_paper(np.ones(10), 50)


def test_acf_paper_skips_dropped_frames():
    x = np.random.default_rng(6).normal(size=2000)
    y = x.copy()
    y[100:110] = np.nan
    r = acf_paper(y, 20)
    assert np.all(np.isfinite(r))
    assert r[0] == pytest.approx(1980 / 1990, abs=0.05)
