import numpy as np
import pytest

from vps_analysis.stats import drift, find_steps, warmup

RATE = 15.0


def _y(n=25_000, seed=0):
    return np.random.default_rng(seed).normal(0, 0.02, n)


def test_vcr_dropout_found_with_start_and_duration_within_2_s():
    y = _y()
    t = np.arange(y.size) / RATE
    y[(t >= 600) & (t < 630)] -= 1.0
    drops, shifts = find_steps(y, rate_hz=RATE, axis="y")
    assert len(drops) == 1 and not shifts
    d = drops[0]
    assert d.axis == "y"
    assert d.start_s == pytest.approx(600, abs=2) and d.duration_s == pytest.approx(30, abs=2)
    assert d.offset_px == pytest.approx(-1.0, abs=0.05)


@pytest.mark.parametrize("seed", range(5))
def test_no_dropout_where_there_is_none(seed):
    x = _y(seed=seed) + 0.08 * np.sin(2 * np.pi * np.arange(25_000) / 10_000)
    assert find_steps(x, rate_hz=RATE) == ((), ())


def test_a_lasting_shift_is_a_shift_not_a_dropout():
    y = _y(seed=3)
    y[12_000:] += 0.3
    drops, shifts = find_steps(y, rate_hz=RATE, axis="y")
    assert not drops and len(shifts) == 1
    assert shifts[0].time_s == pytest.approx(12_000 / RATE, abs=1)
    assert shifts[0].offset_px == pytest.approx(0.3, abs=0.02)


def test_warmup_settling_detected_and_absent_when_none():
    t = np.arange(27_000) / RATE
    x = _y(27_000, seed=4) + 0.1 * np.exp(-t / 300)
    w = warmup(x, rate_hz=RATE)
    assert w.detected and w.tau_s == pytest.approx(300, rel=0.2)
    assert w.settling_s == pytest.approx(300 * np.log(0.1 / 0.02), rel=0.25)
    assert not warmup(_y(seed=5), rate_hz=RATE).detected


def test_drift_blocks_of_25_like_fig_10():
    x = _y() + 0.08 * np.sin(2 * np.pi * np.arange(25_000) / 10_000)
    d = drift(x, rate_hz=RATE)
    assert d.block_size == 25 and d.block_mean_px.size == 1000
    assert d.peak_to_peak_px == pytest.approx(0.16, abs=0.03)
