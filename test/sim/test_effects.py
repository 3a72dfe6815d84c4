"""The effect catalogue: validation, the statistics each model claims, where each acts."""
import math

import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.extract import extract
from vps_centroid.sim import effects as E
from vps_centroid.sim.effects import EFFECTS, LineContext, VideoTiming, make_effect, parse_effect
from vps_centroid.sim.scene import Scene, stage_motion
from vps_centroid.sim.simulator import Simulator
from vps_centroid.target import Target

SMALL = Target(2, 2, 0.03, 0.0094)


def _scene(**kw):
    return Scene.stationary(radius_px=15.0, target=SMALL, width=160, height=120, **kw)


def test_catalogue_names_are_the_design_names():
    # the paper's ten (DESIGN.md), then the cameras of today (issue 13: these names exactly)
    assert list(EFFECTS)[:10] == ["gray_noise", "line_jitter", "sync_wobble", "slow_drift", "dropout", "vibration",
                                  "lowpass", "gain", "coherent_noise", "lens_distortion"]
    assert set(list(EFFECTS)[10:]) <= {"rolling_shutter", "illumination_flicker", "compression", "scale_drift",
                                       "defocus"}


@pytest.mark.parametrize("name, params, field", [
    ("line_jitter", {"sigma_px": -0.1}, "line_jitter.sigma_px"),
    ("line_jitter", {"line_correlation": 1.0}, "line_jitter.line_correlation"),
    ("sync_wobble", {"period_s": 0.0}, "sync_wobble.period_s"),
    ("slow_drift", {"period_s": -5.0}, "slow_drift.period_s"),
    ("dropout", {"duration_s": 0.0}, "dropout.duration_s"),
    ("vibration", {"sigma_y_px": float("nan")}, "vibration.sigma_y_px"),
    ("gray_noise", {"sigma_gray": -1.0}, "gray_noise.sigma_gray"),
    ("gain", {"amplitude_vpp": 0.0}, "gain.amplitude_vpp"),
    ("coherent_noise", {"duty": 1.5}, "coherent_noise.duty"),
    ("coherent_noise", {"waveform": "sine"}, "coherent_noise.waveform"),
    ("lowpass", {}, "lowpass needs exactly one"),
])
def test_bad_parameters_name_the_field_and_value(name, params, field):
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        make_effect(name, **params)


def test_parse_effect_and_unknown_names():
    assert parse_effect("sync_wobble:amplitude_x_px=0.03,amplitude_kind=peak_to_peak,phase_rad=none") == (
        "sync_wobble", {"amplitude_x_px": 0.03, "amplitude_kind": "peak_to_peak", "phase_rad": None})
    with pytest.raises(ParameterError, match="unknown effect 'jitter'"):
        parse_effect("jitter:sigma_px=1")
    with pytest.raises(ParameterError, match="no parameter sigma"):
        make_effect("line_jitter", sigma=0.1)
    with pytest.raises(ParameterError, match="param=value"):
        parse_effect("line_jitter:sigma_px")


def test_line_jitter_has_its_sigma_and_line_correlation():
    rng = np.random.default_rng(0)
    d = np.concatenate([E.LineJitter(sigma_px=0.1, line_correlation=0.6).line_shifts(rng, 2000) for _ in range(20)])
    assert abs(d.std() - 0.1) < 0.005
    r1 = np.corrcoef(d[:-1], d[1:])[0, 1]
    assert abs(r1 - 0.6) < 0.03


def test_vibration_is_an_ou_process_with_its_correlation_time():
    t = np.arange(20000) / 15.0
    d = E.Vibration(sigma_x_px=0.02, sigma_y_px=0.01, correlation_time_s=0.5).frame_shifts(t, np.random.default_rng(1))
    assert abs(d[:, 0].std() - 0.02) < 0.002 and abs(d[:, 1].std() - 0.01) < 0.001
    r1 = np.corrcoef(d[:-1, 0], d[1:, 0])[0, 1]
    assert abs(r1 - math.exp(-1 / 15.0 / 0.5)) < 0.02


