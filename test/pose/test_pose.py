"""Planar pose: exact on synthesised centroids, accurate on rendered targets once tilt and
distortion are compensated, a per-frame covariance that matches the scatter, and clear
reasons instead of poses on bad input."""
import dataclasses

import cv2
import numpy as np
import pytest

from vps_centroid.camera import CameraModel
from vps_centroid.errors import PoseError
from vps_centroid.extract import extract
from vps_centroid.geometry import Pose
from vps_centroid.identify import identify
from vps_centroid.pose import PoseOptions, camera_from_info, estimate_pose, pose_jacobian
from vps_centroid.target import load_target
from vps_centroid.tilt import distort_ideal_px, distortion_bias_px, tilt_bias_px

T = load_target()
IDS = np.arange(T.count)
DIST = (-0.27, 0.1, 0.001, -0.001, 0.0)


def ideal_projection(cam, pose, pts):
    xc = pose.apply(pts)
    return np.stack([cam.fx * xc[:, 0] / xc[:, 2] + cam.cx, cam.fy * xc[:, 1] / xc[:, 2] + cam.cy], axis=1)


def synthetic_centroids(cam, pose):
    """Raw-image area centroids of the circles, from the model (exact for a weighted centroid)."""
    p = T.points()
    c = ideal_projection(cam, pose, p) + tilt_bias_px(cam, pose, p, T.radius_m)
    return distort_ideal_px(cam, c) + distortion_bias_px(cam, pose, p, T.radius_m)


def rot_deviation(est_pose, true_pose):
    return cv2.Rodrigues(est_pose.rotation @ true_pose.rotation.T)[0].ravel()


# Tolerances of the exact-centroid tests, from the arithmetic rather than one machine
# (issue 11: an AMD EPYC gave 2.3e-9 m against a former 1e-9 m at 60 deg with distortion):
# - Stopping rule. The tilt/distortion correction loop stops when one round moves the pose
#   by < PoseOptions.tolerance_m (default 1e-7 m); it contracts with a rate rho (~0.02 here:
#   2.3e-9 m left after a last step < 1e-7 m), so the error left is <= rho/(1-rho) tol <= tol
#   for any rho <= 1/2. With the defaults the position is only guaranteed to 1e-7 m.
# - Rounding floor, reached by running the loop to EXACT's 1e-11 m: the distortion bias is a
#   Green's-theorem centroid of polygons at |x| ~ 1.1e3 px around blobs of r ~ 10-20 px:
#   eps |x|^2 / r * sqrt(128 vertices) ~ 2.2e-16 * 1.2e6 / 10 * 11 ~ 3e-10 px per centroid
#   (the fixed point's reprojection rms is ~1e-10 px); times the pose's sensitivity
#   (<= 1e-3 m per px of centroid error: the covariance at sigma = 1 px) and sqrt(2N) = 8.5:
#   ~3e-12 m. POS_FLOOR_M adds a 30x margin for kernels that round differently.
# - Angles: Pose.angle_to is arccos((tr R - 1) / 2), whose resolution near 0 is
#   sqrt(2 eps) = 2.1e-8 rad, so no angle test or tolerance_rad can be below that: 1e-7.
EXACT = PoseOptions(tolerance_m=1e-11, tolerance_rad=1e-7, max_iterations=30)
POS_FLOOR_M = 1e-10
ANGLE_FLOOR_RAD = 1e-7
RMS_FLOOR_PX = 1e-8         # 100x the fixed point's ~1e-10 px (see above)
PX_FLOOR = 1e-8             # corrected centres: the bias's rounding (~3e-10 px) with a 30x margin


@pytest.mark.parametrize("tilt_deg", [0, 45, 60])
@pytest.mark.parametrize("dist", [(0.0,) * 5, DIST])
def test_exact_pose_from_exact_centroids(tilt_deg, dist):
    cam = CameraModel(1280, 960, 1000.0, 1000.0, 640.0, 480.0, dist)
    pose = Pose.facing(0.5, tilt_deg=tilt_deg, tilt_axis=(1, 0.3, 0), offset_m=(0.05, -0.03))
    raw = synthetic_centroids(cam, pose)
    est = estimate_pose(IDS, T, cam, EXACT, image_xy=raw)
    assert est and est.converged
    assert np.linalg.norm(est.position_m - pose.translation_m) < POS_FLOOR_M
    assert est.pose.angle_to(pose) < ANGLE_FLOOR_RAD
    assert est.reprojection_rms_px < RMS_FLOOR_PX
    assert np.allclose(est.corrected_xy, ideal_projection(cam, pose, T.points()), atol=PX_FLOOR)
    # the defaults stop earlier: within their stopping rule (see above)
    default = estimate_pose(IDS, T, cam, image_xy=raw)
    assert default.converged
    assert np.linalg.norm(default.position_m - pose.translation_m) < PoseOptions().tolerance_m
    if tilt_deg or any(dist):
        raw_only = estimate_pose(IDS, T, cam, PoseOptions(compensate_tilt=False, compensate_distortion=False),
                                 image_xy=raw)
        assert np.linalg.norm(raw_only.position_m - pose.translation_m) > 5e-5     # > 0.05 mm without


