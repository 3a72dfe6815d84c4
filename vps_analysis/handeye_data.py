"""Hand-eye data on disk: robot_cal_tools' ``cal_data.yaml`` + ``poses/N.yaml`` layout,
its intrinsics files, and the circle detections that turn each photo into a
:class:`vps_centroid.handeye.View`.

Two detectors, one labelling:

``ours``
    :func:`vps_centroid.extract.extract` + :func:`vps_centroid.identify.identify` (the
    package's centroids; ``threshold`` as ``extract`` takes it);
``opencv``
    ``cv2.findCirclesGrid`` (symmetric grid, OpenCV's SimpleBlobDetector): the detections
    the issue's 6.9 px Tsai figure was measured with.

Both are relabelled by the marker dot (:func:`vps_centroid.handeye.orient_by_marker`) so
ids mean the same physical circle in every photo; the marker itself is left out of the
fit (its larger radius has another tilt bias).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from vps_centroid.camera import CameraModel
from vps_centroid.errors import PoseError, RecordingError
from vps_centroid.extract import extract
from vps_centroid.geometry import Pose
from vps_centroid.handeye import orient_by_marker, pose_from_dict
from vps_centroid.identify import identify
from vps_centroid.image import to_gray

__all__ = ["CalEntry", "DETECTORS", "load_cal_data", "load_intrinsics", "detect", "marker_corner"]

DETECTORS = ("ours", "opencv")


@dataclass(frozen=True)
class CalEntry:
    """One photo of a hand-eye set: its name, image path and the robot's ``base_T_wrist``."""

    name: str
    image_path: Path
    robot_pose: Pose


def _yaml(path: Path):
    try:
        return yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise RecordingError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise RecordingError(f"{str(path)!r} is not valid YAML: {exc}") from None


def load_cal_data(folder) -> list[CalEntry]:
    """Entries of ``folder/cal_data.yaml`` (a list of ``{pose: poses/N.yaml, image: images/N.png}``)
    in numeric order of the image names."""
    folder = Path(folder)
    data = _yaml(folder / "cal_data.yaml")
    if not isinstance(data, list) or not all(isinstance(d, dict) and "pose" in d and "image" in d for d in data):
        raise RecordingError(f"{str(folder / 'cal_data.yaml')!r}: expected a list of {{pose, image}} entries")
    out = []
    for d in data:
        try:
            pose = pose_from_dict(_yaml(folder / d["pose"]))
        except ValueError as exc:
            raise RecordingError(f"{str(folder / d['pose'])!r}: {exc}") from None
        img = folder / d["image"]
        out.append(CalEntry(Path(d["image"]).stem, img, pose))

    def key(e):
        return (0, int(e.name)) if e.name.isdigit() else (1, e.name)
    return sorted(out, key=key)