def test_band_limited_vibration_has_its_std_and_no_power_outside_the_band():
    from scipy import signal
    t = np.arange(20000) / 15.0
    v = E.Vibration(sigma_x_px=0.1, sigma_y_px=0.06, band_low_hz=0.5, band_high_hz=3.0)
    d = v.frame_shifts(t, np.random.default_rng(1))
    # a 2.5 Hz band at 15 frames/s: ~ 20000 x 2 x 2.5 / 15 = 6,700 independent samples, the
    # std's relative standard error 1 / sqrt(2 x 6,700) = 0.9 %; 4 se
    assert abs(d[:, 0].std() / 0.1 - 1) < 0.035 and abs(d[:, 1].std() / 0.06 - 1) < 0.035, d.std(0)
    # the first frames are as stationary as the rest (the warm-up): no start transient
    assert abs(np.abs(d[:200]).mean(0) / np.abs(d).mean(0) - 1).max() < 0.3
    f, p = signal.welch(d[:, 0], fs=15.0, nperseg=1024)
    out = (p[(f > 6.0) | (f < 0.2)].sum()) / p.sum()
    # a 4th-order Butterworth band-pass: power gain 1 / (1 + (f / f_edge)^8) an octave out,
    # below 0.4 % (1e-5 measured); the OU vibration of the same std (tau 0.1 s): 6.8 % above 6 Hz
    assert out < 0.01, out
    ou = E.Vibration(sigma_x_px=0.1, sigma_y_px=0.06, correlation_time_s=0.1).frame_shifts(t, np.random.default_rng(1))
    f, p = signal.welch(ou[:, 0], fs=15.0, nperseg=1024)
    assert p[f > 6.0].sum() / p.sum() > 0.05
    lp = E.Vibration(sigma_x_px=0.1, sigma_y_px=0.1, band_high_hz=1.0).frame_shifts(t, np.random.default_rng(2))
    assert abs(lp[:, 0].std() / 0.1 - 1) < 0.06                   # a low-pass (band_low_hz = 0)
    # off, the option leaves the configuration a recording carries as it was (bags/ unchanged)
    assert set(E.Vibration(0.01, 0.02, 0.3).to_dict()) == {"name", "sigma_x_px", "sigma_y_px", "correlation_time_s"}
    assert v.to_dict()["band_high_hz"] == 3.0 and make_effect(**v.to_dict()) == v
    with pytest.raises(ParameterError, match="band_low_hz must be < band_high_hz"):
        E.Vibration(band_low_hz=3.0, band_high_hz=1.0)
    with pytest.raises(ParameterError, match="needs band_high_hz"):
        E.Vibration(band_low_hz=3.0)
    with pytest.raises(ParameterError, match="correlation_time_s must be 0"):
        E.Vibration(correlation_time_s=0.3, band_high_hz=2.0)
    with pytest.raises(ParameterError, match="below half the frame rate"):
        E.Vibration(band_high_hz=8.0).frame_shifts(t, np.random.default_rng(1))


def test_periodic_drifts_and_the_dropout_window():
    t = np.arange(3000) / 15.0
    rng = np.random.default_rng(2)
    w = E.SyncWobble(amplitude_x_px=0.03, amplitude_y_px=0.01, period_s=5.0, amplitude_kind="peak_to_peak")
    d = w.frame_shifts(t, rng)
    assert abs(np.ptp(d[:, 0]) - 0.03) < 1e-4 and abs(d[:, 0].std() - 0.015 / math.sqrt(2)) < 1e-4
    spec = np.abs(np.fft.rfft(d[:, 0]))
    assert abs(1.0 / np.fft.rfftfreq(len(t))[spec.argmax()] - 75.0) < 1.0        # 5 s at 15 fps
    s = E.SlowDrift(amplitude_px=0.08, period_s=100.0).frame_shifts(t, rng)
    assert np.all(s[:, 1] == 0) and abs(s[:, 0].max() - 0.08) < 1e-3
    drop = E.Dropout(offset_y_px=-1.0, duration_s=30.0)
    dd = drop.frame_shifts(t, np.random.default_rng(5))
    assert np.all(dd[:, 0] == 0)
    assert set(np.unique(dd[:, 1])) == {-1.0, 0.0} and (dd[:, 1] == -1).sum() == 450   # 30 s at 15 fps


def test_common_random_numbers_across_parameter_values():
    sc = _scene()
    a = Simulator(sc, [E.GrayNoise(1.0), E.LineJitter(sigma_px=0.05)], seed=7)
    b = Simulator(sc, [E.LineJitter(sigma_px=0.10), E.Vibration(0.01, 0.01)], seed=7)
    la = [e for e, _ in a._by_stage("motion")][0].line_shifts(a._by_stage("motion")[0][1], 480)
    lb = [e for e, _ in b._by_stage("motion")][0].line_shifts(b._by_stage("motion")[0][1], 480)
    # the same unit normals scaled: 2 x is exact in binary, so only sigma's product rounds (< eps * 6 sigma)
    np.testing.assert_allclose(lb, 2.0 * la, atol=1e-15)


