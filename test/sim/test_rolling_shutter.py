"""``rolling_shutter`` against its definition: row j is exposed j * line_time_s after row 0,
so the image's motion is sampled per row at its own time. Features on different rows then
move with a phase lag 2 pi f dr line_time_s; line_time_s = 0 is no rolling shutter, byte for
byte, on every formation path."""
import math

import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.extract import extract
from vps_centroid.sim import Scene, Simulator, make_effect

#: the weighted estimator's bound on a noise-free 8-bit frame (test_formation.py asserts
#: 0.01 px against the area centroid); measured here: about 0.002 px
ESTIMATOR_PX = 0.01


def _scene(**kw):
    return Scene.stationary(radius_px=8.0, width=320, height=240, offset_px=(0.2, 0.35), **kw)


def _measure(frames):
    """(F, N, 2) weighted centroids, in the truth's feature order."""
    out = []
    for fr in frames:
        xy = extract(fr.image, estimator="weighted").xy
        d = np.linalg.norm(xy[:, None, :] - fr.centres_px[None], axis=2)
        assert len(xy) == fr.centres_px.shape[0] and d.min(axis=0).max() < 2.5
        out.append(xy[d.argmin(axis=0)])
    return np.array(out)


@pytest.mark.parametrize("kw", [{}, {"blur_sigma_px": 0.7}, {"method": "supersample"}],
                         ids=["exact", "blurred", "supersampled"])
def test_line_time_zero_is_byte_identical_to_no_rolling_shutter(kw):
    fx = [make_effect("gray_noise"), make_effect("sync_wobble", amplitude_x_px=0.3, amplitude_y_px=0.2, period_s=0.7),
          make_effect("vibration", sigma_x_px=0.05, sigma_y_px=0.04, correlation_time_s=0.3),
          make_effect("line_jitter", sigma_px=0.03), make_effect("dropout", offset_y_px=-0.4, duration_s=0.1)]
    a = Simulator(_scene(**kw), fx, seed=7).render(4)
    b = Simulator(_scene(**kw), fx + [make_effect("rolling_shutter", line_time_s=0.0)], seed=7).render(4)
    for x, y in zip(a, b):
        assert np.array_equal(x.image, y.image) and np.array_equal(x.shift_px, y.shift_px)
    # and a non-zero line time does change them
    c = Simulator(_scene(**kw), fx + [make_effect("rolling_shutter", line_time_s=1e-4)], seed=7).render(2)
    assert not np.array_equal(a[1].image, c[1].image)


def test_sinusoidal_motion_lags_in_phase_by_row():
    f_hz, lt, ax, ay, n = 1.0, 4e-4, 1.5, 1.0, 60
    w = 2 * math.pi * f_hz
    wob = make_effect("sync_wobble", amplitude_x_px=ax, amplitude_y_px=ay, period_s=1.0 / f_hz, phase_rad=0.3)
    sc = _scene()
    frames = Simulator(sc, [wob, make_effect("rolling_shutter", line_time_s=lt)], seed=2).render(n)
    xy = _measure(frames)                                            # (F, N, 2)
    t = np.array([fr.stamp_s for fr in frames])
    rows = frames[0].centres_px[:, 1]                               # each feature's centre row
    X = np.stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)], axis=1)
    for axis, amp in ((0, ax), (1, ay)):
        coef, *_ = np.linalg.lstsq(X, xy[:, :, axis], rcond=None)   # per feature: a sin + b cos + c
        phase = np.unwrap(np.arctan2(coef[1], coef[0]))
        slope, icpt = np.polyfit(rows, phase, 1)                    # rad per row
        # a feature on row y samples the motion at t + y lt: its phase leads by w y lt
        want = w * lt
        # the estimator's error moves a feature's phase by at most ESTIMATOR_PX / amp rad; over
        # the features' row span that bounds the slope's error (twice: both ends)
        tol = 2 * (ESTIMATOR_PX / amp) / np.ptp(rows)
        assert abs(slope - want) < tol, (axis, slope, want, tol)
        assert icpt == pytest.approx(0.3, abs=ESTIMATOR_PX / amp)   # row 0 at the frame time
        # the top and bottom feature rows: their lag is 2 pi f dr line_time_s
        top, bot = rows < rows.min() + 1, rows > rows.max() - 1
        dr = rows[bot].mean() - rows[top].mean()
        lag = phase[bot].mean() - phase[top].mean()
        assert lag == pytest.approx(2 * math.pi * f_hz * dr * lt, abs=2 * ESTIMATOR_PX / amp)
        assert lag > 10 * (2 * ESTIMATOR_PX / amp)                  # the lag is far above the bound


def test_random_vibration_is_interpolated_between_frames_at_each_row_time():
    lt, n = 2e-4, 6
    vib = make_effect("vibration", sigma_x_px=0.6, sigma_y_px=0.4, correlation_time_s=1.0)
    sc = _scene()
    still = _measure(Simulator(sc, [], seed=5).render(1))[0]
    sim = Simulator(sc, [vib, make_effect("rolling_shutter", line_time_s=lt)], seed=5)
    frames = sim.render(n)
    v = sim.frame_shifts(n)                                          # the frame-time samples
    moved = _measure(frames) - still
    u = frames[0].centres_px[:, 1] * lt * sc.fps                     # fraction of a frame period
    assert u.max() < 1.0
    for k in range(n - 1):
        want = (1 - u)[:, None] * v[k] + u[:, None] * v[k + 1]
        assert np.abs(moved[k] - want).max() < 2 * ESTIMATOR_PX, k
    # rows of the last frame hold its value
    assert np.abs(moved[-1] - v[-1]).max() < 2 * ESTIMATOR_PX


def test_bad_line_times_are_refused():
    with pytest.raises(ParameterError, match="rolling_shutter.line_time_s must be >= 0"):
        make_effect("rolling_shutter", line_time_s=-1e-6)
    with pytest.raises(ParameterError, match="rolling_shutter.line_time_s must be <= 0.001"):
        make_effect("rolling_shutter", line_time_s=0.01)
    with pytest.raises(ParameterError, match="rolling_shutter.line_time_s must be a finite number"):
        make_effect("rolling_shutter", line_time_s="fast")
    with pytest.raises(ParameterError, match="at most one rolling_shutter"):
        Simulator(_scene(), [make_effect("rolling_shutter"), make_effect("rolling_shutter", line_time_s=1e-5)])
