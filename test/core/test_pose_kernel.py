"""The compiled pose round (vps_centroid._kernels.pose_rounds, used for every camera without
distortion) against the OpenCV/numpy path it replaced (solvePnPRefineLM + tilt_bias_px +
pose_jacobian, still the path with distortion), which is kept here as the reference.

Tolerances, from the arithmetic:
- Both paths run the same pose-and-correction rounds with the same stopping rule
  (PoseOptions.tolerance_m / tolerance_rad): the rounds stop when a round moves the pose less
  than that, so two solvers that round differently may stop one round apart, i.e. up to the
  tolerance from each other (the rounds contract with rho ~0.02, so the fixed point is within
  rho / (1 - rho) tol of either); 2 x the tolerance, as test_track's pose test.
- Angles: Pose.angle_to's arccos resolves sqrt(2 eps) = 2.1e-8 rad near 0, below 1e-7.
- The inner least squares (refine_lm on fixed points): it runs to the float floor of the
  minimum (a Gauss-Newton step from there ~1e-14 m / rad: the pose's sensitivity <= 1e-3 m
  per px times the points' rounding ~1e-13 px x sqrt(2N)); 1e-11 is a 100x margin.
  solvePnPRefineLM (criteria 1e-14, 50 steps) stops ~1e-9 m / 1e-8-1e-7 rad short of it at a
  higher cost (measured), so it is compared by cost and within its own shortfall.
- The covariance is the normal matrix's inverse at poses within 2e-7 m / rad of each other:
  its relative change is of order (2e-7 m / z + 2e-7 rad) x the condition of the Jacobian's
  dependence (~10), ~1e-5; 1e-4 relative.
"""
import cv2
import numpy as np
import pytest

from vps_centroid import _kernels
from vps_centroid import pose as pose_mod
from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose
from vps_centroid.pose import PoseOptions, estimate_pose
from vps_centroid.target import load_target
from vps_centroid.tilt import tilt_bias_px

T = load_target()
IDS = np.arange(T.count)
CAM = CameraModel(1280, 960, 1000.0, 1010.0, 641.0, 479.0)


def _view(tilt_deg, seed, sigma=0.02):
    pose = Pose.facing(0.5, tilt_deg=tilt_deg, tilt_axis=(1, 0.3, 0), offset_m=(0.05, -0.03))
    p = T.points()
    xc = pose.apply(p)
    ideal = np.stack([CAM.fx * xc[:, 0] / xc[:, 2] + CAM.cx, CAM.fy * xc[:, 1] / xc[:, 2] + CAM.cy], axis=1)
    raw = ideal + tilt_bias_px(CAM, pose, p, T.radius_m)
    return pose, raw + np.random.default_rng(seed).normal(0.0, sigma, raw.shape)


def _reference(raw, opts, start=None):
    """The OpenCV/numpy rounds (pose._rounds without distortion) from IPPE, or from ``start``."""
    obj_all = T.points()
    obj = obj_all.reshape(-1, 1, 3)
    if start is None:
        r, t = pose_mod._initial_pose(obj, raw.reshape(-1, 1, 2), CAM.K)
        r, t = pose_mod._refine(obj, raw.reshape(-1, 1, 2), CAM.K, r, t)
        return pose_mod._rounds(r, t, None, raw, raw.copy(), obj, obj_all, CAM.K, CAM, T, opts,
                                opts.compensate_tilt, False)
    r, t = start.rvec.reshape(3, 1), start.translation_m.reshape(3, 1).copy()
    if not opts.compensate_tilt:                  # estimate_pose refines first then (one round)
        r, t = pose_mod._refine(obj, raw.reshape(-1, 1, 2), CAM.K, r, t)
    return pose_mod._rounds(r, t, start if opts.compensate_tilt else None, raw, raw.copy(), obj, obj_all, CAM.K, CAM, T, opts,
                            opts.compensate_tilt, False)