def test_same_seed_same_bytes_different_seed_differs():
    sc = _scene()
    fx = [E.GrayNoise(1.0), E.LineJitter(0.05), E.Vibration(0.02, 0.02, 0.3)]
    one = [f.image for f in Simulator(sc, fx, seed=11).run(4)]
    two = [f.image for f in Simulator(sc, fx, seed=11).run(4)]
    other = [f.image for f in Simulator(sc, fx, seed=12).run(4)]
    assert all(np.array_equal(a, b) for a, b in zip(one, two))
    assert not any(np.array_equal(a, b) for a, b in zip(one, other))
    sim = Simulator(sc, fx, seed=11)
    assert all(np.array_equal(a, f.image) for a, f in zip(one, sim.run(4)))   # a run repeats


@pytest.mark.parametrize("level", [55.0, 135.0, 200.0, 245.0])
def test_gray_noise_per_pixel_std_follows_fig3_model(level):
    g = E.GrayNoise(sigma_gray=1.0, slope_per_gray=-0.003, reference_gray=128.0)
    sc = _scene(plate_level=level, circle_level=10.0 if level > 100 else 250.0)
    imgs = np.stack([f.image for f in Simulator(sc, [g], seed=3).run(60)]).astype(np.float64)
    patch = imgs[:, :15, :15]                                   # a plate corner, far from circles
    expect = math.sqrt(float(g.sigma_at(level)) ** 2 + 1.0 / 12.0)  # plus rounding to whole levels
    assert abs(patch.std(axis=0, ddof=1).mean() - expect) < 0.06 * expect


def test_coherent_square_wave_adds_pulses_along_the_line():
    timing = VideoTiming()
    ctx = LineContext(timing, 0.25, timing.pixel_times(480, 640))
    cn = E.CoherentNoise(amplitude_mv=150.0, waveform="square", frequency_hz=25e3, duty=0.1)
    v = cn.apply_signal(np.full((480, 640), 0.3), ctx, np.random.default_rng(0))
    added = np.unique(np.round(v - 0.3, 9))
    np.testing.assert_allclose(added, [0.0, 0.15])
    assert abs((v > 0.35).mean() - 0.1) < 0.02
    # a pulse is 4 us long: ~ 4e-6 * 640 / 52.66e-6 = 49 px along a line
    row = (v[0] > 0.35).astype(int)
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, row, 0])))[::2]
    assert runs.size and abs(runs.max() - 4e-6 * timing.pixel_rate_hz(640)) <= 1.5
    sw = E.CoherentNoise(amplitude_mv=100.0, waveform="sawtooth_sweep")
    vs = sw.apply_signal(np.zeros((480, 640)), ctx, np.random.default_rng(0))
    assert vs.min() >= 0.0 and vs.max() <= 0.1 and (vs > 0).mean() < 0.2


def test_coherent_noise_on_the_sync_edge_shifts_the_lines_it_hits():
    timing = VideoTiming()
    ctx = LineContext(timing, 0.0, timing.pixel_times(480, 640))
    cn = E.CoherentNoise(amplitude_mv=150.0, waveform="square")
    slew = 0.8 * 0.286 / 140e-9                                         # V/s at the slicing level
    full = 0.150 / slew * timing.pixel_rate_hz(640)                     # 1.116 px
    assert cn.max_sync_shift_px(timing, 640) == pytest.approx(full) and full == pytest.approx(1.116, abs=1e-3)
    rng = np.random.default_rng(4)
    d = np.stack([cn.line_shifts(ctx, rng) for ctx.frame_start_s in np.arange(30) / 29.97])
    assert d.max() == 0.0 and d.min() == pytest.approx(-full)          # late line start: content left
    assert abs((d < 0).mean() - 0.1) < 0.01                             # the 10 % duty hits 10 % of lines
    # which lines: the wave's phase at each line's sync edge (9.4 us before its first pixel)
    ph = np.mod((ctx.pixel_times_s[:, 0] - 9.4e-6 + 29 / 29.97) * 25e3 + ctx.phase(cn, rng), 1.0)
    inside = (ph > 0.01) & (ph < 0.09)                                  # away from the pulse's edges
    np.testing.assert_allclose(d[-1][inside], -full)
    assert np.all(d[-1][(ph > 0.11) & (ph < 0.99)] == 0.0)
    # the hit pattern moves from frame to frame (0.17 cycle per frame)
    assert not np.array_equal(d[0] < 0, d[1] < 0)
    off = E.CoherentNoise(amplitude_mv=150.0, sync_coupling=False)
    assert np.all(off.line_shifts(ctx, rng) == 0.0) and off.max_sync_shift_px(timing, 640) == 0.0
    with pytest.raises(ParameterError, match="coherent_noise.sync_rise_s"):
        E.CoherentNoise(sync_rise_s=0.0)


