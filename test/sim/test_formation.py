"""Image formation: area sampling of projected circles, against analytic and projected truth."""
import math

import numpy as np
import pytest

from vps_centroid.camera import CameraModel
from vps_centroid.errors import ParameterError
from vps_centroid.extract import extract
from vps_centroid.geometry import Pose
from vps_centroid.sim.formation import Formation
from vps_centroid.sim.scene import render_target
from vps_centroid.target import Target

CAM = CameraModel(320, 240, 600.0, 600.0, 159.5, 119.5)
DIST = CameraModel(320, 240, 600.0, 600.0, 159.5, 119.5, dist=(-0.25, 0.08, 0.001, -0.0008, 0.0))
TARGET = Target(3, 3, 0.025, 0.009)


def _moments(f: Formation, cov: np.ndarray):
    """Coverage-weighted centroid (x, y) px and area px^2 of every region."""
    h, w = f.shape
    ys, xs = np.mgrid[0:h, 0:w]
    m0 = cov.sum(axis=(1, 2))
    cx = (cov * xs).sum(axis=(1, 2)) / m0 + f.origins[:, 0]
    cy = (cov * ys).sum(axis=(1, 2)) / m0 + f.origins[:, 1]
    return np.stack([cx, cy], axis=1), m0


def test_front_on_exact_coverage_has_the_true_area_and_centre():
    pose = Pose.facing(0.4, offset_m=(0.00123, -0.00071))
    f = Formation(CAM, TARGET, pose)
    assert f.method == "exact"
    xy, area = _moments(f, f.coverage())
    r_px = 600.0 * 0.009 / 0.4
    # pairwise sum of ~pi r^2 = 1100 coverages in [0, 1]: ~log2(1100) eps = 2e-15 relative; the arcsin of
    # the analytic quadrant area may differ by a few ulp between SIMD kernels: 1e-12
    np.testing.assert_allclose(area, math.pi * r_px ** 2, rtol=1e-12)
    # the area-sampled first moment carries only section 3.1's tiny quantization error
    err = np.abs(xy - f.centres_px[f.index])
    assert err.max() < 1e-3 and err.max() > 1e-6


def test_supersampled_front_on_matches_exact():
    pose = Pose.facing(0.4, offset_m=(0.00123, -0.00071))
    ex = Formation(CAM, TARGET, pose)
    ss = Formation(CAM, TARGET, pose, method="supersample")
    a, b = ex.coverage(), ss.coverage()
    assert np.abs(a - b).max() < 0.03                 # 16 x 16 sub-pixels: 1/256 per crossing
    xa, _ = _moments(ex, a)
    xb, area_b = _moments(ss, b)
    assert np.abs(xa - xb).max() < 2e-3
    r_px = 600.0 * 0.009 / 0.4
    np.testing.assert_allclose(area_b, math.pi * r_px ** 2, rtol=2e-3)


@pytest.mark.parametrize("camera", [CAM, DIST], ids=["pinhole", "distorted"])
def test_tilted_and_distorted_centroids_match_projected_truth(camera):
    pose = Pose.facing(0.35, tilt_deg=35.0, tilt_axis=(1.0, 0.6, 0.0), offset_m=(0.01, 0.004))
    frame = render_target(camera, TARGET, pose)
    f = Formation(camera, TARGET, pose)
    assert f.method == "supersample" and frame.visible.all()
    xy, _ = _moments(f, f.coverage())
    # the area centroid of the projection (shoelace of the projected boundary) ...
    assert np.abs(xy - frame.area_centroids_px).max() < 3e-3
    # ... is not the projected centre under tilt (section 2), by a measurable amount
    bias = np.linalg.norm(frame.area_centroids_px - frame.centres_px, axis=1)
    assert bias.min() > 0.02
    # rendered, quantized to 8 bits, then extracted by the weighted estimator
    feats = extract(frame.image, estimator="weighted")
    assert len(feats) == TARGET.count
    d = np.linalg.norm(feats.xy[:, None, :] - frame.area_centroids_px[None], axis=2)
    assert d.min(axis=1).max() < 0.01


@pytest.mark.parametrize("method", ["exact", "supersample"])
def test_shift_lookups_equal_rendering_the_moved_scene(method):
    # shifts in whole sub-pixels (1/16 px), so the supersampled grid is the same grid moved
    dx, dy = 6 / 16, -10 / 16
    pose = Pose.facing(0.4, offset_m=(0.0007, 0.0002))
    f = Formation(CAM, TARGET, pose, method=method, max_shift_px=1.5)
    moved = Pose.facing(0.4, offset_m=(0.0007 + dx * 0.4 / 600.0, 0.0002 + dy * 0.4 / 600.0))
    g = Formation(CAM, TARGET, moved, method=method, max_shift_px=1.5)
    # the same sub-pixel grid moved: summed-area look-ups of values <= 1 over <= 1e4 cells: 1e4 eps = 2e-12
    np.testing.assert_allclose(f.coverage_image(dx=dx, dy=dy), g.coverage_image(), atol=1e-9)


