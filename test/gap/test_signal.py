"""Signal-stage effects in the gap diagnosis (lowpass, coherent_noise) against the simulator."""
import math

import numpy as np
import pytest
from scipy.signal import freqz

from vps_analysis.gap.baseline import make_baseline
from vps_analysis.gap.measure import measure
from vps_analysis.gap.signal import PhasedCoherentNoise, SignalModel, estimate_wave, lowpass_minus3db_hz
from vps_analysis.gap.signature import Selection
from vps_centroid.sim.effects import CoherentNoise, Gain, GrayNoise, Lowpass, VideoTiming
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator, effect_rng

SCENE = Scene.stationary(radius_px=15.0, offset_px=(0.27, -0.13), plate_level=40, circle_level=210)
WAVE = CoherentNoise(amplitude_mv=9.0, frequency_hz=31371.0, duty=0.12)


def _images(effects, n, seed, scene=SCENE):
    return [f.image for f in Simulator(scene, effects, seed=seed).run(n)]


def _obs(images, scene=SCENE):
    return measure(((k / scene.fps, im) for k, im in enumerate(images)), scene.target)


def _true_phases(effect, seed, n):
    ph0 = effect_rng(seed, effect, 0, 0).uniform()          # the simulator's draw (one per recording)
    return np.mod(ph0 + effect.frequency_hz * np.arange(n) / SCENE.fps, 1.0)


def test_wave_frequency_duty_amplitude_and_phases_read_from_the_plate():
    n = 24
    rec = _obs(_images([GrayNoise(sigma_gray=0.7), WAVE], n, 3))
    w = estimate_wave(rec)
    assert w is not None
    assert abs(w.frequency_hz - 31371.0) < 1.0
    assert abs(w.duty - 0.12) < 0.005
    assert abs(w.amplitude_mv / 9.0 - 1) < 0.05
    # the wave's phase in the middle of each frame (a frequency error of a fraction of a Hz
    # tilts the phase across the frame's 33 ms; the model renders with the same frequency)
    t_mid = 0.0167
    err = np.mod(w.phases + w.frequency_hz * t_mid - _true_phases(WAVE, 3, n) - 31371.0 * t_mid + 0.5, 1.0) - 0.5
    assert np.abs(err).max() < 0.003


def test_no_wave_in_a_clean_recording():
    rec = _obs(_images([GrayNoise(sigma_gray=0.7)], 12, 4))
    assert estimate_wave(rec) is None


def test_phased_wave_renders_the_simulators_own_images():
    n = 4
    plain = _images([GrayNoise(sigma_gray=0.7), WAVE], n, 5)
    ph = _true_phases(WAVE, 5, n)
    phased = _images([GrayNoise(sigma_gray=0.7), PhasedCoherentNoise(
        amplitude_mv=9.0, frequency_hz=31371.0, duty=0.12, frame_phases=tuple(ph), fps=SCENE.fps)], n, 5)
    diff = sum(int(np.count_nonzero(a != b)) for a, b in zip(plain, phased))
    # identical up to float rounding of the phase exactly at a pulse edge
    assert diff <= 2


def test_lowpass_minus3db_matches_the_filters_response():
    fp = VideoTiming().pixel_rate_hz(640)
    for fc in (0.5e6, 1.5e6, 2.5e6):
        f3 = lowpass_minus3db_hz(fc, 640)
        a = 1.0 - math.exp(-2.0 * math.pi * fc / fp)
        _, h = freqz([a], [1.0, -(1.0 - a)], worN=[2 * math.pi * f3 / fp])
        assert abs(abs(h[0]) - 1 / math.sqrt(2)) < 1e-9
    assert abs(lowpass_minus3db_hz(0.2e6, 640) / 0.2e6 - 1) < 0.01       # f_c << pixel rate: f_c itself
    # 4 MHz nominal at 12.15 MHz pixels: the filter stays above -3 dB up to Nyquist
    a = 1.0 - math.exp(-2.0 * math.pi * 4e6 / fp)
    assert lowpass_minus3db_hz(4e6, 640) == fp / 2 and a / (2.0 - a) > 1 / math.sqrt(2)


def test_edge_ratio_is_one_at_any_sub_pixel_phase_and_grows_with_a_cable():
    vals = []
    for off in ((0.0, 0.0), (0.5, 0.0), (0.0, 0.5), (0.25, 0.4)):
        sc = Scene.stationary(radius_px=15.0, offset_px=off, plate_level=40, circle_level=210)
        vals.append(float(np.nanmean(_obs(_images([], 5, 1, sc), sc).pix["edge_ratio"])))
    assert max(abs(v - 1.0) for v in vals) < 0.002                      # measured: <= 0.0006
    lp = float(np.nanmean(_obs(_images([Lowpass(cutoff_hz=3e6)], 5, 1)).pix["edge_ratio"]))
    assert lp > 1.3


