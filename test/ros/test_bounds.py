"""Bounds of the node's inputs, without a running graph: stamps that jump, parameters that
are bombs, CameraInfo distortion that would be cut, a second writer of one recording."""
import os

import pytest

pytest.importorskip("rclpy")

from vps_analysis.bag import BagWriter  # noqa: E402
from vps_centroid.camera import CameraModel  # noqa: E402
from vps_centroid.errors import ParameterError, RecordingError  # noqa: E402
from vps_centroid.ros.centroid_node import StampGapCounter  # noqa: E402
from vps_centroid.ros.params import CENTROID_PARAMETERS, centroid_config_from_values  # noqa: E402

P = 66_666_667


def test_backwards_and_wrapping_stamps_are_jumps_not_missing_frames():
    g = StampGapCounter()
    t = 10 ** 9
    for _ in range(10):
        g.add(t)
        t += P
    g.add(t + 2 * P)                       # two frames lost: counted
    assert g.missing == 2
    g.add(2 ** 62)                         # a garbage / wrapped stamp
    g.add(5)                               # the clock back to 0
    for k in range(1, 6):
        g.add(5 + k * P)
    assert g.missing == 2 and g.jumps == 2 and g.out_of_order == 1


def _values(**kw):
    v = {s.name: s.default for s in CENTROID_PARAMETERS}
    v.update(kw)
    return v


@pytest.mark.parametrize("setup", ["laughs", "zero", "fifo", "rows", "pitch"])
def test_target_file_parameter_bombs_are_refused_quickly(tmp_path, setup):
    p = tmp_path / "t.yaml"
    if setup == "laughs":
        lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"] + [
            f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
        p.write_text("\n".join(lines) + "\nrows: *a8\ncols: 6\npitch: 0.025\nradius: 0.0094\n")
    elif setup == "zero":
        p = "/dev/zero"
    elif setup == "fifo":
        os.mkfifo(p)
    elif setup == "rows":
        p.write_text("rows: 100000\ncols: 6\npitch: 0.025\nradius: 0.0094\n")
    else:
        p.write_text("rows: 6\ncols: 6\npitch: 1.0e+308\nradius: 0.0094\n")
    with pytest.raises(ParameterError, match="target_file") as err:
        centroid_config_from_values(_values(target_file=str(p)))
    assert "\n" not in str(err.value) and len(str(err.value)) < 400


def test_bound_parameters_reach_the_core():
    cfg = centroid_config_from_values(_values(max_blobs=7, max_transitions=11, target_tolerance_m=1e-5,
                                              max_image_pixels=1000, frame_budget_s=0.25))
    assert (cfg.extract.max_blobs, cfg.extract.max_transitions) == (7, 11)
    assert cfg.pose.target_tolerance_m == 1e-5 and cfg.max_image_pixels == 1000 and cfg.frame_budget_s == 0.25


@pytest.mark.parametrize("model, d, match", [("plumb_bob", [0.1] * 8, "5 values"), ("plumb_bob", [0.0] * 1000,
                                              "5 values"), ("rational_polynomial", [0.1, 0, 0, 0, 0, 0.2, 0, 0],
                                                           "k4..k6"), ("rational_polynomial", [0.1] * 5, "8 values")])
def test_camera_info_distortion_is_refused_not_cut(model, d, match):
    with pytest.raises(ParameterError, match=match):
        CameraModel.from_camera_info(width=640, height=480, k=[800, 0, 320, 0, 800, 240, 0, 0, 1], d=d,
                                     distortion_model=model)
    ok = CameraModel.from_camera_info(width=640, height=480, k=[800, 0, 320, 0, 800, 240, 0, 0, 1],
                                      d=[0.1, 0, 0, 0, 0, 0, 0, 0], distortion_model="rational_polynomial")
    assert ok.dist == (0.1, 0.0, 0.0, 0.0, 0.0)


def test_a_second_writer_of_one_file_refuses_and_the_first_survives(tmp_path):
    path = tmp_path / "rec.mcap"
    with BagWriter(path) as first:
        first.add_topic("/a", "std_msgs/msg/String")
        with pytest.raises(RecordingError, match="being written by another process"):
            BagWriter(path)
    with BagWriter(path):                  # released on close
        pass
    assert not (tmp_path / "rec.mcap.lock").exists()


def test_missing_directory_is_one_line(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        BagWriter(tmp_path / "no" / "rec.mcap")
