"""Presets against section 3.2.2, measured from the images (binary centroid, 36 features).

Numbers are means over the features of a 6 x 6 target (r = 15 px) at a sub-pixel
placement; the preset table and its spread over placements come from
``python -m vps_centroid.sim.tuning`` (see vps_centroid/sim/presets.py). Long runs are
marked slow.
"""
import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.sim import effects as E
from vps_centroid.sim.presets import PAPER, PRESETS, preset_effects
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator
from vps_centroid.sim.tuning import autocorrelation, dominant_period, measure_stationary, radius_study, summarize

PLACE = (0.37, 0.71)


def _summary(preset, frames, seed=1, opencv=False, offset=PLACE):
    scene = Scene.stationary(radius_px=15.0, offset_px=offset)
    return summarize(measure_stationary(scene, preset_effects(preset), frames, seed=seed, opencv=opencv))


def _near(value, paper, tol=0.15):
    return abs(value - paper) <= tol * paper


def test_preset_names_and_unknown():
    assert PRESETS == ("ideal", "camera_sync", "board_sync", "external_sync", "vcr")
    with pytest.raises(ParameterError, match="unknown preset 'vhs'"):
        preset_effects("vhs")


def test_ideal_is_quantization_only_and_still():
    s = _summary("ideal", 20)
    # identical images give identical centroids: only the float rounding of a std of ~300 px values
    assert s["std_x"] < 1e-12 and s["std_y"] < 1e-12 and s["std_area"] == 0.0
    assert 0.0 < abs(s["mean_error_x"]) < 0.05        # section 3.1's bias of the binary centroid


def test_camera_sync_gives_section_322_numbers_and_opencv_agrees():
    s = _summary("camera_sync", 300, opencv=True)
    ref = PAPER["camera_sync"]
    for k in ("std_x", "std_y", "std_area"):
        assert _near(s[k], ref[k]), (k, s[k], ref[k])
        assert _near(s["cv_" + k], s[k], 0.02)        # an independent thresholded centroid: the same
    assert s["block32_reduction_x"] >= 0.30 and s["block32_reduction_y"] >= 0.30


def test_board_sync_x_and_area_match_and_y_sits_at_the_binary_coupling_floor():
    scene = Scene.stationary(radius_px=15.0, offset_px=PLACE)
    ser = measure_stationary(scene, preset_effects("board_sync"), 300, seed=1, opencv=False)
    s = summarize(ser)
    ref = PAPER["board_sync"]
    assert _near(s["std_x"], ref["std_x"]) and _near(s["std_area"], ref["std_area"])
    # documented miss: y is above the paper's 0.0076 (by 26 % averaged over placements, 13 %
    # at this one) because purely horizontal motion already moves the binary y by ~0.4 of x
    # at r = 15 (next test)
    assert ref["std_y"] < s["std_y"] < 1.4 * ref["std_y"]
    # ... but that is a mean over 36 sub-pixel phases; the paper measured one circle, and
    # about half of single circles are within 15 % of (or below) its 0.0076 (47 % here)
    sy = np.std(ser.y, axis=0, ddof=1)
    assert 0.25 < np.mean(sy <= 1.15 * ref["std_y"]) < 0.75 and sy.min() < 0.5 * ref["std_y"]


def test_horizontal_motion_alone_moves_the_binary_y_by_about_0_4_of_x_with_or_without_blur():
    # the coupling is the lattice of pixel centres in a thresholded circle: optical blur (a
    # Gaussian PSF on the irradiance) leaves the 50 % contour a circle, so it stays
    # (measured here 0.368 sharp, 0.364 at 1 px; over 4 placements 0.42 -> 0.35, no trend)
    ratios = []
    for blur in (0.0, 1.0):
        scene = Scene.stationary(radius_px=15.0, offset_px=PLACE, blur_sigma_px=blur)
        s = summarize(measure_stationary(scene, [E.Vibration(sigma_x_px=0.02, sigma_y_px=0.0)], 300, seed=2,
                                         opencv=False))
        ratios.append(s["std_y"] / s["std_x"])
    assert all(0.3 < r < 0.45 for r in ratios)
    assert abs(ratios[1] - ratios[0]) < 0.05