def test_line_jitter_moves_each_scan_line_by_its_own_shift():
    pose = Pose.facing(0.4, offset_m=(0.0007, 0.0002))
    f = Formation(CAM, TARGET, pose, max_shift_px=1.0)
    rng = np.random.default_rng(3)
    line = rng.normal(0.0, 0.2, CAM.height).clip(-0.8, 0.8)
    cov = f.coverage(line, dx=0.1, dy=0.25)
    h, _ = f.shape
    for i in (2, h // 2, h - 5):
        # row i of region k equals that row rendered with the whole frame moved by its shift
        for k in range(len(f.index)):
            row = f.origins[k, 1] + i
            ref = f.coverage(None, dx=0.1 + line[row], dy=0.25)[k, i]
            np.testing.assert_allclose(cov[k, i], ref, atol=1e-12)   # the same look-ups: a few eps of <= 1
    _, a0 = _moments(f, f.coverage())
    _, a1 = _moments(f, cov)
    np.testing.assert_allclose(a1, a0, rtol=1e-9)   # moving lines sideways keeps the area


def test_uint16_visibility_and_gray_levels():
    pose = Pose.facing(0.4, offset_m=(0.09, 0.0))     # right column falls off the image
    frame = render_target(CAM, TARGET, pose, dtype=np.uint16, bit_depth=12,
                          plate_level=40.0, circle_level=200.0)
    assert frame.image.dtype == np.uint16
    assert frame.image.min() == round(40 * 4095 / 255) and frame.image.max() == round(200 * 4095 / 255)
    cols = TARGET.grid_rc()[:, 1]
    assert not frame.visible[cols == 2].any() and frame.visible[cols == 0].all()
    assert np.isnan(frame.centres_px[~frame.visible]).all()
    assert np.isfinite(frame.centres_px[frame.visible]).all()


def test_dark_target_swaps_default_levels_and_exact_needs_front_on():
    dark = Target(2, 2, 0.025, 0.009, polarity="dark")
    frame = render_target(CAM, dark, Pose.facing(0.4))
    assert frame.image.max() == 220 and frame.image.min() == 30
    assert frame.image[0, 0] == 220
    with pytest.raises(ParameterError, match="front-on"):
        Formation(CAM, TARGET, Pose.facing(0.4, tilt_deg=5.0), method="exact")
    with pytest.raises(ParameterError, match="supersample"):
        Formation(CAM, TARGET, Pose.facing(0.4), supersample=0)


def test_strip_area_is_renders_quadrant_area_difference():
    from vps_centroid.sim.formation import _strip_area
    from vps_centroid.sim.render import _quadrant_area

    rng = np.random.default_rng(0)
    x = rng.uniform(-1.6, 1.6, (5, 7, 33))
    y0 = rng.uniform(-1.4, 1.2, (5, 7, 1))
    y1 = y0 + rng.uniform(0.0, 0.3, (5, 7, 1))
    ref = _quadrant_area(x, y1, 1.0) - _quadrant_area(x, y0, 1.0)
    # two forms of one formula on areas <= 3.2: a few ulp each (3.2 * 4 eps = 3e-15)
    np.testing.assert_allclose(_strip_area(x, y0, y1), ref, atol=1e-14)


# -- optical blur (Gaussian PSF on the irradiance, before pixel sampling) -------------------

def _norm_cdf(t):
    from scipy.special import ndtr
    return ndtr(t)


@pytest.mark.parametrize("method", ["exact", "supersample"])
def test_blur_keeps_area_and_centre(method):
    pose = Pose.facing(0.4, offset_m=(0.00123, -0.00071))
    f = Formation(CAM, TARGET, pose, method=method, blur_sigma_px=0.8, max_shift_px=0.5)
    assert f.method == method and f.blur_sigma_px == 0.8
    xy, area = _moments(f, f.coverage(dx=0.3, dy=-0.2))
    r_px = 600.0 * 0.009 / 0.4
    # exact: the Gaussian PSF table is sampled at 1/16 px and truncated at 6 sigma (1e-9 of the mass);
    # its interpolation error bounds the area to ~1e-7: 1e-6. supersample: 16 x 16 sub-pixels, 1/256 px^2
    # per edge cell, ~2e-3 relative on the area of a 13.5 px circle
    tol = 1e-6 if method == "exact" else 2e-3
    np.testing.assert_allclose(area, math.pi * r_px ** 2, rtol=tol)
    assert np.abs(xy - f.centres_px[f.index] - [0.3, -0.2]).max() < (1e-4 if method == "exact" else 2e-3)
    # and it really blurs: the edge spreads over more pixels than a sharp edge touches
    sharp = Formation(CAM, TARGET, pose, method=method, max_shift_px=0.5)
    partial = lambda c: int(((c > 0.01) & (c < 0.99)).sum())  # noqa: E731
    assert partial(f.coverage()) > 2 * partial(sharp.coverage())


def test_blurred_point_source_is_the_pixel_integrated_gaussian():
    # a circle of radius 0.2 px is nearly a point: pixel value = area * box-integrated Gaussian
    # (variance sigma^2 + r^2 / 4 per axis for a disc), independent of how the tables are built
    tiny = Target(2, 2, 0.04, 0.0002)                                 # 40 px apart
    cam = CameraModel(128, 96, 400.0, 400.0, 63.5, 47.5)              # r = 400 * 0.0002 / 0.4 = 0.2 px
    pose = Pose.facing(0.4, offset_m=(0.27 * 0.4 / 400.0, -0.41 * 0.4 / 400.0))
    sigma = 1.1
    f = Formation(cam, tiny, pose, blur_sigma_px=sigma)
    img = f.coverage_image()
    s = math.sqrt(sigma ** 2 + 0.2 ** 2 / 4)
    jj, ii = np.arange(128), np.arange(96)
    ref = np.zeros_like(img)
    for cx, cy in f.centres_px:
        gx = _norm_cdf((jj + 0.5 - cx) / s) - _norm_cdf((jj - 0.5 - cx) / s)
        gy = _norm_cdf((ii + 0.5 - cy) / s) - _norm_cdf((ii - 0.5 - cy) / s)
        ref += math.pi * 0.2 ** 2 * gy[:, None] * gx[None, :]
    assert np.abs(img - ref).max() < 1e-3 * ref.max()       # 3e-4 measured; sigma off by 5 %: 8e-2


@pytest.mark.parametrize("method", ["exact", "supersample"])
def test_blurred_shift_lookups_equal_rendering_the_moved_scene(method):
    dx, dy = 6 / 16, -10 / 16                       # whole cells of both tables (1/16 px at sigma 0.5)
    pose = Pose.facing(0.4, offset_m=(0.0007, 0.0002))
    f = Formation(CAM, TARGET, pose, method=method, max_shift_px=1.5, blur_sigma_px=0.5)
    moved = Pose.facing(0.4, offset_m=(0.0007 + dx * 0.4 / 600.0, 0.0002 + dy * 0.4 / 600.0))
    g = Formation(CAM, TARGET, moved, method=method, max_shift_px=1.5, blur_sigma_px=0.5)
    np.testing.assert_allclose(f.coverage_image(dx=dx, dy=dy), g.coverage_image(), atol=1e-6)


def test_blur_zero_is_the_analytic_path_and_bad_blur_is_refused():
    pose = Pose.facing(0.4)
    a = Formation(CAM, TARGET, pose)
    b = Formation(CAM, TARGET, pose, blur_sigma_px=0.0)
    assert b._analytic and np.array_equal(a.coverage(), b.coverage())
    for bad in (-0.1, float("nan"), 9.0, True):
        with pytest.raises(ParameterError, match="blur_sigma_px"):
            Formation(CAM, TARGET, pose, blur_sigma_px=bad)
    frame = render_target(CAM, TARGET, pose, blur_sigma_px=0.7)
    sharp = render_target(CAM, TARGET, pose)
    between = lambda im: int(((im > 30) & (im < 220)).sum())  # noqa: E731
    assert between(frame.image) > 1.5 * between(sharp.image)
    assert np.array_equal(frame.centres_px, sharp.centres_px)


@pytest.mark.parametrize("blur", [0.7, 1.0], ids=["own-regions", "summed-regions"])
def test_simulator_fast_paths_with_blur_equal_rendering_the_whole_image(blur):
    from vps_centroid.sim import Scene, Simulator
    # at 0.7 px each pixel still belongs to one circle; at 1.0 px neighbouring tails meet
    # and the simulator sums the regions: both must equal the whole-image rendering
    scene = Scene.stationary(radius_px=15.0, offset_px=(0.3, 0.2), blur_sigma_px=blur)
    sim = Simulator(scene, [], seed=0)
    assert (sim.formation(0).ownership() is None) == (blur == 1.0)
    ref = render_target(scene.camera, scene.target, scene.poses[0], blur_sigma_px=blur)
    assert np.array_equal(sim.render(1)[0].image, ref.image)
    with pytest.raises(ParameterError, match="blur_sigma_px"):
        Scene.stationary(radius_px=15.0, blur_sigma_px=-1.0)
