"""``vps_analysis pose`` and ``vps_analysis calibrate`` on small inputs made in tmp_path."""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from vps_analysis.bag import BagWriter, camera_info_msg, image_msg
from vps_analysis.cli import main
from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose
from vps_centroid.target import load_target

REPO = Path(__file__).resolve().parents[2]
T = load_target()
T0 = 1_700_000_000_000_000_000
TRUE_POSE = Pose.facing(0.5, tilt_deg=30, tilt_axis=(1, 0.3, 0), offset_m=(0.004, -0.003))


def write_recording(path, camera, n=24, info_camera=None, noise=1.5):
    from vps_centroid.sim.formation import Formation
    from vps_centroid.sim.scene import quantize
    clean = 30.0 + 190.0 * Formation(camera, T, TRUE_POSE).coverage_image(None, 0.0, 0.0)
    rng = np.random.default_rng(1)
    with BagWriter(path) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
        for i in range(n):
            t = T0 + i * 66_666_667
            img = quantize(clean + rng.normal(0, noise, clean.shape), np.uint8)
            bag.write("/camera/image_raw", t, image_msg(img, t))
            bag.write("/camera/camera_info", t, camera_info_msg(info_camera or camera, t))
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from vps_centroid.sim.scene import camera_for_radius
    cam = camera_for_radius(15, T)
    return write_recording(tmp_path_factory.mktemp("rec") / "rec.mcap", cam), cam