@pytest.mark.parametrize("tilt_deg", [0, 30, 60])
@pytest.mark.parametrize("compensate", [True, False])
def test_kernel_round_equals_the_opencv_path(tilt_deg, compensate):
    opts = PoseOptions(compensate_tilt=compensate)
    for seed in range(4):
        truth, raw = _view(tilt_deg, seed)
        ref = _reference(raw, opts)
        cold = estimate_pose(IDS, T, CAM, opts, image_xy=raw)
        # warm start from a pose off by 1 mm and 2 mrad, as the last frame's when tracking
        near = Pose(cv2.Rodrigues(np.array([0.002, -0.001, 0.0015]))[0] @ truth.rotation,
                    truth.translation_m + [0.001, -0.0005, 0.0008])
        warm = estimate_pose(IDS, T, CAM, opts, image_xy=raw, initial=near)
        ref_warm = _reference(raw, opts, start=near)
        for est, r in ((cold, ref), (warm, ref_warm), (warm, ref)):
            assert est and est.converged and r[7]
            assert np.linalg.norm(est.position_m - r[0].translation_m) <= 2 * opts.tolerance_m
            assert est.pose.angle_to(r[0]) <= 2 * opts.tolerance_rad
            assert abs(est.reprojection_rms_px - r[5]) <= 1e-6 * r[5] + 1e-9
        # the covariance (from the kernel's Jacobian and normal matrix) against numpy's at the
        # reference pose
        a = pose_mod.pose_jacobian(CAM, ref[0], T.points()).reshape(-1, 6)
        n = len(IDS)
        sigma2 = float(np.dot(ref[4].ravel(), ref[4].ravel())) / (2 * n - 6)
        want = sigma2 * np.linalg.inv(a.T @ a)
        assert np.allclose(cold.covariance, want, rtol=1e-4, atol=1e-4 * np.abs(want).max())
        assert cold.iterations == ref[6]


def test_refine_lm_finds_solvepnprefinelm_minimum():
    rng = np.random.default_rng(7)
    obj = T.points()
    for tilt in (0, 20, 50):
        truth, raw = _view(tilt, int(rng.integers(1 << 30)), sigma=0.3)
        r0 = cv2.Rodrigues(np.array([0.01, 0.02, -0.01]))[0] @ truth.rotation
        t0 = truth.translation_m + [0.004, 0.003, -0.01]
        rv, tv = cv2.solvePnPRefineLM(obj.reshape(-1, 1, 3), raw.reshape(-1, 1, 2), CAM.K, None,
                                      cv2.Rodrigues(r0)[0], t0.reshape(3, 1).copy(),
                                      (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-14))
        rot, t = r0.copy(), t0.copy()
        steps = _kernels.refine_lm(CAM.fx, CAM.fy, CAM.cx, CAM.cy, rot, t, obj, raw, 50)
        assert 1 <= steps < 50
        assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-14)
        # at the minimum: numpy's Gauss-Newton step from there is at the float floor
        # (OpenCV's LM stops earlier, 1e-9 m / 1e-8-1e-7 rad short, at a higher cost)
        cost = {}
        for name, pose in (("cv", Pose(cv2.Rodrigues(rv)[0], tv.ravel())), ("kernel", Pose(rot, t))):
            res = raw - pose_mod._project_ideal(CAM, pose, obj)
            a = pose_mod.pose_jacobian(CAM, pose, obj).reshape(-1, 6)
            step = np.linalg.solve(a.T @ a, a.T @ res.ravel())
            cost[name] = float(np.sum(res ** 2))
            if name == "kernel":
                assert np.linalg.norm(step[:3]) < 1e-11 and np.linalg.norm(step[3:]) < 1e-11
        assert cost["kernel"] <= cost["cv"] * (1 + 1e-14)
        assert np.linalg.norm(t - tv.ravel()) < 1e-7         # OpenCV's own shortfall, 1e-9 m


def test_kernel_tilt_and_jacobian_equal_numpy():
    truth, _ = _view(45, 0)
    obj = T.points()
    b = np.empty((len(obj), 2))
    _kernels._tilt(CAM.fx, CAM.fy, truth.rotation, truth.translation_m, obj, T.radius_m, b)
    want = tilt_bias_px(CAM, truth, obj, T.radius_m)
    assert np.abs(want).max() > 0.05                        # a real bias at 45 deg
    assert np.allclose(b, want, rtol=0, atol=1e-11)        # eps x |x| ~ 1e3 px, differenced
    jac = np.empty((len(obj), 2, 6))
    _kernels._jacobian(CAM.fx, CAM.fy, truth.rotation, truth.translation_m, obj, jac)
    assert np.allclose(jac, pose_mod.pose_jacobian(CAM, truth, obj), rtol=1e-13, atol=1e-9)


