"""The video converter: real BoofCV frames into an MCAP recording with a pinhole CameraInfo."""
from pathlib import Path

import numpy as np

from vps_analysis.bag import open_bag
from vps_analysis.gap.video import video_to_mcap
from vps_centroid.camera import CameraModel

ROOT = Path(__file__).resolve().parents[2]
MOVIE = ROOT / "data" / "boofcv" / "fiducial_circle_regular" / "movie.mp4"


def test_video_to_mcap_keeps_frames_and_pinhole_camera(tmp_path):
    # K as `vps_analysis calibrate` gives it on data/boofcv/circle_regular_calib
    cam = CameraModel(640, 480, 457.14, 454.56, 324.65, 240.04)
    n = video_to_mcap(MOVIE, tmp_path / "v.mcap", cam, max_frames=6)
    assert n == 6
    bag = open_bag(tmp_path / "v.mcap")
    ci = bag.camera_info()
    assert (ci.fx, ci.fy, ci.cx, ci.cy) == (457.14, 454.56, 324.65, 240.04)
    assert not np.any(ci.D)
    frames = list(bag.images())
    assert len(frames) == 6
    assert frames[0].image.shape == (480, 640) and frames[0].image.dtype == np.uint8
    dt = np.diff([f.stamp_ns for f in frames])
    assert np.all(dt == 40_000_000)                 # 25 fps