def test_pose_cli_json(recording, tmp_path, capsys):
    path, cam = recording
    out = tmp_path / "pose.json"
    assert main(["pose", str(path), "--block-size", "8", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["frames"]) == 24 and len(data["averaged"]) == 3
    f0 = data["frames"][0]
    assert f0["t"] == 0.0 and data["frames"][1]["t"] == pytest.approx(0.0667, abs=1e-4)
    assert np.allclose(f0["position"], TRUE_POSE.translation_m, atol=1e-4)
    assert np.allclose(np.abs(f0["orientation"]), np.abs(TRUE_POSE.quaternion), atol=1e-4)
    assert np.array(f0["covariance"]).shape == (6, 6) and f0["reprojection_rms_px"] < 0.05
    a0 = data["averaged"][0]
    assert a0["t"] == pytest.approx(np.mean([f["t"] for f in data["frames"][:8]]))
    assert np.array(a0["covariance"]).shape == (6, 6) and a0["n_frames"] == 8
    assert "24 frames, 24 with a pose, 3 averaged" in capsys.readouterr().out


def test_pose_cli_degenerate_camera_info_is_one_line_error(tmp_path, capsys):
    from vps_centroid.sim.scene import camera_for_radius
    cam = camera_for_radius(15, T)

    class Zero:                        # what a driver without calibration publishes: K all zeros
        K = np.zeros((3, 3))
        D = np.zeros(5)
        width, height = cam.width, cam.height
    path = write_recording(tmp_path / "zero.mcap", cam, n=2, info_camera=Zero())
    assert main(["pose", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ERROR:") and "degenerate CameraInfo" in err[0]


def test_pose_cli_no_target_in_view_reports_reasons(tmp_path, capsys):
    cam = CameraModel(320, 240, 300.0, 300.0, 160.0, 120.0)
    with BagWriter(tmp_path / "blank.mcap") as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
        for i in range(3):
            bag.write("/camera/image_raw", T0 + i, image_msg(np.full((240, 320), 40, np.uint8), T0 + i))
            bag.write("/camera/camera_info", T0 + i, camera_info_msg(cam, T0 + i))
    out = tmp_path / "p.json"
    assert main(["pose", str(tmp_path / "blank.mcap"), "--json", str(out)]) == 2
    data = json.loads(out.read_text())
    assert all(f["position"] is None and "features" in f["reason"] for f in data["frames"])
    assert "no frame gave a pose" in capsys.readouterr().err


def test_calibrate_cli_on_boofcv_photos(boofcv_images, tmp_path, capsys):
    out_yaml, out_json = tmp_path / "camera.yaml", tmp_path / "cal.json"
    args = ["calibrate", *map(str, boofcv_images), str(tmp_path / "missing.jpg"),
            "--target", str(REPO / "config" / "target_boofcv_10x8.yaml"), "--out", str(out_yaml),
            "--json", str(out_json)]
    assert main(args) == 0
    data = json.loads(out_json.read_text())
    assert data["images_used"] == 6 and len(data["images"]) == 7
    assert data["images"][6] == {"path": str(tmp_path / "missing.jpg"), "used": False, "reason": "no such file",
                                 "features": 0, "rms_px": None}
    assert all(im["used"] and im["rms_px"] > 0 for im in data["images"][:6])
    assert 0.3 < data["rms_px"] < 0.8 and data["std"]["fx"] > 0
    from vps_centroid.calibrate import read_camera_yaml
    assert read_camera_yaml(out_yaml).fx == pytest.approx(data["camera"]["fx"])
    assert "6/7 images used" in capsys.readouterr().out


def test_calibrate_cli_mixed_sizes_too_few(tmp_path, capsys):
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    cv2.imwrite(str(a), np.full((48, 64), 200, np.uint8))
    cv2.imwrite(str(b), np.full((40, 40), 200, np.uint8))
    assert main(["calibrate", str(a), str(b), "--out", str(tmp_path / "c.yaml")]) == 2
    captured = capsys.readouterr()
    assert "40x40 differs from the first image's 64x48" in captured.out
    assert captured.err.splitlines()[-1].startswith("ERROR: no calibration: only 0 usable images")
    assert not (tmp_path / "c.yaml").exists()


# -- what the summary says (issue 11, item 4) ----------------------------------------------

def write_shaking_recording(path, camera, n=40, shake_px=0.05):
    """A recording whose whole image moves by a random shift each frame (sync wobble,
    vibration): the circles move together, so one frame's residuals cannot see it."""
    from vps_centroid.sim.formation import Formation
    from vps_centroid.sim.scene import quantize
    form = Formation(camera, T, TRUE_POSE, max_shift_px=4 * shake_px)
    rng = np.random.default_rng(2)
    with BagWriter(path) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
        for i in range(n):
            t = T0 + i * 66_666_667
            dx, dy = np.clip(rng.normal(0, shake_px, 2), -3.9 * shake_px, 3.9 * shake_px)
            clean = 30.0 + 190.0 * form.coverage_image(None, dx, dy)
            img = quantize(clean + rng.normal(0, 0.3, clean.shape), np.uint8)
            bag.write("/camera/image_raw", t, image_msg(img, t))
            bag.write("/camera/camera_info", t, camera_info_msg(camera, t))
    return path


def test_decimals_follow_the_uncertainty():
    from vps_analysis.commands.pose import decimals_for
    assert decimals_for(0.02) == 3          # 0.001 mm on a 0.02 mm problem (issue 11)
    assert decimals_for(0.2) == 2 and decimals_for(0.0049) == 4 and decimals_for(0.0) == 4


def test_pose_summary_precision_and_block_covariance(recording, capsys):
    from vps_analysis.commands.pose import decimals_for
    path, _ = recording
    assert main(["pose", str(path), "--block-size", "8"]) == 0
    out = capsys.readouterr().out
    mean_line = next(ln for ln in out.splitlines() if ln.startswith("mean position"))
    values = mean_line.split(":")[1].split("mm")[0].split(",")
    scatter = [float(v) for v in next(ln for ln in out.splitlines() if "frame-to-frame scatter" in ln).split()[-3:]]
    d = decimals_for(min(scatter))
    assert all(len(v.strip().split(".")[1]) == d for v in values), (mean_line, scatter)
    assert np.allclose([float(v) for v in values], TRUE_POSE.translation_m * 1e3, atol=0.1)
    assert "reported per frame (median)" in out and "reported per block of 8 (median)" in out
    assert "scatter of the 3 block means" in out


def test_pose_warns_when_shared_motion_is_invisible_to_the_per_frame_std(tmp_path, capsys):
    from vps_centroid.sim.scene import camera_for_radius
    cam = camera_for_radius(15, T)
    path = write_shaking_recording(tmp_path / "shake.mcap", cam)
    assert main(["pose", str(path), "--block-size", "8", "--estimator", "weighted"]) == 0
    err = capsys.readouterr().err
    line = next(ln for ln in err.splitlines() if "below the frame-to-frame scatter" in ln)
    assert line.startswith("WARNING: ") and "--common-shift-sigma-px" in line
    assert int(line.split("up to ")[1].split("x")[0]) > 3


def test_pose_warns_that_binary_per_frame_std_is_a_fixed_error(recording, capsys):
    path, _ = recording
    assert main(["pose", str(path), "--block-size", "8", "--estimator", "binary"]) == 0
    err = capsys.readouterr().err
    assert "above the frame-to-frame scatter: the binary estimator's residual is mostly its fixed " \
           "quantization error" in err


def test_pose_bad_path_is_does_not_exist(capsys):
    assert main(["pose", "/nope.mcap"]) == 2
    assert capsys.readouterr().err.strip() == "ERROR: recording '/nope.mcap' does not exist"


def test_truncated_recording_warning_is_one_clean_line(tmp_path, capsys, monkeypatch):
    import sys
    import warnings

    from vps_centroid.sim.scene import camera_for_radius

    full = write_recording(tmp_path / "full.mcap", camera_for_radius(15, T), n=40)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.7 * len(data))])
    # the interpreter's own display of a warning (pytest records them instead)
    monkeypatch.setattr(warnings, "showwarning", lambda m, c, f, n, file=None, line=None:
                        sys.stderr.write(warnings.formatwarning(m, c, f, n, line)))
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        main(["pose", str(cut), "--block-size", "4"])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "truncated" in ln.lower() or "warn" in ln]
    assert lines and all(ln.startswith("WARNING: ") for ln in lines), lines
    assert not any("reader.py" in ln or "warnings.warn" in ln for ln in lines)
