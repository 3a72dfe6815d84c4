"""Calibration from circle-grid images: rendered views with known K and D, the real BoofCV
photos, the camera_calibration_parsers YAML, and clear reasons for unusable images."""
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from vps_centroid.calibrate import CalibrationOptions, calibrate, camera_yaml, read_camera_yaml, write_camera_yaml
from vps_centroid.camera import CameraModel
from vps_centroid.errors import PoseError
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.target import Target, load_target

REPO = Path(__file__).resolve().parents[2]
TRUE = CameraModel(640, 480, 600.0, 600.0, 322.3, 236.8, (-0.25, 0.08, 0.0005, -0.0003, 0.0))
GRID = Target(rows=8, cols=10, pitch_m=0.025, radius_m=0.0075, polarity="dark")
# distance, tilt, tilt axis, roll, offset: 8 whole views, 3 partly outside the image, 1 rolled
VIEWS = [(0.42, 0, (1, 0, 0), 0, 0.0, 0.0), (0.40, 35, (1, 0, 0), 5, 0.0, 0.01),
         (0.40, 35, (-1, 0, 0), -5, 0.0, -0.01), (0.40, 35, (0, 1, 0), 3, 0.02, 0.0),
         (0.40, 35, (0, -1, 0), -3, -0.02, 0.0), (0.45, 50, (1, 1, 0), 10, 0.0, 0.0),
         (0.45, 50, (1, -1, 0), -10, 0.0, 0.0), (0.38, 55, (0, 1, 0), 0, 0.0, 0.0),
         (0.33, 20, (1, 0.5, 0), 0, 0.09, 0.06), (0.33, 20, (-1, 0.5, 0), 0, -0.09, -0.06),
         (0.36, 25, (0.3, 1, 0), 0, 0.10, -0.02), (0.50, 40, (1, 0.2, 0), 25, -0.03, 0.04)]


def view_pose(d, tilt, axis, roll, ox, oy):
    r = rotation_about((0, 0, 1), np.deg2rad(roll))
    if tilt:
        r = r @ rotation_about(axis, np.deg2rad(tilt))
    return Pose(r, np.array([ox, oy, d]))


@pytest.fixture(scope="module")
def views():
    from vps_centroid.sim.scene import render_target
    return [render_target(TRUE, GRID, view_pose(*v), supersample=4).image for v in VIEWS]


@pytest.mark.slow
def test_twelve_rendered_views_recover_k_and_d_beside_opencv(views):
    res = calibrate(views, GRID)
    assert res.images_used == 12
    cam = res.camera
    assert abs(cam.fx / TRUE.fx - 1) < 5e-4 and abs(cam.fy / TRUE.fy - 1) < 5e-4
    assert abs(cam.dist[0] - TRUE.dist[0]) < 0.003
    assert abs(cam.cx - TRUE.cx) < 0.2 and abs(cam.cy - TRUE.cy) < 0.2
    assert res.rms_px < 0.02 and res.std["fx"] < 0.1
    # without the tilt/distortion compensation the focal length is biased by about -0.013 %
    raw = calibrate(views, GRID, CalibrationOptions(compensate=False)).camera
    assert abs(raw.fx / TRUE.fx - 1) > 3 * abs(cam.fx / TRUE.fx - 1)
    # OpenCV's findCirclesGrid needs the whole grid: it misses the partial views
    found = [cv2.findCirclesGrid(v, (10, 8), flags=cv2.CALIB_CB_SYMMETRIC_GRID)[0] for v in views]
    assert sum(found) < 12
    assert not any(found[8:11])


def test_boofcv_photos_all_six_used(boofcv_images, tmp_path):
    imgs = [cv2.imread(str(p)) for p in boofcv_images]
    res = calibrate(imgs, load_target(REPO / "config" / "target_boofcv_10x8.yaml"), names=[str(p) for p in boofcv_images])
    assert res.images_used == 6 and all(im.features == 80 for im in res.images)
    # printed paper on a clipboard, JPEG: about half a pixel (OpenCV on its 4 views: 0.45)
    assert 0.3 < res.rms_px < 0.8
    assert 440 < res.camera.fx < 480 and abs(res.camera.fx / res.camera.fy - 1) < 0.02
    write_camera_yaml(tmp_path / "camera.yaml", res.camera, camera_name="sony_dsc_hx5v")
    back = read_camera_yaml(tmp_path / "camera.yaml")
    assert back.fx == pytest.approx(res.camera.fx) and back.dist == pytest.approx(res.camera.dist)


def test_yaml_has_camera_calibration_parsers_fields():
    data = yaml.safe_load(camera_yaml(TRUE, camera_name="cam"))
    assert data["image_width"] == 640 and data["image_height"] == 480 and data["camera_name"] == "cam"
    assert data["camera_matrix"] == {"rows": 3, "cols": 3, "data": TRUE.K.ravel().tolist()}
    assert data["distortion_model"] == "plumb_bob"
    assert data["distortion_coefficients"]["rows"] == 1 and data["distortion_coefficients"]["cols"] == 5
    assert data["rectification_matrix"]["data"] == np.eye(3).ravel().tolist()
    p = np.array(data["projection_matrix"]["data"]).reshape(3, 4)
    assert np.array_equal(p[:, :3], TRUE.K) and np.all(p[:, 3] == 0)


def test_images_of_another_size_are_refused_with_reason():
    from vps_centroid.sim.scene import render_target
    small = CameraModel(320, 240, 300.0, 300.0, 160.0, 120.0)
    imgs = [render_target(small, GRID, view_pose(0.85, 20 * k, (1, 0, 0), 0, 0, 0), supersample=2).image
            for k in range(3)]
    imgs.append(np.zeros((100, 100), np.uint8))
    res = calibrate(imgs, GRID)
    assert res.images_used == 3
    bad = res.images[3]
    assert not bad.used and "100x100 differs from the first image's 320x240" in bad.reason
    few = calibrate([imgs[0], imgs[3]], GRID)
    assert not few and "only 1 usable images" in few.reason


def test_blank_images_give_reasons_not_crashes():
    res = calibrate([np.full((60, 80), 128, np.uint8)] * 3, GRID)
    assert not res and res.camera is None
    assert all(not im.used and "uniform" in im.reason for im in res.images)


def test_bad_camera_yaml(tmp_path):
    (tmp_path / "c.yaml").write_text("image_width: 640\n")
    with pytest.raises(PoseError, match="not a camera_calibration_parsers YAML"):
        read_camera_yaml(tmp_path / "c.yaml")
    with pytest.raises(PoseError, match="cannot read"):
        read_camera_yaml(tmp_path / "missing.yaml")


def test_options_validated():
    with pytest.raises(ValueError, match="estimator"):
        CalibrationOptions(estimator="centre")
