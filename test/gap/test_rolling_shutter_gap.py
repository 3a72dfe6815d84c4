"""The gap diagnosis names a rolling shutter over mount vibration in a recording of the second
generator (its own per-row sampling of the motion, not vps_centroid.sim), at magnitudes it is
not told; and its direct estimate against the arithmetic on synthetic positions."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, diagnose_recording, generate, heldout_fall  # noqa: E402

from vps_centroid.sim.effects.rolling_shutter import motion_rate, shutter_regression  # noqa: E402


def _positions(lt, F=200, fps=15.0, noise=0.003, seed=2):
    """Positions of 36 features on a 6 x 6 grid under a band-limited motion (0.5-3 Hz, 0.1 px)
    delayed by ``lt`` s per row (the motion evaluated at each feature's row time exactly)."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(6) * 40.0 + 60, np.arange(6) * 20.0 + 70)
    ref = np.stack([gx.ravel(), gy.ravel()], 1)
    os_ = 64
    b, a = signal.butter(4, [0.5 / (fps * os_ / 2), 3.0 / (fps * os_ / 2)], btype="band")
    tf = np.arange((F + 2) * os_) / (fps * os_)
    v = np.stack([signal.filtfilt(b, a, rng.standard_normal(tf.size + 4000))[2000:-2000] for _ in range(2)], 1)
    v *= 0.1 / v.std(0)
    t = np.arange(F)[:, None] / fps + ref[None, :, 1] * lt                      # (F, N) row times
    mot = np.stack([np.interp(t, tf, v[:, k]) for k in (0, 1)], -1)             # (F, N, 2)
    return ref[None] + mot + noise * rng.standard_normal((F, 36, 2)), ref


def test_motion_rate_is_the_derivative_below_the_taper():
    t = np.arange(300) / 15.0
    for f in (0.5, 2.0, 4.0):                     # up to 0.53 Nyquist: below the taper's start
        v = np.stack([np.sin(2 * math.pi * f * t + 0.3), np.cos(2 * math.pi * f * t)], 1)
        want = 2 * math.pi * f * np.stack([np.cos(2 * math.pi * f * t + 0.3), -np.sin(2 * math.pi * f * t)], 1)
        got = motion_rate(v, 15.0)
        # the even extension's kink at the ends spreads a few frames in; inside, the spectral
        # leakage of a non-integer number of cycles leaves < 1 %
        np.testing.assert_allclose(got[15:-15], want[15:-15], atol=0.01 * 2 * math.pi * f)


def test_shutter_regression_reads_the_line_time_and_is_null_without_one():
    xy, ref = _positions(60e-6)
    r = shutter_regression(xy, ref, range(36), 15.0)
    # rows span 100 px: a 6 ms lag of a 0.1 px motion at 0.5-3 Hz moves features by ~3e-3 px
    # against 3e-3 px noise; over 200 frames x 36 features x 2 axes the estimate's error is
    # the null std (~4 us): within 20 %, and far out of the null
    assert abs(r["line_time_s"] / 60e-6 - 1) < 0.2, r["line_time_s"]
    assert r["z"] > 5
    r0 = shutter_regression(_positions(0.0)[0], ref, range(36), 15.0)
    assert abs(r0["z"]) < 4, r0["z"]


TRUTH = {"vibration": {"sigma_x_px": 0.1, "sigma_y_px": 0.06, "band_hz": (0.5, 3.0)},
         "rolling_shutter": {"line_time_s": 1e-4}}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A rolling shutter (100 us per row) over a band-pass mount vibration (0.5-3 Hz), one
    recording for both diagnoses; 140 frames (against the mount's vibration: line time +1.7 %,
    fall 94 %, `explained by rolling_shutter`; against the ideal baseline: +1.7 %, 97.5 %)."""
    rec = tmp_path_factory.mktemp("rs") / "rs.mcap"
    generate(Spec(effects=TRUTH, frames=140, seed=41, width=320, height=240, radius_px=8.0), rec)
    return rec


def measured_mount_vibration(rec):
    """The vibration an engineer would put into the baseline from the recording's own motion
    (not the generator's truth): each axis's std of the whole-frame motion, and its band where
    the summed Welch spectrum (64-frame segments) stands above a tenth of its peak."""
    from vps_analysis.bag import open_bag
    from vps_analysis.gap.measure import measure
    from vps_centroid.sim import make_effect
    from vps_centroid.sim.effects.rolling_shutter import common_motion
    from vps_centroid.target import load_target
    bag = open_bag(rec)
    fr = [(f.stamp_ns, f.image) for f in bag.images()]
    obs = measure((((t - fr[0][0]) * 1e-9, im) for t, im in fr), load_target())
    v = common_motion(obs.xy)
    f, p = signal.welch(v, fs=obs.fps, nperseg=64, axis=0)
    band = f[p.sum(1) >= 0.1 * p.sum(1).max()]
    sx, sy = v.std(0)
    return make_effect("vibration", sigma_x_px=float(sx), sigma_y_px=float(sy), band_low_hz=float(band.min()),
                       band_high_hz=float(band.max()))


def test_rolling_shutter_against_a_baseline_with_the_mounts_vibration_named_first(recording):
    """An engineer who knows the mount vibrates simulates it (``gap --baseline sim.yaml`` with
    a band-limited ``vibration``): what the simulator then lacks is the shutter alone."""
    vib = measured_mount_vibration(recording)
    # measured: std 0.100 / 0.059 px, band 0.47-3.05 Hz (the truth 0.1 / 0.06, 0.5-3 Hz)
    assert abs(vib.sigma_x_px / 0.1 - 1) < 0.2 and 0.2 < vib.band_low_hz < 1.0 < 2.5 < vib.band_high_hz < 4.0, vib
    d = diagnose_recording(recording, effects=(vib,))
    assert d.diagnosis[0] == "rolling_shutter", d.verdict_text
    fit = next(e for e in d.effects if e.name == "rolling_shutter").params
    assert abs(fit["line_time_s"] / 1e-4 - 1) < 0.2, fit
    assert heldout_fall(d) >= 0.8, d.heldout


def test_rolling_shutter_over_vibration_from_the_second_generator_both_named(recording):
    # against the ideal baseline (no motion): the vibration is an unmodelled effect too, and
    # the larger share of the gap, so it is named first (the ordering rule: rolling_shutter.py)
    d = diagnose_recording(recording)
    assert set(d.diagnosis) == {"vibration", "rolling_shutter"}, d.verdict_text
    # "partly explained": the generator's 4th-order band-pass vibration has no power above
    # 3 Hz, the catalogue's (white + Ornstein-Uhlenbeck) vibration does; that residual is the
    # vibration model's, not the shutter's
    assert d.verdict in ("explained", "partly explained"), d.verdict_text
    fit = next(e for e in d.effects if e.name == "rolling_shutter").params
    assert abs(fit["line_time_s"] / 1e-4 - 1) < 0.2, fit
    assert heldout_fall(d) >= 0.8, d.heldout
