"""The analysis recovers what each paper preset puts in, on series made with the presets'
own whole-frame motion models (sync wobble, vibration, drift, dropout) plus independent
per-feature noise standing in for line jitter and quantization."""
import numpy as np
import pytest

from vps_analysis.stats import analyse, summary_dict, timebase_from_stamps
from vps_centroid.sim.presets import preset_effects
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator

F = 4


def _series(preset, n, seed=0):
    sim = Simulator(Scene.stationary(radius_px=15.0), preset_effects(preset), seed=seed)
    shift = sim.frame_shifts(n)
    rng = np.random.default_rng(seed)
    base = rng.uniform(100, 500, (1, F))
    x = base + shift[:, :1] + rng.normal(0, 0.012, (n, F))
    y = base + shift[:, 1:] + rng.normal(0, 0.006, (n, F))
    a = 700 + rng.normal(0, 1.0, (n, F))
    tb = timebase_from_stamps(np.arange(n) * 66_666_667)
    return analyse(x, y, a, tb), shift, x


@pytest.mark.parametrize("preset,period", [("camera_sync", 75.0), ("external_sync", 150.0)])
def test_sync_periods_within_5_percent(preset, period):
    ra, _, x = _series(preset, 10_000)
    d = summary_dict(ra)
    assert d["period_frames"]["x"] == pytest.approx(period, rel=0.05)
    assert d["dropouts"] == []
    assert d["aggregate"]["std_x"] == pytest.approx(np.mean(np.std(x, axis=0, ddof=1)), rel=1e-9)


def test_board_sync_no_period_and_short_correlation():
    ra, _, _ = _series("board_sync", 10_000, seed=3)
    d = summary_dict(ra)
    assert d["period_frames"] == {"x": None, "y": None}
    assert d["dropouts"] == []
    lag = ra.axes["x"].acf.last_significant_lag
    assert 5 <= lag <= 60


def test_vcr_drift_period_and_dropout_within_2_s():
    ra, shift, _ = _series("vcr", 25_000, seed=5)
    d = summary_dict(ra)
    assert d["period_frames"]["x"] == pytest.approx(10_000, rel=0.05)
    inside = np.flatnonzero(shift[:, 1] < -0.5)
    start, dur = inside[0] / 15.0, (inside[-1] - inside[0] + 1) / 15.0
    (drop,) = d["dropouts"]
    assert drop["axis"] == "y"
    assert drop["start_s"] == pytest.approx(start, abs=2) and drop["duration_s"] == pytest.approx(dur, abs=2)
    assert drop["offset_px"] == pytest.approx(-1.0, abs=0.05)
    assert d["period_frames"]["y"] is None