def test_jacobian_is_header_frame_small_rotations():
    cam = CameraModel(640, 480, 800.0, 810.0, 320.0, 240.0)
    pose = Pose.facing(0.4, tilt_deg=30, tilt_axis=(1, 1, 0), offset_m=(0.02, 0.01))
    p = T.points()
    jac = pose_jacobian(cam, pose, p)
    h = 1e-7
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        r = cv2.Rodrigues(d[3:])[0] @ pose.rotation
        moved = Pose(r, pose.translation_m + d[:3])
        num = (ideal_projection(cam, moved, p) - ideal_projection(cam, pose, p)) / h
        assert np.allclose(num, jac[:, :, k], rtol=1e-4, atol=1e-3)


def test_covariance_matches_scatter_of_white_centroid_noise():
    cam = CameraModel(1280, 960, 1000.0, 1000.0, 640.0, 480.0, DIST)
    pose = Pose.facing(0.5, tilt_deg=40, tilt_axis=(1, 0.3, 0), offset_m=(0.1, 0.05))
    raw = synthetic_centroids(cam, pose)
    rng = np.random.default_rng(0)
    ests = [estimate_pose(IDS, T, cam, image_xy=raw + rng.normal(0, 0.02, raw.shape)) for _ in range(400)]
    dev = np.array([np.r_[e.position_m - pose.translation_m, rot_deviation(e.pose, pose)] for e in ests])
    pred = np.mean([np.diag(e.covariance) for e in ests], axis=0)
    ratio = dev.var(axis=0, ddof=1) / pred
    # a variance from n = 400 draws has a relative std sqrt(2 / (n - 1)) = 0.071: 0.8-1.25 is ~3 sigma (the
    # seeded draws are the same on every CPU; kernels change the poses by ~1e-12 m, not the ratio)
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
    assert np.mean([e.sigma_px for e in ests]) == pytest.approx(0.02, rel=0.03)
    # the given sigma gives the same covariance
    given = estimate_pose(IDS, T, cam, PoseOptions(sigma_px=0.02), image_xy=raw)
    assert given.sigma_source == "given"
    assert np.allclose(np.diag(given.covariance), pred, rtol=0.05)


@pytest.fixture(scope="module")
def rendered():
    from vps_centroid.sim.scene import camera_for_radius, render_target
    out = {}
    for dist in ((0.0,) * 5, DIST):
        cam = dataclasses.replace(camera_for_radius(20, T), dist=dist)
        pose = Pose.facing(0.5, tilt_deg=45, tilt_axis=(1, 0.3, 0), offset_m=(0.01, 0.008))
        out[dist != (0.0,) * 5] = (cam, pose, render_target(cam, T, pose))
    return out


@pytest.mark.parametrize("distorted", [False, True])
def test_rendered_45deg_weighted_bias_removed_and_pose_accurate(rendered, distorted):
    cam, pose, frame = rendered[distorted]
    feats = extract(frame.image, estimator="weighted")
    ident = identify(feats, T, image_size=(cam.width, cam.height))
    assert len(ident) == 36
    est = estimate_pose(ident, T, cam)
    truth = ideal_projection(cam, pose, T.points())[ident.ids]
    before = np.abs(cam.undistort_pixels(ident.image_xy) - truth).max()
    after = np.abs(est.corrected_xy - truth).max()
    assert before > 0.2
    assert after <= 0.005 and before / after >= 20
    assert np.linalg.norm(est.position_m - pose.translation_m) <= 1e-4          # 0.1 mm at 0.5 m
    assert np.rad2deg(est.pose.angle_to(pose)) <= 0.01


def test_rendered_45deg_binary_limited_by_quantization(rendered):
    cam, pose, frame = rendered[False]
    ident = identify(extract(frame.image, estimator="binary"), T, image_size=(cam.width, cam.height))
    est = estimate_pose(ident, T, cam)
    truth = ideal_projection(cam, pose, T.points())[ident.ids]
    err = est.corrected_xy - truth
    # binary quantization error (about 0.03 px rms at r = 20) stays after compensation
    assert 0.015 < np.sqrt(np.mean(err ** 2)) < 0.06
    assert np.rad2deg(est.pose.angle_to(pose)) < 0.05
    assert np.linalg.norm(est.position_m - pose.translation_m) < 1e-4


def test_rendered_gray_noise_covariance_matches_200_frame_scatter():
    from vps_centroid.sim.formation import Formation
    from vps_centroid.sim.scene import camera_for_radius, quantize
    cam = camera_for_radius(15, T)
    pose = Pose.facing(0.5, tilt_deg=35, tilt_axis=(1, 0.3, 0), offset_m=(0.003, -0.002))
    clean = 30.0 + 190.0 * Formation(cam, T, pose).coverage_image(None, 0.0, 0.0)
    rng = np.random.default_rng(5)
    ests, prev = [], None
    for _ in range(200):
        img = quantize(clean + rng.normal(0.0, 2.0, clean.shape), np.uint8)
        prev = identify(extract(img), T, image_size=(cam.width, cam.height), previous=prev)
        ests.append(estimate_pose(prev, T, cam))
    dev = np.array([np.r_[e.position_m, rot_deviation(e.pose, pose)] for e in ests])
    pred = np.mean([np.diag(e.covariance) for e in ests], axis=0)
    ratio = dev.var(axis=0, ddof=1) / pred
    # n = 200 frames: relative std of a variance sqrt(2 / 199) = 0.10, so 0.7-1.4 is 3-4 sigma
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio


