"""Hand-eye on projected circle centres: exact recovery, covariance against scatter, outlier
images, the implied robot pose error, pose interpolation and marker orientation."""
import math

import numpy as np
import pytest
from handeye_scenes import CAMERA, TARGET, X_TRUE, Y_TRUE, point_views

from vps_centroid.errors import ParameterError, PoseError
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.handeye import (
    CLOSED_FORMS,
    View,
    calibrate_hand_eye,
    closed_form,
    interpolate_pose,
    orient_by_marker,
    pose_error,
)
from vps_centroid.target import Target


def _errs(res_x, res_y):
    ex, rx = pose_error(X_TRUE, res_x)
    ey, ry = pose_error(Y_TRUE, res_y)
    return np.linalg.norm(ex), np.linalg.norm(rx), np.linalg.norm(ey), np.linalg.norm(ry)


@pytest.mark.parametrize("mount", ["wrist", "static"])
def test_noiseless_views_give_the_true_transforms(mount):
    views = point_views(1, mount=mount)
    res = calibrate_hand_eye(views, TARGET.points(), CAMERA, mount=mount)
    tx, rx, ty, ry = _errs(res.x, res.y)
    # solver stops at ~1e-15 relative; the lever arms are < 1 m
    assert max(tx, ty) < 1e-8 and max(rx, ry) < 1e-8
    assert res.rms_px < 1e-6 and res.used == len(views)


@pytest.mark.parametrize("method", list(CLOSED_FORMS))
def test_each_closed_form_is_exact_on_noiseless_views(method):
    x, y = closed_form(point_views(2), method)
    tx, rx, ty, ry = _errs(x, y)
    assert max(tx, ty) < 1e-6 and max(rx, ry) < 1e-6


@pytest.mark.slow
def test_reported_covariance_matches_the_scatter_over_20_seeds():
    errs, var = [], []
    for seed in range(20):
        res = calibrate_hand_eye(point_views(100 + seed, sigma_px=0.05), TARGET.points(), CAMERA)
        errs.append(np.concatenate([*pose_error(X_TRUE, res.x), *pose_error(Y_TRUE, res.y)]))
        var.append(np.diag(res.covariance))
    ratio = float(np.mean(np.array(errs) ** 2 / np.array(var)))
    # 12 parameters x 20 seeds: the pooled ratio of a correct covariance has std ~0.1
    assert 0.7 < ratio < 1.4, ratio


def test_an_image_with_a_wrong_robot_pose_is_rejected_with_its_reason():
    views = point_views(3, sigma_px=0.05)
    bad = views[4]
    wrong = Pose(rotation_about((0, 1, 0), math.radians(2.0)) @ bad.robot_pose.rotation, bad.robot_pose.translation_m)
    views[4] = View(bad.name, wrong, bad.ids, bad.ideal_xy, bad.camera_pose, None, bad.camera_covariance)
    res = calibrate_hand_eye(views, TARGET.points(), CAMERA)
    im = {i.name: i for i in res.images}
    assert not im["4"].used and "median" in im["4"].reason
    assert res.used == len(views) - 1
    # the camera sees the 2 deg the robot did not report
    assert abs(math.degrees(np.linalg.norm(im["4"].rotation_error_rad)) - 2.0) < 0.05
    tx, rx, ty, ry = _errs(res.x, res.y)
    assert tx < 1e-4 and math.degrees(rx) < 0.01


def test_implied_robot_error_shows_a_known_offset_within_its_uncertainty():
    views = point_views(4, sigma_px=0.05)
    v = views[2]
    off = np.array([0.001, -0.0005, 0.0])        # the robot reports 1 mm / -0.5 mm too much
    views[2] = View(v.name, Pose(v.robot_pose.rotation, v.robot_pose.translation_m + off), v.ids, v.ideal_xy,
                    v.camera_pose, None, v.camera_covariance)
    res = calibrate_hand_eye(views, TARGET.points(), CAMERA)
    im = next(i for i in res.images if i.name == "2")
    sp, _ = im.error_std
    assert np.all(np.abs(im.position_error_m + off) < 4 * sp + 1e-6), (im.position_error_m, sp)
    assert np.all(sp < 5e-4)


def test_too_few_images_is_an_error_with_the_reasons():
    views = point_views(5)[:2]
    with pytest.raises(PoseError, match="at least 3"):
        calibrate_hand_eye(views, TARGET.points(), CAMERA)
    with pytest.raises(ParameterError, match="mount"):
        calibrate_hand_eye(point_views(5), TARGET.points(), CAMERA, mount="ceiling")


def test_interpolate_pose_between_stamps():
    a = Pose(np.eye(3), [0.0, 0.0, 0.0])
    b = Pose(rotation_about((0, 0, 1), math.radians(10.0)), [0.1, 0.0, 0.0])
    mid = interpolate_pose([0, 100], [a, b], 25)
    assert np.allclose(mid.translation_m, [0.025, 0, 0])
    assert math.isclose(math.degrees(mid.angle_to(a)), 2.5, rel_tol=1e-9)
    assert isinstance(interpolate_pose([0, 100], [a, b], 150), str)
    assert "apart" in interpolate_pose([0, 100], [a, b], 50, max_gap_ns=10)
    assert interpolate_pose([0, 100], [a, b], 100) is b


@pytest.mark.parametrize("turns", [0, 1, 2, 3])
def test_orient_by_marker_undoes_a_quarter_turn(turns):
    tgt = Target(5, 5, 0.02, 0.005, "dark")
    rc = tgt.grid_rc()
    xy = rc[:, ::-1] * 30.0 + 100.0             # front-on: col -> x, row -> y
    marker = xy[4 * 5 + 0]                      # (row 4, col 0)
    labels = rc.copy()
    for _ in range(turns):                      # what a detector might have said
        labels = np.stack([labels[:, 1], 4 - labels[:, 0]], axis=1)
    got = orient_by_marker(labels, xy, marker, tgt, (4, 0))
    assert np.array_equal(got, rc)
    mirrored = labels[:, ::-1]
    assert np.array_equal(orient_by_marker(mirrored, xy, marker, tgt, (4, 0)), rc)
    with pytest.raises(PoseError, match="corner"):
        orient_by_marker(labels, xy, xy[12], tgt, (4, 0))
