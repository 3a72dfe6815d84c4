"""Convert a video file to an MCAP recording with a pinhole CameraInfo (no distortion).

    python -m vps_analysis.gap.video movie.mp4 out.mcap --camera camera.yaml

``camera.yaml`` is what ``vps_analysis calibrate`` writes (camera_calibration_parsers
format); only its K is used: the CameraInfo carries no distortion, on purpose (issue 7:
the gap diagnosis is asked whether the real lens shows). Frames become mono8 images
stamped at the video's frame rate.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml

from vps_centroid.camera import CameraModel
from vps_centroid.errors import RecordingError

from ..bag import BagWriter, camera_info_msg, image_msg

__all__ = ["video_to_mcap", "camera_from_yaml"]


def camera_from_yaml(path, *, distortion: bool = False) -> CameraModel:
    d = yaml.safe_load(Path(path).read_text())
    k = np.asarray(d["camera_matrix"]["data"], dtype=np.float64).reshape(3, 3)
    dist = tuple(d["distortion_coefficients"]["data"]) if distortion else (0.0,) * 5
    return CameraModel(int(d["image_width"]), int(d["image_height"]), k[0, 0], k[1, 1], k[0, 2], k[1, 2], dist)


def video_to_mcap(video, out, camera: CameraModel, *, fps: float | None = None, max_frames: int | None = None) -> int:
    """Write ``video``'s frames (gray) and ``camera`` as CameraInfo to ``out``; returns the frame count."""
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise RecordingError(f"cannot open video {str(video)!r}")
    rate = float(fps or cap.get(cv2.CAP_PROP_FPS) or 25.0)
    n = 0
    with BagWriter(out) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo")
        while max_frames is None or n < max_frames:
            ok, frame = cap.read()
            if not ok:
                break
            g = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
            if (g.shape[1], g.shape[0]) != (camera.width, camera.height):
                raise RecordingError(f"frame {n} is {g.shape[1]}x{g.shape[0]}, camera is {camera.width}x{camera.height}")
            stamp = 1_000_000_000 + int(round(1e9 * n / rate))
            if n % 25 == 0:
                bag.write("/camera/camera_info", stamp, camera_info_msg(camera, stamp))
            bag.write("/camera/image_raw", stamp, image_msg(g, stamp))
            n += 1
    if n == 0:
        raise RecordingError(f"no frames in {str(video)!r}")
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video")
    ap.add_argument("out")
    ap.add_argument("--camera", required=True, help="calibration YAML (K used, distortion dropped)")
    ap.add_argument("--fps", type=float)
    a = ap.parse_args(argv)
    n = video_to_mcap(a.video, a.out, camera_from_yaml(a.camera), fps=a.fps)
    print(f"wrote {n} frames to {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
