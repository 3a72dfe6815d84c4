"""Hand-eye on robot_cal_tools' real test_set_10x10 (15 photos from a wrist camera with the
robot's poses; data/robot_cal_tools, Apache-2.0): every image used, the refined chain's
reprojection RMS against OpenCV's five closed forms on the same detections.

Two detection sources:
- OpenCV's ``findCirclesGrid`` (the issue's 6.9 px Tsai figure was measured on those): runs
  today;
- our extraction with its default (``auto``) threshold (issue 12's local levels find all 99
  dots of every photo on the black carpet), and at an explicit threshold.
"""
import math
from pathlib import Path

import cv2
import numpy as np

from vps_analysis.handeye_data import detect, load_cal_data, load_intrinsics
from vps_centroid.handeye import calibrate_hand_eye, view_from_points
from vps_centroid.target import load_target

REPO = Path(__file__).resolve().parents[2]
SET = REPO / "data" / "robot_cal_tools" / "test_set_10x10"
TARGET = load_target(REPO / "config" / "target_robot_cal_tools_10x10.yaml")


def _views(detector, threshold="auto"):
    cam = load_intrinsics(SET / "camera_intr_calibrated.yaml", width=640, height=480)
    views, missing = [], {}
    for e in load_cal_data(SET):
        d = detect(cv2.imread(str(e.image_path)), TARGET, detector=detector, threshold=threshold)
        if isinstance(d, str):
            missing[e.name] = d
            continue
        views.append(view_from_points(e.name, e.robot_pose, d[0], d[1], TARGET, cam))
    return views, missing, cam


def _check(views, cam):
    res = calibrate_hand_eye(views, TARGET.points(), cam)
    assert res.used == 15, [(i.name, i.reason) for i in res.images if not i.used]
    best = min(c.rms_px for c in res.closed_forms if c.x is not None)
    assert all(c.x is not None for c in res.closed_forms)
    # measured: 2.08 px against Andreff's 6.34 (OpenCV detections); the issue asks <= 0.8 x
    assert res.rms_px <= 0.8 * best, (res.rms_px, best)
    rms = np.array([i.rms_px for i in res.images])
    assert np.all(np.isfinite(rms)) and np.all(rms < 5.0)
    sx, _ = res.x_std
    assert np.all(sx > 0) and np.all(sx < 5e-3)                      # mm-level, not unobservable
    # the camera's mounting is a quarter turn about the optical axis (pose_guesses.yaml: qz -0.707)
    assert abs(abs(math.degrees(res.x.rvec[2])) - 90.0) < 5.0
    for im in res.images:
        sp, sr = im.error_std
        assert np.all(np.isfinite(sp)) and np.all(np.isfinite(sr))
    return res


def test_robot_cal_tools_with_opencv_detections():
    views, missing, cam = _views("opencv")
    assert not missing, missing
    assert all(len(v.ids) == 99 for v in views)                     # 100 dots less the marker
    _check(views, cam)


def test_robot_cal_tools_with_our_extraction():
    # issue 12's local levels: the default (auto) threshold on the black carpet, no option
    views, missing, cam = _views("ours")
    assert not missing, missing
    assert all(len(v.ids) == 99 for v in views), {v.name: len(v.ids) for v in views}
    res = _check(views, cam)
    # measured 1.91 px against Andreff's 5.51 and Tsai's 6.91 (1485 dots: 15 x 99)
    assert res.rms_px < 2.5


def test_robot_cal_tools_with_our_extraction_at_an_explicit_threshold():
    """Works today: a fixed threshold of 190 between the white card and the blue dots (the
    auto levels see the carpet's black and the card's white; issue 12 fixes the default)."""
    views, missing, cam = _views("ours", threshold=190.0)
    assert not missing, missing
    assert sum(len(v.ids) for v in views) >= 15 * 99 - 15            # measured: 1474 of 1485 (image 0: 90)
    res = _check(views, cam)
    # measured 1.91 px against Andreff's 5.52 and Tsai's 6.89 (the 6.9 px)
    assert res.rms_px < 2.5
