import numpy as np
import pytest

from vps_analysis.stats import block_means, block_std, repeatability


def test_repeatability_matches_direct_std_and_paper_average():
    rng = np.random.default_rng(0)
    x = rng.normal(100, 0.02, (5000, 3)) * np.array([1, 1, 1])
    y = rng.normal(50, 0.01, (5000, 3))
    a = rng.normal(700, 1.1, (5000, 3))
    r = repeatability(x, y, a, ids=[4, 7, 9])
    assert [f.id for f in r.features] == [4, 7, 9]
    assert r.features[1].std_x == pytest.approx(np.std(x[:, 1], ddof=1))
    assert r.std_x == pytest.approx(np.mean(np.std(x, axis=0, ddof=1)))
    assert r.std_area == pytest.approx(1.1, rel=0.05)
    assert r.features[0].mean_y == pytest.approx(50, abs=0.001)


def test_block_means_drop_partial_blocks_and_blocks_over_gaps():
    v = np.arange(10.0)
    v[4] = np.nan
    bm = block_means(v, 3)
    assert bm.shape == (3,)
    assert bm[0] == pytest.approx(1.0) and np.isnan(bm[1]) and bm[2] == pytest.approx(7.0)


def test_white_noise_block_std_falls_as_one_over_sqrt_m():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 0.02, (32_000, 2))
    b = block_std(x, x, None, [1, 4, 16, 32])
    assert np.allclose(b.std_x, 0.02 / np.sqrt([1, 4, 16, 32]), rtol=0.1)
    assert b.reduction_x == pytest.approx(1 - 1 / np.sqrt(32), abs=0.05)


def test_correlated_noise_averages_worse_than_white():
    rng = np.random.default_rng(2)
    e = rng.normal(size=40_000)
    ar = np.empty_like(e)
    ar[0] = 0
    for i in range(1, e.size):
        ar[i] = 0.95 * ar[i - 1] + e[i]
    b = block_std(ar[:, None], ar[:, None], None, [1, 32])
    assert b.std_x[1] > 2 * b.white_expectation("x")[1]