def test_rectified_camera_uses_p():
    cam = camera_from_info(width=640, height=480, k=[700, 0, 300, 0, 700, 250, 0, 0, 1], d=DIST,
                           p=[650, 0, 320, 0, 0, 655, 240, 0, 0, 0, 1, 0], rectified=True)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (650, 655, 320, 240) and not cam.has_distortion
    pose = Pose.facing(0.6, tilt_deg=20)
    est = estimate_pose(IDS, T, cam, EXACT, image_xy=synthetic_centroids(cam, pose))
    assert np.linalg.norm(est.position_m - pose.translation_m) < POS_FLOOR_M


@pytest.mark.parametrize("k", [[0.0] * 9, [np.nan, 0, 320, 0, 500, 240, 0, 0, 1], [500, 0, 320, 0, -5, 240, 0, 0, 1]])
def test_degenerate_camera_info_is_a_clear_error(k):
    with pytest.raises(PoseError, match="degenerate CameraInfo"):
        camera_from_info(width=640, height=480, k=k, d=[0.0] * 5)


def test_nan_distortion_is_a_clear_error():
    with pytest.raises(PoseError, match="D ="):
        camera_from_info(width=640, height=480, k=[500, 0, 320, 0, 500, 240, 0, 0, 1], d=[np.nan] * 5)


def test_too_few_features_no_camera_collinear_give_reasons():
    cam = CameraModel(640, 480, 800.0, 800.0, 320.0, 240.0)
    raw = synthetic_centroids(cam, Pose.facing(0.5))
    few = estimate_pose(IDS[:3], T, cam, image_xy=raw[:3])
    assert not few and "only 3" in few.reason and np.all(np.isnan(few.covariance))
    assert "no camera" in estimate_pose(IDS, T, None, image_xy=raw).reason
    row = estimate_pose(IDS[:6], T, cam, image_xy=raw[:6])
    assert not row and "collinear" in row.reason
    failed_ident = identify(np.zeros((2, 2)), T)
    assert "no identification" in estimate_pose(failed_ident, T, cam).reason


def test_options_validated():
    with pytest.raises(ValueError, match="sigma_px"):
        PoseOptions(sigma_px=0.0)
    with pytest.raises(ValueError, match="min_features"):
        PoseOptions(min_features=3)


def test_common_image_shift_covariance_matches_scatter():
    cam = CameraModel(1280, 960, 1000.0, 1000.0, 640.0, 480.0, DIST)
    pose = Pose.facing(0.5, tilt_deg=30, tilt_axis=(1, 0.3, 0), offset_m=(0.05, 0.03))
    raw = synthetic_centroids(cam, pose)
    rng = np.random.default_rng(2)
    opts = PoseOptions(sigma_px=0.005, common_shift_sigma_px=0.03)
    ests = [estimate_pose(IDS, T, cam, opts, image_xy=raw + rng.normal(0, 0.03, 2)
                          + rng.normal(0, 0.005, raw.shape)) for _ in range(400)]
    dev = np.array([np.r_[e.position_m - pose.translation_m, rot_deviation(e.pose, pose)] for e in ests])
    pred = np.diag(ests[0].covariance)
    ratio = dev.var(axis=0, ddof=1) / pred
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
    without = estimate_pose(IDS, T, cam, PoseOptions(sigma_px=0.005), image_xy=raw)
    assert np.all(np.diag(without.covariance)[:2] < 0.1 * pred[:2])     # the shift dominates x, y


def test_opencv_ippe_nan_falls_back_to_sqpnp(monkeypatch):
    # OpenCV 5.1's SOLVEPNP_IPPE returned NaN on a simulated camera_sync frame (frame 1595 of
    # a 30 deg view); the fallback must give the pose, not raise
    import vps_centroid.pose as pose_mod
    real = cv2.solvePnPGeneric

    def nan_ippe(obj, img, k, d, flags):
        if flags == cv2.SOLVEPNP_IPPE:
            nan = np.full((3, 1), np.nan)
            return 2, (nan, nan), (nan, nan), np.full((2, 1), np.nan)
        return real(obj, img, k, d, flags=flags)
    monkeypatch.setattr(pose_mod.cv2, "solvePnPGeneric", nan_ippe)
    cam = CameraModel(640, 480, 797.87, 797.87, 319.5, 239.5)
    pose = Pose.facing(0.5, tilt_deg=30)
    est = estimate_pose(IDS, T, cam, EXACT, image_xy=synthetic_centroids(cam, pose))
    assert est and est.pose.angle_to(pose) < ANGLE_FLOOR_RAD
    assert np.linalg.norm(est.position_m - pose.translation_m) < POS_FLOOR_M
