"""``scale_drift`` against its definition: f(t) = f0 (1 + a (1 - exp(-t / tau))), features
moving radially about the principal point by rho (f(t) / f0 - 1) in the formed image, the
published camera (the scene's, what simulate and synthetic_camera write as CameraInfo)
unchanged."""
import dataclasses
import math

import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.extract import extract
from vps_centroid.sim import Scene, Simulator, make_effect

#: the noise-free weighted centroid of an 8-bit frame is within 0.01 px of the circle's
#: area centroid (test_formation.py::test_tilted_and_distorted_centroids_match_projected_truth
#: asserts that bound); a displacement is a difference of two frames' measurements, so its
#: error is at most twice that. (Quantization alone, +-0.5 gray on the ~2 pi r edge pixels of
#: a 190-gray contrast at r = 8 px, gives 0.29 / 190 * sqrt(pi r^3) / (pi r^2) = 3e-4 px per
#: axis; measured: at most 0.0023 px over 7 frames x 36 features.) A wrong time constant by
#: 2x misses by 0.04 px; a scale about the image centre instead of the principal point by 0.04 px
#: in the last frame.
ESTIMATOR_PX = 0.01
TOL_PX = 2 * ESTIMATOR_PX


def _measure(img, truth):
    f = extract(img, estimator="weighted")
    d = np.linalg.norm(f.xy[:, None, :] - truth[None], axis=2)
    assert len(f) == truth.shape[0] and d.min(axis=0).max() < 0.1
    return f.xy[d.argmin(axis=0)]                       # in the truth's feature order


def test_features_move_radially_by_rho_times_the_focal_growth():
    a_ppm, tau = 4000.0, 0.2
    st = Scene.stationary(radius_px=8.0, width=320, height=240, offset_px=(0.3, -0.2))
    # the principal point off the image centre (by 9, -6 px): the motion is about it
    cam = dataclasses.replace(st.camera, cx=st.camera.cx + 9.0, cy=st.camera.cy - 6.0)
    sc = Scene(cam, st.target, st.poses)
    sd = make_effect("scale_drift", amplitude_ppm=a_ppm, time_constant_s=tau)
    sim = Simulator(sc, [sd], seed=1)
    frames = sim.render(8)
    pp = np.array([cam.cx, cam.cy])
    c0 = frames[0].centres_px
    m0 = _measure(frames[0].image, c0)
    rho = np.linalg.norm(c0 - pp, axis=1)
    assert rho.max() > 60.0                             # moves of 0.24 px at the edge (12 x TOL_PX)
    worst = 0.0
    for fr in frames[1:]:
        k = 1.0 + a_ppm * 1e-6 * (1.0 - math.exp(-fr.stamp_s / tau))
        # the frame's truth is where the grown focal length puts the centres
        np.testing.assert_allclose(fr.centres_px, pp + k * (c0 - pp), rtol=0, atol=1e-9)
        moved = _measure(fr.image, fr.centres_px) - m0
        want = (c0 - pp) * (k - 1.0)                    # radial, |want| = rho (f/f0 - 1)
        err = np.linalg.norm(moved - want, axis=1)
        worst = max(worst, float(err.max()))
        assert err.max() < TOL_PX, (fr.index, err.max())
    assert worst > 0.0
    # the published camera model is the scene's, unchanged; the static true camera too
    assert (sim.scene.camera.fx, sim.scene.camera.fy) == (cam.fx, cam.fy)
    assert (sim.true_camera.fx, sim.true_camera.cx) == (cam.fx, cam.cx)
    # and it does change the image (the last frame is 0.24 px further out at the edge)
    assert not np.array_equal(frames[0].image, frames[-1].image)


def test_scale_drift_zero_is_no_drift_and_bad_values_are_refused():
    sc = Scene.stationary(radius_px=8.0, width=160, height=120)
    a = [f.image for f in Simulator(sc, [make_effect("gray_noise")], seed=4).run(3)]
    b = [f.image for f in Simulator(sc, [make_effect("gray_noise"),
                                         make_effect("scale_drift", amplitude_ppm=0.0)], seed=4).run(3)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    sd = make_effect("scale_drift", amplitude_ppm=200.0, time_constant_s=100.0)
    assert sd.scale_at(0.0) == 1.0
    assert sd.scale_at(1e9) == pytest.approx(1.0002, abs=1e-15)
    assert sd.scale_at(100.0) == pytest.approx(1.0 + 200e-6 * (1 - math.exp(-1.0)), abs=1e-15)
    with pytest.raises(ParameterError, match="scale_drift.time_constant_s must be > 0"):
        make_effect("scale_drift", time_constant_s=0.0)
    with pytest.raises(ParameterError, match="scale_drift.amplitude_ppm must be <= 10000"):
        make_effect("scale_drift", amplitude_ppm=2e4)
    with pytest.raises(ParameterError, match="scale_drift.amplitude_ppm must be a finite number"):
        make_effect("scale_drift", amplitude_ppm=float("nan"))