def test_kernel_failures_give_reasons():
    truth, raw = _view(30, 1)
    # points behind the camera: the target flipped through the image plane
    behind = estimate_pose(IDS, T, CAM, image_xy=raw, initial=Pose(truth.rotation, -truth.translation_m))
    assert behind and np.linalg.norm(behind.position_m - truth.translation_m) < 1e-3   # the warm start is dropped
    nan = raw.copy()
    nan[:] = np.nan
    assert estimate_pose(IDS, T, CAM, image_xy=nan).reason.startswith("only 0 identified")


def test_reidentify_kernels_equal_numpy_to_the_bit():
    rng = np.random.default_rng(3)
    for n in (2, 3, 36, 37, 120):
        p = rng.uniform(0, 640, (n, 2))
        p[n // 2] = p[0]                                      # a tie: the first is kept
        q = p[rng.permutation(n)[: max(1, n - 3)]] + rng.normal(0, 0.5, (max(1, n - 3), 2))
        diff = q[:, None, :] - p[None, :, :]
        dd = np.einsum("kna,kna->kn", diff, diff)
        j, d2 = _kernels.nearest(q, p)
        assert np.array_equal(j, np.argmin(dd, axis=1)) and np.array_equal(d2, dd[np.arange(len(q)), j])
        diff = p[:, None, :] - p[None, :, :]
        dd = np.einsum("kna,kna->kn", diff, diff)
        np.fill_diagonal(dd, np.inf)
        assert _kernels.median_nn_distance(p) == float(np.median(np.sqrt(dd.min(axis=1))))


@pytest.mark.parametrize("n", [16, 64])
def test_circle_areas_kernel_equals_numpy(n):
    from vps_centroid.consistency import _ring

    truth, _ = _view(50, 0)
    c = T.points()
    pts = (c[:, None, :] + _ring(T.radius_m, n)[None]).reshape(-1, 3)
    cam_pts = pts @ truth.rotation.T + truth.translation_m
    px = (cam_pts[:, :2] / cam_pts[:, 2:3] * (CAM.fx, CAM.fy) + (CAM.cx, CAM.cy)).reshape(len(c), n, 2)
    x, y = px[..., 0], px[..., 1]
    want = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1))
    got = _kernels.circle_areas(CAM.fx, CAM.fy, CAM.cx, CAM.cy, truth.rotation, truth.translation_m, c,
                                _ring(T.radius_m, n))
    # a sum of n cross products of ~1e3 px coordinates (~1e6 each, cancelling to the ~1e3 px^2
    # area) in another order: n x eps x 1e6 ~ 1e-8 px^2 of ~1e3, 1e-10 relative
    assert np.allclose(got, want, rtol=1e-10, atol=0)
    behind = _kernels.circle_areas(CAM.fx, CAM.fy, CAM.cx, CAM.cy, truth.rotation, -truth.translation_m, c,
                                   _ring(T.radius_m, n))
    assert np.all(np.isnan(behind))


@pytest.mark.parametrize("estimator,contrast", [("binary", None), ("weighted", 180.0)])
def test_quantization_floor_equals_the_covariance_sandwich(estimator, contrast):
    from vps_centroid.quantization import quantization_covariance, quantization_floor

    _, raw = _view(30, 2)
    g = np.random.default_rng(5).normal(0, 1e-3, (6, 2 * len(raw)))
    q = quantization_covariance(estimator, 12.3, raw, contrast)
    floor, sq = quantization_floor(estimator, 12.3, raw, g, contrast)
    want = g @ q @ g.T
    # the same products summed in another order: 72^2 terms of either sign, eps x 72 relative
    # to the largest term's magnitude
    scale = np.abs(g).max() ** 2 * np.abs(q).max() * q.shape[0] ** 2
    assert np.abs(floor - want).max() <= 1e-14 * scale
    assert np.abs(want).max() > 1e-3 * scale                # a real floor, not cancelled to 0
    assert sq == pytest.approx(float(np.sqrt(np.mean(np.diag(q)))), rel=1e-14)
