"""Calibration on the other grid types (rendered asymmetric and hexagonal grids with known
K and D, beside OpenCV's asymmetric findCirclesGrid), an ambiguous partial view placed by
the other views, and a warning when the poses cannot pin down f."""
import cv2
import numpy as np
import pytest

from vps_centroid.calibrate import calibrate
from vps_centroid.camera import CameraModel
from vps_centroid.extract import extract
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.identify import identify
from vps_centroid.target import Target

TRUE = CameraModel(640, 480, 600.0, 600.0, 322.3, 236.8, (-0.25, 0.08, 0.0005, -0.0003, 0.0))
# distance, tilt, tilt axis, roll, offset (as test_calibrate.py): 8 whole views, 3 partly
# outside the image, 1 rolled
VIEWS = [(0.42, 0, (1, 0, 0), 0, 0.0, 0.0), (0.40, 35, (1, 0, 0), 5, 0.0, 0.01),
         (0.40, 35, (-1, 0, 0), -5, 0.0, -0.01), (0.40, 35, (0, 1, 0), 3, 0.02, 0.0),
         (0.40, 35, (0, -1, 0), -3, -0.02, 0.0), (0.45, 50, (1, 1, 0), 10, 0.0, 0.0),
         (0.45, 50, (1, -1, 0), -10, 0.0, 0.0), (0.38, 55, (0, 1, 0), 0, 0.0, 0.0),
         (0.33, 20, (1, 0.5, 0), 0, 0.09, 0.06), (0.33, 20, (-1, 0.5, 0), 0, -0.09, -0.06),
         (0.36, 25, (0.3, 1, 0), 0, 0.10, -0.02), (0.50, 40, (1, 0.2, 0), 25, -0.03, 0.04)]
ASYM = Target(11, 5, 0.017, 0.0055, "dark", grid="asymmetric")       # OpenCV patternSize (5, 11)
HEX = Target(10, 15, 0.026, 0.0075, "dark", grid="hexagonal")        # 75 circles


def view_pose(d, tilt, axis, roll, ox, oy):
    r = rotation_about((0, 0, 1), np.deg2rad(roll))
    if tilt:
        r = r @ rotation_about(axis, np.deg2rad(tilt))
    return Pose(r, np.array([ox, oy, d]))


def render(target, views, camera=TRUE):
    from vps_centroid.sim.scene import render_target
    return [render_target(camera, target, view_pose(*v), supersample=4).image for v in views]


def check_recovered(res):
    # tolerances: what the 12 views of test_calibrate.py give a rectangular grid (fx to
    # 5e-4 relative, k1 to 0.003), the targets
    assert res and res.images_used == 12
    cam = res.camera
    assert abs(cam.fx / TRUE.fx - 1) < 5e-4 and abs(cam.fy / TRUE.fy - 1) < 5e-4
    assert abs(cam.dist[0] - TRUE.dist[0]) < 0.003
    assert res.rms_px < 0.03 and not res.warnings


@pytest.mark.slow
def test_asymmetric_grid_all_views_used_beside_opencv():
    views = render(ASYM, VIEWS)
    check_recovered(calibrate(views, ASYM))            # measured: fx -0.002 %, k1 +7e-5
    found = [cv2.findCirclesGrid(v, (ASYM.cols, ASYM.rows), flags=cv2.CALIB_CB_ASYMMETRIC_GRID) for v in views]
    assert sum(bool(ok) for ok, _ in found) < 12        # OpenCV needs the whole grid (measured 9)
    # where OpenCV finds the grid, its order is our ids
    for (ok, centres), v in zip(found, views):
        if ok:
            ident = identify(extract(v, polarity="dark"), ASYM, image_size=(640, 480))
            err = np.linalg.norm(centres.reshape(-1, 2) - ident.xy_of(np.arange(ASYM.count)), axis=1)
            assert err.max() < 0.1


@pytest.mark.slow
def test_hexagonal_grid_all_views_used():
    check_recovered(calibrate(render(HEX, VIEWS), HEX))   # measured: fx +0.004 %, k1 +1.3e-4


