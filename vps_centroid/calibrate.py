"""Camera calibration from circle-grid images with our centroids and tilt compensation.

Per image: :func:`vps_centroid.extract.extract` (``weighted`` by default), then
:func:`vps_centroid.identify.identify` (which accepts partial views and ignores
spurious blobs, where OpenCV's ``findCirclesGrid`` needs the whole grid). Then:

1. ``cv2.calibrateCameraExtended`` on the raw centroids (plumb_bob; k3 fixed at 0
   unless asked for);
2. from the calibration's K, D and per-view poses, each circle's systematic offset
   between its blob centroid and the raw image of its centre (perspective tilt in the
   ideal image and the distorted-blob term, :mod:`vps_centroid.tilt`) is predicted and
   subtracted from the measurements; calibrate again from the previous intrinsics;
   repeat until fx, fy, cx, cy change by less than 1e-6 px (typically 3-5 rounds);
3. a view whose residual RMS is far above the others (5 x the median and > 1 px) is
   dropped, with that reason, and the calibration redone.

Parameter uncertainties are OpenCV's ``stdDeviationsIntrinsics`` (from the Jacobian and
the residual variance).

References
----------
Seed paper section 2 items 2-3 (tilt and camera geometry errors are compensable by
calibration); Z. Zhang, "A flexible new technique for camera calibration", IEEE PAMI
22(11), 2000; J. Heikkila, "Geometric camera calibration using circular control
points", IEEE PAMI 22(10), 2000 (the same bias correction).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from .camera import CameraModel
from .errors import ParameterError, PoseError
from .extract import ESTIMATORS, ExtractOptions, extract
from .geometry import Pose
from .identify import identify
from .image import to_gray
from .target import Target
from .tilt import distort_ideal_px, distortion_bias_px, tilt_bias_px

__all__ = ["CalibrationOptions", "ImageCalibration", "CalibrationResult", "calibrate", "camera_yaml",
           "write_camera_yaml", "read_camera_yaml", "centroid_offsets_px"]

_PARAM_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


@dataclass(frozen=True)
class CalibrationOptions:
    """How to calibrate.

    Attributes
    ----------
    estimator : {"binary", "weighted", "ellipse"}
    polarity : {"bright", "dark", "auto"} or None
        None: the target's.
    compensate : bool
        Remove tilt and distorted-blob offsets (step 2 of the module docstring).
    fix_k3 : bool
        Keep k3 = 0 (few images rarely determine it).
    max_rounds : int
        Compensation rounds.
    min_features : int
        Fewest identified circles for an image to be used (>= 6).
    outlier_factor : float
        A view with residual RMS above this times the median (and above 1 px) is dropped.
    """

    estimator: str = "weighted"
    polarity: str | None = None
    compensate: bool = True
    fix_k3: bool = True
    max_rounds: int = 8
    min_features: int = 10
    outlier_factor: float = 5.0

    def __post_init__(self):
        if self.estimator not in ESTIMATORS:
            raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.polarity not in (None, "bright", "dark", "auto"):
            raise ParameterError(f"polarity must be bright, dark, auto or None, got {self.polarity!r}")
        if not (isinstance(self.max_rounds, int) and 1 <= self.max_rounds <= 50):
            raise ParameterError(f"max_rounds must be in [1, 50], got {self.max_rounds!r}")
        if not (isinstance(self.min_features, int) and self.min_features >= 6):
            raise ParameterError(f"min_features must be a whole number >= 6, got {self.min_features!r}")
        if not self.outlier_factor > 1:
            raise ParameterError(f"outlier_factor must be > 1, got {self.outlier_factor!r}")


@dataclass(frozen=True)
class ImageCalibration:
    """One image's part in a calibration.

    Attributes
    ----------
    name : str
    used : bool
    reason : str or None
        Why the image was not used.
    features : int
        Circles identified.
    rms_px : float
        Residual RMS of this view in the final calibration (NaN if not used).
    pose : Pose or None
        Target in the camera frame for this view.
    """

    name: str
    used: bool
    reason: str | None
    features: int
    rms_px: float = float("nan")
    pose: Pose | None = None

    def to_dict(self) -> dict:
        return {"path": self.name, "used": self.used, "reason": self.reason, "features": self.features,
                "rms_px": self.rms_px}


@dataclass(frozen=True)
class CalibrationResult:
    """Intrinsics and distortion with their uncertainties.

    Attributes
    ----------
    camera : CameraModel or None
    rms_px : float
        Overall residual RMS (OpenCV's definition: sqrt(sum |r|^2 / n points)).
    images : tuple of ImageCalibration
    std : dict
        One-sigma uncertainty of fx, fy, cx, cy (px), k1, k2, p1, p2, k3.
    rounds : int
        Compensation rounds done.
    reason : str or None
        Why there is no calibration.
    """

    camera: CameraModel | None
    rms_px: float
    images: tuple
    std: dict = field(default_factory=dict)
    rounds: int = 0
    reason: str | None = None

    def __bool__(self) -> bool:
        return self.camera is not None

    @property
    def images_used(self) -> int:
        return sum(1 for im in self.images if im.used)

    def to_dict(self) -> dict:
        cam = self.camera
        return {"images_used": self.images_used, "images": [im.to_dict() for im in self.images],
                "rms_px": self.rms_px, "rounds": self.rounds, "reason": self.reason,
                "camera": None if cam is None else {
                    "width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx,
                    "cy": cam.cy, "distortion_model": "plumb_bob", "d": list(cam.dist)},
                "std": self.std}


def centroid_offsets_px(camera: CameraModel, pose: Pose, target: Target, ids) -> np.ndarray:
    """(K, 2) raw-image offset of each circle's blob centroid from the raw image of its
    centre (tilt in the ideal image plus the distorted-blob term)."""
    p = target.points()[np.asarray(ids, dtype=np.int64)]
    xc = pose.apply(p)
    ideal = np.stack([camera.fx * xc[:, 0] / xc[:, 2] + camera.cx, camera.fy * xc[:, 1] / xc[:, 2] + camera.cy],
                     axis=1)
    b_t = tilt_bias_px(camera, pose, p, target.radius_m)
    b_d = distortion_bias_px(camera, pose, p, target.radius_m)
    return distort_ideal_px(camera, ideal + b_t) + b_d - distort_ideal_px(camera, ideal)


def _run_opencv(obj, img, size, k0, d0, flags):
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    out = cv2.calibrateCameraExtended(obj, img, size, k0, d0, flags=flags, criteria=crit)
    rms, k, d, rvecs, tvecs, std_in, _std_ex, per_view = out
    return float(rms), k, d.reshape(-1), rvecs, tvecs, std_in.reshape(-1), per_view.reshape(-1)


def calibrate(images, target: Target, options: CalibrationOptions | None = None, *, names=None) -> CalibrationResult:
    """Calibrate a camera from images of a circle grid.

    Parameters
    ----------
    images : sequence of (H, W) or (H, W, 3) arrays
        All of one size; images of another size than the first are not used (reason given).
    target : Target
    options : CalibrationOptions, optional
    names : sequence of str, optional
        Labels for the per-image results (file paths).

    Returns
    -------
    CalibrationResult
        Falsy with ``reason`` when fewer than 3 images are usable.

    References
    ----------
    Zhang (2000); Heikkila (2000); seed paper section 2.
    """
    opts = options or CalibrationOptions()
    names = [f"image {k}" for k in range(len(images))] if names is None else [str(n) for n in names]
    if len(names) != len(images):
        raise ParameterError(f"{len(images)} images but {len(names)} names")
    polarity = opts.polarity or target.polarity
    ex = ExtractOptions(estimator=opts.estimator, polarity=polarity)
    size = None
    records = []            # (name, ids, xy) or (name, None, reason)
    for name, image in zip(names, images):
        gray = to_gray(image)
        h, w = gray.shape
        if size is None:
            size = (w, h)
        if (w, h) != size:
            records.append((name, None, f"image size {w}x{h} differs from the first image's "
                                        f"{size[0]}x{size[1]}", 0))
            continue
        feats = extract(gray, ex)
        if not len(feats):
            records.append((name, None, f"no circles found: {feats.reason}", 0))
            continue
        ident = identify(feats, target, image_size=size)
        if not ident:
            records.append((name, None, f"target not identified: {ident.reason}", 0))
            continue
        if len(ident) < opts.min_features:
            records.append((name, None, f"only {len(ident)} circles identified (need {opts.min_features})",
                            len(ident)))
            continue
        records.append((name, ident.ids, ident.image_xy, len(ident)))
    usable = [r for r in records if r[1] is not None]
    if len(usable) < 3:
        imgs = tuple(ImageCalibration(r[0], False, r[2] if r[1] is None else "too few usable images", r[3])
                     for r in records)
        return CalibrationResult(None, float("nan"), imgs,
                                 reason=f"only {len(usable)} usable images, need at least 3")
    flags = cv2.CALIB_FIX_K3 if opts.fix_k3 else 0
    dropped: dict = {}
    while True:
        use = [r for r in usable if r[0] not in dropped]
        if len(use) < 3:
            break
        obj = [target.points()[r[1]].astype(np.float32).reshape(-1, 1, 3) for r in use]
        meas = [np.asarray(r[2], np.float64) for r in use]
        img = [m.astype(np.float32).reshape(-1, 1, 2) for m in meas]
        try:
            rms, k, d, rvecs, tvecs, std_in, per_view = _run_opencv(obj, img, size, None, None, flags)
        except cv2.error as exc:
            return CalibrationResult(None, float("nan"), tuple(
                ImageCalibration(r[0], False, "calibration failed", r[3]) for r in records),
                reason=f"OpenCV calibration failed: {str(exc).strip().splitlines()[-1]}")
        rounds = 0
        if opts.compensate:
            for rounds in range(1, opts.max_rounds + 1):  # noqa: B007 (reported after the loop)
                cam = CameraModel(size[0], size[1], k[0, 0], k[1, 1], k[0, 2], k[1, 2], tuple(d[:5]))
                corr = []
                for m, r, rv, tv in zip(meas, use, rvecs, tvecs):
                    off = centroid_offsets_px(cam, Pose.from_rvec_tvec(rv, tv), target, r[1])
                    corr.append((m - off).astype(np.float32).reshape(-1, 1, 2))
                prev = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
                rms, k, d, rvecs, tvecs, std_in, per_view = _run_opencv(
                    obj, corr, size, k.copy(), d.copy().reshape(1, -1), flags | cv2.CALIB_USE_INTRINSIC_GUESS)
                if np.max(np.abs(np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]]) - prev)) < 1e-6:
                    break
        med = float(np.median(per_view))
        bad = [(r[0], float(e)) for r, e in zip(use, per_view) if e > opts.outlier_factor * med and e > 1.0]
        if not bad:
            break
        for name, e in bad:
            dropped[name] = f"residual RMS {e:.2f} px is over {opts.outlier_factor:g} x the median {med:.3f} px"
    use = [r for r in usable if r[0] not in dropped]
    if len(use) < 3:
        imgs = tuple(ImageCalibration(r[0], False, dropped.get(r[0], r[2] if r[1] is None else
                                                               "too few usable images"), r[3]) for r in records)
        return CalibrationResult(None, float("nan"), imgs, reason=f"only {len(use)} consistent images, need 3")
    cam = CameraModel(size[0], size[1], float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]),
                      tuple(float(v) for v in d[:5]))
    per = {r[0]: (float(e), Pose.from_rvec_tvec(rv, tv)) for r, e, rv, tv in zip(use, per_view, rvecs, tvecs)}
    imgs = []
    for r in records:
        if r[0] in per:
            imgs.append(ImageCalibration(r[0], True, None, r[3], per[r[0]][0], per[r[0]][1]))
        elif r[0] in dropped:
            imgs.append(ImageCalibration(r[0], False, dropped[r[0]], r[3]))
        else:
            imgs.append(ImageCalibration(r[0], False, r[2], r[3]))
    std = {n: float(v) for n, v in zip(_PARAM_NAMES, std_in[:9])}
    return CalibrationResult(cam, float(rms), tuple(imgs), std, rounds)


def camera_yaml(camera: CameraModel, *, camera_name: str = "camera") -> str:
    """camera_calibration_parsers YAML (what ROS camera drivers load) for a camera.

    The projection matrix is ``[K | 0]`` (monocular, no rectification)."""
    k = camera.K
    data = {
        "image_width": int(camera.width), "image_height": int(camera.height), "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in k.ravel()]},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [float(v) for v in camera.D[:5]]},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).ravel()]},
        "projection_matrix": {"rows": 3, "cols": 4,
                              "data": [float(v) for v in np.c_[k, np.zeros(3)].ravel()]},
    }
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def write_camera_yaml(path, camera: CameraModel, *, camera_name: str = "camera") -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(camera_yaml(camera, camera_name=camera_name))


def read_camera_yaml(path) -> CameraModel:
    """CameraModel from a camera_calibration_parsers YAML file; PoseError names the fault."""
    try:
        data = yaml.safe_load(Path(path).read_text())
        k = data["camera_matrix"]["data"]
        d = data.get("distortion_coefficients", {}).get("data", [])
        return CameraModel.from_camera_info(width=int(data["image_width"]), height=int(data["image_height"]),
                                            k=k, d=d, distortion_model=data.get("distortion_model", "plumb_bob"))
    except OSError as exc:
        raise PoseError(f"cannot read camera file {str(path)!r}: {exc.strerror or exc}") from None
    except (KeyError, TypeError, ValueError, yaml.YAMLError) as exc:
        raise PoseError(f"camera file {str(path)!r} is not a camera_calibration_parsers YAML: {exc}") from None
