"""The conic model of a tilted circle's image and the centroid offset of a distorted blob,
against brute-force geometry and against the simulator's independent area centroids."""
import dataclasses

import numpy as np
import pytest

from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose
from vps_centroid.target import load_target
from vps_centroid.tilt import distort_ideal_px, distortion_bias_px, ellipse_boundaries_px, image_conics, polygon_centroids, tilt_bias_px

CAM = CameraModel(1280, 960, 1000.0, 1000.0, 640.0, 480.0)


def dense_projection_centroid(cam, pose, centre, radius_m, n=20000):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = centre + radius_m * np.stack([np.cos(th), np.sin(th), 0 * th], axis=1)
    return polygon_centroids(cam.project(pose.apply(pts))[None])[0]


@pytest.mark.parametrize("tilt_deg, expected_px", [(10, 0.0684), (45, 0.2000)])
def test_issue_scale_r20_f1000(tilt_deg, expected_px):
    # r = 20 px at f = 1000 px: a 1 cm circle at 0.5 m, on the optical axis
    b = tilt_bias_px(CAM, Pose.facing(0.5, tilt_deg=tilt_deg), np.zeros((1, 3)), 0.01)
    assert b[0, 0] == pytest.approx(expected_px, abs=2e-4)
    assert abs(b[0, 1]) < 1e-9      # zero by symmetry; rounding of a conic of ~1e6 px^2 terms: ~1e-10


@pytest.mark.parametrize("tilt_deg", [0, 20, 45, 60])
def test_conic_centre_is_the_area_centroid_of_the_projected_circle(tilt_deg):
    pose = Pose.facing(0.45, tilt_deg=tilt_deg, tilt_axis=(1, 0.4, 0), offset_m=(0.03, -0.02))
    c = np.array([[0.06, 0.05, 0.0], [-0.06, 0.0, 0.0], [0.0, -0.06, 0.0]])
    b = tilt_bias_px(CAM, pose, c, 0.012)
    for k in range(len(c)):
        brute = dense_projection_centroid(CAM, pose, c[k], 0.012) - CAM.project(pose.apply(c[k:k + 1]))[0]
        # the brute force integrates on a dense grid: its own discretisation error, not rounding
        assert np.allclose(b[k], brute, atol=1e-6)


def test_boundary_points_lie_on_the_conic():
    pose = Pose.facing(0.5, tilt_deg=50, tilt_axis=(1, 1, 0))
    c = np.array([[0.05, 0.02, 0.0]])
    q = image_conics(CAM.K, pose, c, 0.01)[0]
    pts = ellipse_boundaries_px(CAM, pose, c, 0.01, 64)[0]
    h = np.c_[pts, np.ones(len(pts))]
    # normalised algebraic distance: |x^T Q x| / |grad| ~ geometric distance in px
    val = np.einsum("ni,ij,nj->n", h, q, h)
    grad = np.linalg.norm((h @ q)[:, :2], axis=1) * 2
    # x^T Q x cancels terms of |x|^2 ~ 1e6 px^2: eps * 1e6 / |grad| ~ 1e-10 px
    assert np.max(np.abs(val / grad)) < 1e-9
    assert np.allclose(polygon_centroids(pts[None])[0], pts.mean(axis=0), atol=1e-9)


def test_distorted_blob_offset_matches_quadrature_at_the_image_edge():
    cam = CameraModel(640, 480, 530.0, 530.0, 320.0, 240.0, (-0.27, 0.1, 0.0, 0.0, 0.0))
    pose = Pose.facing(0.5, tilt_deg=0)
    r_m = 15 * 0.5 / 530                                    # 15 px front-on
    c = np.array([[-0.15, 0.1, 0.0]])                      # near the left top corner
    bd = distortion_bias_px(cam, pose, c, r_m)[0]
    # integrate d(x) |J(x)| over the ideal disc on a fine grid
    x0 = ellipse_boundaries_px(cam, pose, c, r_m, 8)[0].mean(axis=0)
    g = np.linspace(-1, 1, 601)
    u, v = np.meshgrid(g, g)
    m = u ** 2 + v ** 2 <= 1
    x = x0 + 15.0 * np.stack([u[m], v[m]], axis=1)
    h = 1e-4
    dx = (distort_ideal_px(cam, x + [h, 0]) - distort_ideal_px(cam, x - [h, 0])) / (2 * h)
    dy = (distort_ideal_px(cam, x + [0, h]) - distort_ideal_px(cam, x - [0, h])) / (2 * h)
    jac = dx[:, 0] * dy[:, 1] - dx[:, 1] * dy[:, 0]
    ref = (distort_ideal_px(cam, x) * jac[:, None]).sum(axis=0) / jac.sum() - distort_ideal_px(cam, x0)
    # the issue's first-order estimate f k1 x r^2 (normalised units) gives 0.04 px here; the full
    # offset (second-order terms of d and of its Jacobian, and k2) is 2.6 times that
    x_n = np.hypot(-0.15, 0.1) / 0.5
    assert np.linalg.norm(bd) == pytest.approx(0.1048, abs=0.001)
    assert 0.03 < 530 * 0.27 * x_n * (15 / 530) ** 2 < 0.05
    assert np.allclose(bd, ref, atol=2e-4)


def test_no_distortion_no_blob_offset():
    assert np.all(distortion_bias_px(CAM, Pose.facing(0.5, tilt_deg=30), np.zeros((2, 3)), 0.01) == 0)


@pytest.mark.parametrize("dist", [(0.0,) * 5, (-0.27, 0.1, 0.001, -0.001, 0.0)])
def test_model_matches_simulator_area_centroids(dist):
    from vps_centroid.sim.scene import camera_for_radius, render_target
    t = load_target()
    cam = dataclasses.replace(camera_for_radius(15, t), dist=dist)
    pose = Pose.facing(0.5, tilt_deg=45, tilt_axis=(1, 0.3, 0), offset_m=(0.01, 0.01))
    fr = render_target(cam, t, pose, supersample=4)
    p = t.points()
    xc = pose.apply(p)
    ideal = np.stack([cam.fx * xc[:, 0] / xc[:, 2] + cam.cx, cam.fy * xc[:, 1] / xc[:, 2] + cam.cy], axis=1)
    model = distort_ideal_px(cam, ideal + tilt_bias_px(cam, pose, p, t.radius_m)) \
        + distortion_bias_px(cam, pose, p, t.radius_m)
    ok = fr.visible
    assert ok.sum() == 36
    assert np.max(np.abs(model[ok] - fr.area_centroids_px[ok])) < 1e-4