@pytest.mark.slow
def test_ambiguous_partial_view_is_placed_by_the_other_views():
    grid = Target(6, 6, 0.03, 0.008, "dark")
    full = [v for v in VIEWS if v[4] == 0 and v[5] == 0 or abs(v[4]) < 0.05][:8]
    # front-on at 0.2 m, half a pitch up: rows 1-5 in view, row 0 above the image; the
    # border cannot tell "rows 1-5" from "rows 0-4" (row 5 would fall below the image)
    partial = (0.2, 0, (1, 0, 0), 0, 0.0, -0.015)
    views = render(grid, full + [partial])
    alone = identify(extract(views[-1], polarity="dark"), grid, image_size=(640, 480))
    assert not alone and "ambiguous" in alone.reason and len(alone.alternatives) == 2
    # the two placements differ by a whole row: a rigid shift of the target in its plane,
    # so with the other views' intrinsics both leave the same residual (no labelling can
    # be told from the image), and both give the same intrinsics: the view is used
    res = calibrate(views, grid)
    assert res.images_used == len(views)
    last = res.images[-1]
    assert last.used and last.resolved_by == "any placement" and last.features == 30
    assert last.rms_px < 0.05
    rows = {abs(last.pose.translation_m[1] - y) < 1e-3 for y in (-0.015, 0.015)}
    assert rows == {True, False}                                # the pose: up to one row
    without = calibrate(views[:-1], grid)
    assert abs(res.camera.fx - without.camera.fx) < 3 * without.std["fx"]


@pytest.mark.slow
def test_ambiguous_partial_view_is_placed_by_the_border_through_the_other_views_calibration():
    grid = Target(4, 6, 0.03, 0.008, "dark")
    full = [v for v in VIEWS if v[4] == 0 and v[5] == 0 or abs(v[4]) < 0.05][:8]
    # front-on at 0.18 m (spacing 100 px, radius 27 px): column 0 cut by the left border,
    # columns 1-5 seen, column 5 at x = 467. The wrong placement ("columns 0-4") predicts a
    # column at x = 567: inside the image, but within identify's one-spacing margin (its
    # homography extrapolation), so identify cannot tell; projected with the calibration,
    # its discs lie 1.5 radii + 2 px inside the image where no circle was found
    truth_x = -0.0307
    views = render(grid, full + [(0.18, 0, (1, 0, 0), 0, truth_x, 0.0)])
    alone = identify(extract(views[-1], polarity="dark"), grid, image_size=(640, 480))
    assert not alone and "ambiguous" in alone.reason and len(alone.alternatives) == 2
    res = calibrate(views, grid)
    assert res.images_used == len(views)
    last = res.images[-1]
    assert last.used and last.resolved_by == "calibrated border" and last.features == 20
    # the right placement: the pose puts the target where it was rendered (the wrong one is
    # a whole column, 30 mm, off); measured -0.03071 m
    assert abs(last.pose.translation_m[0] - truth_x) < 1e-3


@pytest.mark.slow
def test_front_on_views_warn_that_f_is_not_pinned_down():
    grid = Target(6, 6, 0.03, 0.008, "dark")
    # within 8 deg of front-on: OpenCV converges, but f is poorly determined
    flat = [(0.40, tilt, axis, roll, ox, oy) for tilt, axis, roll, ox, oy in
            ((5, (1, 0, 0), 0, 0, 0), (8, (0, 1, 0), 20, 0.05, 0.02), (6, (1, 1, 0), -15, -0.05, -0.03),
             (8, (1, -1, 0), 40, 0.03, -0.04), (7, (-1, 0, 0), -30, -0.02, 0.05))]
    cam = CameraModel(640, 480, 600.0, 600.0, 322.3, 236.8)
    res = calibrate(render(grid, flat, cam), grid)
    assert res.camera is not None, res.reason
    assert any("front-on" in w and "pin down f" in w and "tilted 30-50 deg" in w for w in res.warnings)
    # exactly front-on: OpenCV cannot fit at all; the reason says what is missing
    square = [(0.40, 0, (1, 0, 0), roll, ox, oy) for _, _, _, roll, ox, oy in flat]
    none = calibrate(render(grid, square, cam), grid)
    assert not none and "front-on" in none.reason and "tilted 30-50 deg" in none.reason


@pytest.mark.parametrize("target", [ASYM, HEX], ids=["asymmetric", "hexagonal"])
def test_node_pipeline_pose_on_the_other_grid_types(target):
    # what centroid_node runs per frame (PoseTracker: identify, pose with compensation)
    from vps_centroid.pose import PoseTracker
    from vps_centroid.sim.scene import render_target
    pose = view_pose(0.40, 35, (1, 0.3, 0), 20, 0.01, -0.01)
    img = render_target(TRUE, target, pose, supersample=4).image
    step = PoseTracker(target, TRUE).process(extract(img, polarity="dark"))
    assert step.identification and len(step.identification) == target.count
    assert np.linalg.norm(step.estimate.pose.translation_m - pose.translation_m) < 2e-4
    assert np.degrees(step.estimate.pose.angle_to(pose)) < 0.05
