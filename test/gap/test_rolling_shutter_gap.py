"""The gap diagnosis names a rolling shutter over mount vibration in a recording of the second
generator (its own per-row sampling of the motion, not vps_centroid.sim), at magnitudes it is
not told; and its direct estimate against the arithmetic on synthetic positions."""
import math
import sys
from pathlib import Path

import numpy as np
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


def test_rolling_shutter_over_vibration_from_the_second_generator_both_named(tmp_path):
    truth = {"vibration": {"sigma_x_px": 0.1, "sigma_y_px": 0.06, "band_hz": (0.5, 3.0)},
             "rolling_shutter": {"line_time_s": 1e-4}}
    rec = tmp_path / "rs.mcap"
    generate(Spec(effects=truth, frames=200, seed=41, width=320, height=240, radius_px=8.0), rec)
    d = diagnose_recording(rec)
    assert set(d.diagnosis) == {"vibration", "rolling_shutter"}, d.verdict_text
    # "partly explained": the generator's 4th-order band-pass vibration has no power above
    # 3 Hz, the catalogue's (white + Ornstein-Uhlenbeck) vibration does; that residual is the
    # vibration model's, not the shutter's
    assert d.verdict in ("explained", "partly explained"), d.verdict_text
    fit = next(e for e in d.effects if e.name == "rolling_shutter").params
    assert abs(fit["line_time_s"] / 1e-4 - 1) < 0.2, fit
    assert heldout_fall(d) >= 0.8, d.heldout
