import numpy as np
import pytest
from scipy.signal import lfilter

from vps_analysis.stats import dominant_period


def test_camera_sync_like_period_within_one_percent():
    rng = np.random.default_rng(0)
    t = np.arange(10_000)
    x = 0.015 * np.sin(2 * np.pi * t / 75 + 1) + rng.normal(0, 0.0154, t.size)
    p = dominant_period(x, rate_hz=15.0)
    assert p.significant
    assert p.period_frames == pytest.approx(75, rel=0.01)
    assert p.period_s == pytest.approx(5.0, rel=0.01)
    assert p.amplitude_px == pytest.approx(0.015, rel=0.1)


def test_vcr_drift_with_two_and_a_half_cycles_refined_below_one_bin():
    rng = np.random.default_rng(1)
    t = np.arange(25_000)
    x = 0.08 * np.sin(2 * np.pi * t / 10_000 + 2) + rng.normal(0, 0.03, t.size)
    p = dominant_period(x, rate_hz=15.0)
    assert p.significant
    # bins are 25000/k frames: 12500 or 8333 near 10000; refined within 5 %
    assert p.period_frames == pytest.approx(10_000, rel=0.05)


def test_no_false_periods_on_white_noise_over_many_seeds():
    claims = sum(dominant_period(np.random.default_rng(s).normal(size=2000)).significant
                 for s in range(200))
    assert claims <= 2  # <= 1 %


def test_no_period_on_board_sync_like_ar1_noise():
    claims = 0
    for s in range(60):
        rng = np.random.default_rng(100 + s)
        ar = lfilter([1.0], [1.0, -0.9], rng.normal(size=6000))[1000:]
        x = 0.004 * ar + rng.normal(0, 0.02, ar.size)
        claims += dominant_period(x, rate_hz=15.0).significant
    assert claims == 0


def test_nothing_claimed_on_a_constant_series():
    p = dominant_period(np.full(500, 3.0))
    assert not p.significant and p.period_frames is None