def test_lowpass_pixel_model_predicts_the_simulated_edge_ratio():
    rec = _obs(_images([GrayNoise(sigma_gray=0.7), Lowpass(cutoff_hz=2.5e6)], 16, 6))
    base = _obs(_images([GrayNoise(sigma_gray=0.7)], 16, 7))
    bl = make_baseline(rec, SCENE.camera, SCENE.target)
    sm = SignalModel(rec, bl, None)
    sel = Selection(((0, 16),), tuple(range(len(rec.ids))), "all")
    d = sm.pixel_delta([("lowpass", {"cutoff_hz": 2.5e6})], sel)
    pred = float(np.nanmean(base.pix["edge_ratio"])) + d["edge_ratio"]
    got = float(np.nanmean(rec.pix["edge_ratio"]))
    assert got > 1.3
    assert abs(pred / got - 1) < 0.02


@pytest.fixture(scope="module")
def wave_rec():
    n = 45
    fx = [GrayNoise(sigma_gray=0.7)]
    rec = _obs(_images(fx + [WAVE], n, 3))
    ref = _obs(_images(fx + [Gain()], n, 3))                 # same gray-noise draws, no wave
    w = estimate_wave(rec)
    bl = make_baseline(rec, SCENE.camera, SCENE.target)
    return rec, ref, w, bl


def test_coherent_pixel_model_predicts_the_simulated_pixel_statistics(wave_rec):
    rec, _, w, bl = wave_rec
    # the baseline (gray noise measured with the wave in it) and the model on top of it
    base = _obs(_images([bl.gray_noise], rec.n_frames, 8, bl.scene), bl.scene)
    sel = Selection(((0, rec.n_frames),), tuple(range(len(rec.ids))), "all")
    d = SignalModel(rec, bl, w).pixel_delta([("coherent_noise", {"amplitude_mv": 9.0, "frequency_hz": w.frequency_hz,
                                                                 "duty": w.duty})], sel)
    # measured at the true 9 mV: 0.012, 0.115 (8 rendered pairs sample the phases), 0.006 in log,
    # hcorr 0.008; at 6 mV: 0.031, 0.79, 0.024, 0.17
    for k, tol in (("noise_plate", 0.02), ("line_coherence", 0.2), ("noise_circle", 0.015)):
        got = math.log(np.nanmean(rec.pix[k]))
        pred = math.log(np.nanmean(base.pix[k])) + d[k]
        assert abs(got - pred) < tol, k
    assert abs(np.nanmean(rec.pix["hcorr"]) - np.nanmean(base.pix["hcorr"]) - d["hcorr"]) < 0.03
    assert np.nanmean(rec.pix["line_coherence"]) > 5 * np.nanmean(base.pix["line_coherence"])


def test_coherent_centroid_table_matches_simulated_displacements(wave_rec):
    rec, ref, w, bl = wave_rec
    D, dA, scale = SignalModel(rec, bl, w).centroid({"amplitude_mv": w.amplitude_mv, "frequency_hz": w.frequency_hz,
                                                    "duty": w.duty})
    true_d = rec.xy - ref.xy
    true_a = rec.area - ref.area
    for k in (0, 1):
        slope = float(np.sum(true_d[..., k] * D[..., k]) / np.sum(D[..., k] ** 2))
        assert abs(slope - 1) < 0.06, k                       # measured: 0.98-0.99
    assert np.corrcoef(true_d[..., 1].ravel(), D[..., 1].ravel())[0, 1] > 0.98
    assert abs(np.sum(true_a * dA) / np.sum(dA * dA) - 1) < 0.06
    # the wave inflates the measured gray noise; the model scales the replicas' scatter back
    assert 0.5 < scale < 0.95


def test_coherent_centroid_table_of_a_twenty_level_scene():
    """A scene of 20 gray levels (the matrix's low contrast, the extraction's min_contrast):
    the table's noise-free 16-bit renders read the levels 19.98 apart from their 16-value
    histogram bins and were refused ("the target was identified in too few frames"); they
    pass the recording's own gate now, and the table moves the centroids as the wave does."""
    scene = Scene.stationary(radius_px=15.0, offset_px=(0.27, -0.13), plate_level=100, circle_level=120)
    n = 24
    fx = [GrayNoise(sigma_gray=0.3)]
    wave = CoherentNoise(amplitude_mv=30.0, frequency_hz=31371.0, duty=0.12)
    rec = _obs(_images(fx + [wave], n, 3, scene), scene)
    ref = _obs(_images(fx + [Gain()], n, 3, scene), scene)
    w = estimate_wave(rec)
    assert w is not None
    bl = make_baseline(rec, scene.camera, scene.target)
    D, dA, _ = SignalModel(rec, bl, w).centroid({"amplitude_mv": 30.0, "frequency_hz": w.frequency_hz,
                                                "duty": w.duty})
    assert D.shape == rec.xy.shape and np.isfinite(D).all() and np.abs(D[..., 0]).max() > 0.01
    true_d = rec.xy - ref.xy
    assert np.corrcoef(true_d[..., 0].ravel(), D[..., 0].ravel())[0, 1] > 0.8