def load_intrinsics(path, *, width: int, height: int) -> CameraModel:
    """A camera from robot_cal_tools' ``intrinsics: {fx, fy, cx, cy}`` file or a
    camera_calibration_parsers YAML (which also gives distortion)."""
    data = _yaml(Path(path))
    if isinstance(data, dict) and "intrinsics" in data:
        i = data["intrinsics"]
        try:
            return CameraModel(int(width), int(height), float(i["fx"]), float(i["fy"]), float(i["cx"]), float(i["cy"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordingError(f"{str(path)!r}: intrinsics need fx, fy, cx, cy ({exc})") from None
    from vps_centroid.calibrate import read_camera_yaml
    try:
        return read_camera_yaml(path)
    except PoseError as exc:
        raise RecordingError(str(exc)) from None


def marker_corner(target) -> tuple[int, int]:
    """(row, col) of robot_cal_tools' double-size dot in our labelling: the target file's
    first marker (``config/target_robot_cal_tools_10x10.yaml``: row 9, col 0); for a target
    without markers the last row's first column (bottom left when the card is seen front-on
    with row 0 at the top)."""
    if target.markers:
        return (int(target.markers[0].row), int(target.markers[0].col))
    return (target.rows - 1, 0)


def _opencv_detect(gray: np.ndarray, target):
    params = cv2.SimpleBlobDetector_Params()
    params.filterByColor = True
    params.blobColor = 0 if target.polarity == "dark" else 255
    params.minArea, params.maxArea = 25.0, 5000.0
    params.filterByCircularity = False
    params.filterByInertia = False
    params.filterByConvexity = True
    params.minConvexity = 0.95
    det = cv2.SimpleBlobDetector_create(params)
    ok, centres = cv2.findCirclesGrid(gray, (target.cols, target.rows), flags=cv2.CALIB_CB_SYMMETRIC_GRID,
                                      blobDetector=det)
    if not ok or centres is None:
        return None
    xy = centres.reshape(-1, 2).astype(np.float64)
    k = np.arange(len(xy))
    rc = np.stack([k // target.cols, k % target.cols], axis=1)
    return rc, xy


def _marker_by_annulus(gray: np.ndarray, xy: np.ndarray, spacing_px: float, polarity: str) -> int:
    """Index of the circle whose surroundings at 1.5 small radii are still circle-coloured."""
    r = 0.25 * spacing_px * 1.5
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = xy[:, None, :] + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)[None]
    xi = np.clip(np.rint(pts[..., 0]).astype(int), 0, gray.shape[1] - 1)
    yi = np.clip(np.rint(pts[..., 1]).astype(int), 0, gray.shape[0] - 1)
    level = gray[yi, xi].mean(axis=1)
    return int(np.argmin(level) if polarity == "dark" else np.argmax(level))


def _marker_at_corners(gray, rc, xy, target, spacing_px):
    h, _ = cv2.findHomography(rc[:, ::-1].astype(np.float64), xy, 0)
    if h is None:
        return None
    n_r, n_c = target.rows - 1, target.cols - 1
    corners = np.array([[0, 0], [n_c, 0], [0, n_r], [n_c, n_r]], dtype=np.float64)
    pc = cv2.perspectiveTransform(corners.reshape(1, -1, 2), h)[0]
    inside = (pc[:, 0] > 0) & (pc[:, 1] > 0) & (pc[:, 0] < gray.shape[1] - 1) & (pc[:, 1] < gray.shape[0] - 1)
    if not np.any(inside):
        return None
    cand = pc[inside]
    return cand[_marker_by_annulus(gray, cand, spacing_px, target.polarity)]


def detect(image, target, *, detector: str = "ours", threshold="auto", marker_rc=None):
    """Identified raw centroids of one photo of a marked square grid.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
    target : Target
    detector : {"ours", "opencv"}
    threshold : "auto" or float (``ours`` only)
    marker_rc : (row, col) or None
        Where the marker dot belongs (default :func:`marker_corner`).

    Returns
    -------
    (ids (K,) int64, raw_xy (K, 2) float64 px) or a str reason.
    """
    if detector not in DETECTORS:
        raise ValueError(f"detector must be one of {DETECTORS}, got {detector!r}")
    gray = to_gray(image)
    if gray.dtype != np.uint8:
        gray = cv2.convertScaleAbs(gray, alpha=255.0 / max(float(gray.max()), 1.0))
    marker_rc = marker_corner(target) if marker_rc is None else tuple(marker_rc)
    if detector == "opencv":
        got = _opencv_detect(gray, target)
        if got is None:
            return "cv2.findCirclesGrid found no complete grid"
        rc, xy = got
        spacing = float(np.median(np.linalg.norm(np.diff(xy.reshape(target.rows, target.cols, 2), axis=1), axis=2)))
        m = _marker_by_annulus(gray, xy, spacing, target.polarity)
        marker_xy = xy[m]
    else:
        feats = extract(gray, polarity=target.polarity, threshold=threshold)
        if len(feats) == 0:
            return f"no circles: {feats.reason}"
        ident = identify(feats, target, image_size=(gray.shape[1], gray.shape[0]))
        if not ident:
            return f"no identification: {ident.reason}"
        rc = np.stack(np.divmod(ident.ids, target.cols), axis=1)
        xy = np.asarray(ident.image_xy)
        m_feat = int(np.argmax(feats.area))
        marker_xy = feats.xy[m_feat]
        if feats.area[m_feat] < 2.0 * float(np.median(feats.area)):
            # the marker blob was not extracted: look at the grid's four corners in the image
            marker_xy = _marker_at_corners(gray, rc, xy, target, ident.spacing_px)
            if marker_xy is None:
                return "no marker dot (no blob twice the median area, no corner darker at 1.5 radii)"
    try:
        rc2 = orient_by_marker(rc, xy, marker_xy, target, marker_rc)
    except PoseError as exc:
        return str(exc)
    ids = rc2[:, 0] * target.cols + rc2[:, 1]
    keep = ~np.all(np.isclose(xy, np.asarray(marker_xy)[None]), axis=1) & \
        (ids != marker_rc[0] * target.cols + marker_rc[1])
    order = np.argsort(ids[keep])
    return ids[keep][order], xy[keep][order]