def test_simulator_moves_whole_rows_by_the_sync_shift():
    sc = Scene.stationary(radius_px=30.0, target=SMALL, width=320, height=240)
    on = E.CoherentNoise(amplitude_mv=150.0)
    off = E.CoherentNoise(amplitude_mv=150.0, sync_coupling=False)
    sim = Simulator(sc, [on], seed=5)
    a = next(sim.run(1)).image.astype(np.float64)
    b = next(Simulator(sc, [off], seed=5).run(1)).image.astype(np.float64)
    timing = VideoTiming()
    ctx = LineContext(timing, 0.0, timing.pixel_times(240, 320))
    from vps_centroid.sim.simulator import effect_rng
    d = on.line_shifts(ctx, effect_rng(5, on))                          # the simulator's own phase
    assert np.all(a[d == 0.0] == b[d == 0.0])                           # rows not hit: unchanged
    plate = float(np.median(b))
    x = np.arange(320.0)
    checked = 0
    pulse = E.volts_to_gray(on.wave_volts(ctx.pixel_times_s, ctx.phase(on, effect_rng(5, on))))
    for i in np.flatnonzero(d < -0.3):
        wa, wb = np.abs(a[i] - pulse[i] - plate), np.abs(b[i] - pulse[i] - plate)
        if wb.sum() < 40 * 150:                                         # rows with long chords only
            continue
        shift = (wa @ x) / wa.sum() - (wb @ x) / wb.sum()
        assert shift == pytest.approx(d[i], abs=0.03)
        checked += 1
    assert checked >= 3


def test_gain_scales_levels_and_lowpass_delays_edges_along_x_only():
    sc = _scene()
    base = next(Simulator(sc, [], seed=0).run(1))
    half = next(Simulator(sc, [E.Gain(amplitude_vpp=0.75)], seed=0).run(1))
    assert half.image.max() == 110 and half.image.min() == 15          # 220 and 30 halved
    lp = E.Lowpass(cutoff_hz=0.5e6)
    low = next(Simulator(sc, [lp], seed=0).run(1))
    fp = VideoTiming().pixel_rate_hz(160)
    alpha = 1 - math.exp(-2 * math.pi * 0.5e6 / fp)
    delay = (1 - alpha) / alpha                                         # DC group delay (px)
    fa = extract(base.image, estimator="weighted")
    fb = extract(low.image, estimator="weighted")
    j = np.linalg.norm(fb.xy[:, None] - fa.xy[None], axis=2).argmin(axis=1)
    d = fb.xy - fa.xy[j]
    assert 0.3 < delay < 1.0
    assert np.all(np.abs(d[:, 0] - delay) < 0.05 * delay + 0.01) and np.all(np.abs(d[:, 1]) < 0.005)
    assert low.image[0, 0] == base.image[0, 0]                          # the flat plate is untouched


def test_lens_distortion_moves_truth_not_the_model():
    sc = _scene()
    ld = E.LensDistortion(k1=-0.2)
    sim = Simulator(sc, [ld], seed=0)
    f = next(sim.run(1))
    assert sim.true_camera.dist[0] == -0.2 and sc.camera.dist[0] == 0.0
    pts = f.pose.apply(sc.target.points())
    # the same projection twice (cv2.projectPoints vs numpy): eps * |x| ~ 1e-13 px, 1e-9 leaves room for
    # SIMD kernels that round differently
    np.testing.assert_allclose(f.centres_px, sim.true_camera.project(pts), atol=1e-9)
    feats = extract(f.image, estimator="weighted")
    d = np.linalg.norm(feats.xy[:, None] - f.area_centroids_px[None], axis=2).min(axis=1)
    assert d.max() < 0.01


def test_translation_stage_moves_truth_and_image_by_the_step():
    sc0 = _scene()
    poses = tuple(stage_motion(sc0.poses[0], step_m=0.0005, steps=3, frames_per_step=2))
    sc = Scene(sc0.camera, sc0.target, poses)
    frames = Simulator(sc, [], seed=0).render(6)
    step_px = sc.camera.fx * 0.0005 / 0.5                                  # 0.5 mm at 0.5 m
    x = np.array([f.centres_px[:, 0] for f in frames])
    np.testing.assert_allclose(x[2] - x[0], step_px, rtol=1e-9)   # difference of ~300 px values: eps*300/1.3 ~ 5e-14
    np.testing.assert_allclose(x[1], x[0])
    a = extract(frames[0].image, estimator="weighted").xy
    b = extract(frames[4].image, estimator="weighted").xy
    np.testing.assert_allclose(np.sort(b[:, 0]) - np.sort(a[:, 0]), 2 * step_px, atol=0.01)