def test_vcr_drift_and_dropout_over_25000_frames_of_shifts():
    sim = Simulator(Scene.stationary(radius_px=15.0), preset_effects("vcr"), seed=3)
    d = sim.frame_shifts(25000)
    drift = [e for e in sim.effects if e.name == "slow_drift"][0]
    x = drift.frame_shifts(np.arange(25000) / 15.0, np.random.default_rng(0))[:, 0]
    assert abs(dominant_period(x) - 10000) < 500
    low = d[:, 1] < -0.9
    assert low.sum() == 450 and np.all(np.diff(np.flatnonzero(low)) == 1)     # one 30 s drop of ~1 px


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["board_sync", "external_sync"])
def test_other_presets_x_and_area_within_15_percent(preset):
    s = _summary(preset, 600, opencv=True)
    ref = PAPER[preset]
    for k in ("std_x", "std_area"):
        assert _near(s[k], ref[k]), (k, s[k], ref[k])
        assert _near(s["cv_" + k], s[k], 0.02)
    if preset == "external_sync":
        assert _near(s["std_y"], ref["std_y"])
    assert s["block32_reduction_x"] >= 0.30 and s["block32_reduction_y"] >= 0.30


@pytest.mark.slow
@pytest.mark.parametrize("preset, period", [("camera_sync", 75), ("external_sync", 150)])
def test_sync_periods(preset, period):
    s = _summary(preset, 1500)
    assert abs(s["period_x_frames"] - period) < 0.15 * period


@pytest.mark.slow
def test_board_sync_autocorrelation_above_002_to_lag_30_and_not_beyond():
    scene = Scene.stationary(radius_px=15.0, offset_px=PLACE)
    ser = measure_stationary(scene, preset_effects("board_sync"), 3000, seed=5, opencv=False)
    r = np.nanmean(autocorrelation(ser.x, 120), axis=1)
    assert np.all(r[1:31] > 0.02)                    # above the paper's 0.02 up to lag 30 ...
    sig = 1.96 / np.sqrt(3000 - 120 - 1)             # eq. (2): the 95 % level for this N - M
    assert np.abs(r[45:120]).mean() < sig             # ... and not significant beyond


@pytest.mark.slow
def test_radius_study_horizontal_falls_vertical_barely():
    res = radius_study(radii=(28.0, 56.0, 84.0), n_frames=200, placements=1)
    assert res["slope_x"] < -0.2 and res["slope_y"] > -0.15
    assert res["std_x"][-1] < 0.8 * res["std_x"][0]


@pytest.mark.slow
def test_video_link_effects_move_repeatability_as_section_323_says():
    # common random numbers: the same seed gives the same jitter and noise draws in each run
    scene = Scene.stationary(radius_px=15.0, offset_px=PLACE)
    base = preset_effects("camera_sync")

    def stds(extra):
        s = summarize(measure_stationary(scene, base + tuple(extra), 200, seed=9, opencv=False))
        return np.array([s["std_x"], s["std_y"]])

    ref = stds([])
    assert np.all(np.abs(stds([E.Gain(amplitude_vpp=0.6)]) - ref) < 0.004)            # 3.2.3.2
    assert np.all(np.abs(stds([E.Lowpass(cable_length_m=213.0)]) - ref) < 0.007)       # 3.2.3.3, 700 ft
    low = stds([E.CoherentNoise(amplitude_mv=15.0)])
    high = stds([E.CoherentNoise(amplitude_mv=150.0)])
    # 3.2.3.1: 15 mV is the floor ("leveling out"); the sync-edge coupling of coherent_noise
    # adds ~0.003 px in x there (0.11 px shifts on 10 % of the lines)
    assert np.all(np.abs(low - ref) < 0.004)
    assert np.all(high > low + 0.002)                                                   # more at 150 mV
