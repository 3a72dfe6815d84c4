import numpy as np
import pytest
from statsmodels.stats.diagnostic import acorr_ljungbox

from vps_analysis.stats import randomness


def test_ljung_box_equals_statsmodels():
    x = np.random.default_rng(0).normal(size=800)
    x[1:] += 0.2 * x[:-1]
    r = randomness(x, lags=15)
    ref = float(acorr_ljungbox(x, lags=[15])["lb_pvalue"].iloc[0])
    # the same Q statistic from our ACF and statsmodels' (~1e-14 apart); the chi2 tail's relative
    # sensitivity dp/p = dQ/2 at Q ~ 15 amplifies it to ~1e-13: rel 1e-8
    assert r.ljung_box_p == pytest.approx(ref, rel=1e-8)


def test_white_noise_passes_and_ar1_fails():
    rng = np.random.default_rng(1)
    w = randomness(rng.normal(size=5000))
    assert w.runs_p > 0.01 and w.ljung_box_p > 0.01
    e = rng.normal(size=5000)
    for i in range(1, e.size):
        e[i] += 0.5 * e[i - 1]
    c = randomness(e)
    assert c.runs_p < 1e-6 and c.ljung_box_p < 1e-6 and not c.is_random()
