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
   dropped, with that reason, and the calibration redone;
4. a partial view whose labelling is ambiguous on its own is judged by this calibration
   (each placement's pose fitted with its intrinsics: its residual, and the circles it
   predicts inside the image but were not found; see :func:`calibrate`) and the
   calibration redone with it;
5. a sanity check: refused (falsy result, ``reason`` in words) when the RMS is above
   ``max_rms_px`` (1 px), fx / fy is outside [0.8, 1.25] or the principal point lies
   outside the image, which is what a target file that does not describe the target gives
   (measured: a rectangular 24 x 28 file on BoofCV's hexagonal photos, RMS 5.9 px, fy/fx 43);
   warnings when the views do not pin down f and c (all within 15 deg of front-on, all
   tilted about one axis, fx uncertain by > 0.5 %) or cover under 35 % of the image.

Distortion: ``plumb_bob`` (k1, k2, p1, p2, k3; k3 fixed at 0 by default) or OpenCV's
``rational_polynomial`` (k1-k6, ``CALIB_RATIONAL_MODEL``); ``fix_tangential`` fixes p1, p2
(``CALIB_ZERO_TANGENT_DIST``).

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
           "write_camera_yaml", "read_camera_yaml", "centroid_offsets_px", "coverage_fraction", "border_violations",
           "MODELS"]

_PARAM_NAMES = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")


MODELS = ("plumb_bob", "rational_polynomial")


@dataclass(frozen=True)
class CalibrationOptions:
    """How to calibrate.

    Attributes
    ----------
    estimator : {"binary", "weighted", "ellipse"}
    polarity : {"bright", "dark", "auto"} or None
        None: the target's.
    threshold : "auto" or float
        Extraction threshold (:class:`~vps_centroid.extract.ExtractOptions`).
    compensate : bool
        Remove tilt and distorted-blob offsets (step 2 of the module docstring).
    model : {"plumb_bob", "rational_polynomial"}
        Distortion model: k1, k2, p1, p2, k3, or OpenCV's rational model (k4, k5, k6 too).
    fix_k3 : bool
        Keep k3 = 0 (few images rarely determine it).
    fix_tangential : bool
        Keep p1 = p2 = 0.
    max_rounds : int
        Compensation rounds.
    min_features : int
        Fewest identified circles for an image to be used (>= 6).
    outlier_factor : float
        A view with residual RMS above this times the median (and above 1 px) is dropped.
    max_rms_px : float
        A calibration whose residual RMS is above this is refused (the target file does not
        describe the target, or the identification is wrong).
    """

    estimator: str = "weighted"
    polarity: str | None = None
    compensate: bool = True
    fix_k3: bool = True
    max_rounds: int = 8
    min_features: int = 10
    outlier_factor: float = 5.0
    threshold: object = "auto"
    model: str = "plumb_bob"
    fix_tangential: bool = False
    max_rms_px: float = 1.0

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
        if self.model not in MODELS:
            raise ParameterError(f"model must be one of {MODELS}, got {self.model!r}")
        if not (isinstance(self.max_rms_px, (int, float)) and self.max_rms_px > 0):
            raise ParameterError(f"max_rms_px must be > 0, got {self.max_rms_px!r}")
        ExtractOptions(threshold=self.threshold)            # validates the threshold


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
    resolved_by : str
        How its labelling was chosen (:class:`~vps_centroid.identify.Identification`), or
        for an ambiguous partial view ``calibration`` (placed by the other views'
        calibration: the others leave a far larger residual), ``calibrated border`` (the
        placements are symmetric, and all but one predict, through the other views'
        calibration, circles inside the image that were not found: see
        :func:`border_violations`) or ``any placement`` (the placements are symmetric: same residual,
        same intrinsics; the pose is known up to the symmetry).
    image_xy : (K, 2) float64, px, or None
        The measured centroids used (raw image pixels; after compensation).
    residual_px : (K, 2) float64, px, or None
        Reprojection minus measurement, per circle.
    """

    name: str
    used: bool
    reason: str | None
    features: int
    rms_px: float = float("nan")
    pose: Pose | None = None
    resolved_by: str = ""
    image_xy: np.ndarray | None = None
    residual_px: np.ndarray | None = None

    def to_dict(self) -> dict:
        out = {"path": self.name, "used": self.used, "reason": self.reason, "features": self.features,
               "rms_px": self.rms_px}
        if self.used:
            out["resolved_by"] = self.resolved_by
        return out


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
        One-sigma uncertainty of fx, fy, cx, cy (px), k1, k2, p1, p2, k3 (and k4-k6).
    rounds : int
        Compensation rounds done.
    reason : str or None
        Why there is no calibration, or why it is refused (then ``camera`` still holds
        what the fit gave, for inspection, and the result is falsy).
    model : str
        Distortion model.
    warnings : tuple of str
        The calibration stands but is weak: what views to add.
    coverage : float
        Fraction of the image (cells of a 16 x 12 grid) that holds at least one point.
    refused : bool
        The sanity check refused the fit (``reason`` says why).
    """

    camera: CameraModel | None
    rms_px: float
    images: tuple
    std: dict = field(default_factory=dict)
    rounds: int = 0
    reason: str | None = None
    model: str = "plumb_bob"
    warnings: tuple = ()
    coverage: float = float("nan")
    refused: bool = False

    def __bool__(self) -> bool:
        return self.camera is not None and not self.refused

    @property
    def images_used(self) -> int:
        return sum(1 for im in self.images if im.used)

    def to_dict(self) -> dict:
        cam = self.camera
        return {"images_used": self.images_used, "images": [im.to_dict() for im in self.images],
                "rms_px": self.rms_px, "rounds": self.rounds, "reason": self.reason,
                "refused": self.refused, "warnings": list(self.warnings), "coverage": self.coverage,
                "camera": None if cam is None else {
                    "width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx,
                    "cy": cam.cy, "distortion_model": self.model, "d": list(cam.dist)},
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


def _flags(opts: CalibrationOptions) -> int:
    flags = cv2.CALIB_RATIONAL_MODEL if opts.model == "rational_polynomial" else 0
    if opts.fix_k3:
        flags |= cv2.CALIB_FIX_K3
    if opts.fix_tangential:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    return flags


def _n_dist(opts: CalibrationOptions) -> int:
    return 8 if opts.model == "rational_polynomial" else 5


def _fit(use: list, target: Target, size, opts: CalibrationOptions):
    """One calibration with compensation rounds of the views ``use`` (records). Returns a
    dict of the OpenCV outputs and the measurements used, or raises cv2.error."""
    flags = _flags(opts)
    nd = _n_dist(opts)
    obj = [target.points()[r[1]].astype(np.float32).reshape(-1, 1, 3) for r in use]
    meas = [np.asarray(r[2], np.float64) for r in use]
    img = [m.astype(np.float32).reshape(-1, 1, 2) for m in meas]
    rms, k, d, rvecs, tvecs, std_in, per_view = _run_opencv(obj, img, size, None, None, flags)
    rounds = 0
    if opts.compensate:
        for rounds in range(1, opts.max_rounds + 1):  # noqa: B007 (reported after the loop)
            cam = CameraModel(size[0], size[1], k[0, 0], k[1, 1], k[0, 2], k[1, 2], tuple(d[:nd]))
            corr = []
            for m, r, rv, tv in zip(meas, use, rvecs, tvecs):
                off = centroid_offsets_px(cam, Pose.from_rvec_tvec(rv, tv), target, r[1])
                corr.append((m - off).astype(np.float32).reshape(-1, 1, 2))
            prev = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]])
            rms, k, d, rvecs, tvecs, std_in, per_view = _run_opencv(
                obj, corr, size, k.copy(), d.copy().reshape(1, -1), flags | cv2.CALIB_USE_INTRINSIC_GUESS)
            img = corr
            if np.max(np.abs(np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2]]) - prev)) < 1e-6:
                break
    return {"rms": rms, "k": k, "d": d[:nd], "rvecs": rvecs, "tvecs": tvecs, "std": std_in,
            "per_view": per_view, "rounds": rounds, "obj": obj, "img": img}


def _view_rms(obj: np.ndarray, xy: np.ndarray, k: np.ndarray, d: np.ndarray) -> float:
    """Residual RMS (px) of one view's best pose under fixed intrinsics."""
    ok, rv, tv = cv2.solvePnP(obj.astype(np.float64), xy.astype(np.float64), k, d, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return float("inf")
    proj = cv2.projectPoints(obj.astype(np.float64), rv, tv, k, d)[0].reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum((proj - xy) ** 2, axis=1))))


def _view_pose(obj: np.ndarray, xy: np.ndarray, k: np.ndarray, d: np.ndarray):
    """(rvec, tvec, residual RMS px) of one view's best pose under fixed intrinsics, or None."""
    obj = obj.astype(np.float64)
    xy = xy.astype(np.float64).reshape(-1, 1, 2)
    try:
        ok, rv, tv = cv2.solvePnP(obj, xy, k, d, flags=cv2.SOLVEPNP_IPPE)
        if ok:
            ok, rv, tv = cv2.solvePnP(obj, xy, k, d, rv, tv, True, cv2.SOLVEPNP_ITERATIVE)
        else:
            ok, rv, tv = cv2.solvePnP(obj, xy, k, d, flags=cv2.SOLVEPNP_ITERATIVE)
    except cv2.error:
        return None
    if not ok:
        return None
    proj = cv2.projectPoints(obj, rv, tv, k, d)[0].reshape(-1, 2)
    return rv, tv, float(np.sqrt(np.mean(np.sum((proj - xy.reshape(-1, 2)) ** 2, axis=1))))


#: a missing circle counts against a placement when its whole projected disc lies this many
#: px (plus half its radius) inside the image: there, ``extract`` (which drops only blobs
#: touching the border) would have found it
BORDER_MARGIN_PX = 2.0


def border_violations(target: Target, ids, xy, k, d, size, *, margin_px: float = BORDER_MARGIN_PX):
    """Circles of ``target`` that a placement does not see but predicts fully inside the image.

    The placement (``ids`` of the seen circles at image positions ``xy``) is posed with the
    calibrated intrinsics ``k``, ``d``; every feature circle not in ``ids`` is projected,
    with four points of its rim, through the lens. One whose disc lies more than
    ``margin_px`` + half its projected radius inside the ``size`` = (width, height) image,
    in front of the camera, should have been found: the image border cannot hide it. This
    is :func:`vps_centroid.identify.identify`'s border rule (its step 3) with the
    calibrated projection in place of the seen circles' homography, so the prediction is
    exact to the calibration's residual, and the margin can shrink from one grid spacing
    to the circle itself.

    Returns
    -------
    (count, rms) : (int, float)
        ``count`` violations (``inf`` and ``inf`` when no pose fits), ``rms`` the
        placement's residual (px).
    """
    ids = np.asarray(ids, np.int64)
    pts = target.points()
    fit = _view_pose(pts[ids], np.asarray(xy, np.float64), k, d)
    if fit is None:
        return float("inf"), float("inf")
    rv, tv, rms = fit
    miss = np.setdiff1d(target.feature_ids, ids)
    if not len(miss):
        return 0, rms
    rad = target.radii_m()[miss, 0]
    centre = pts[miss].astype(np.float64)
    rim = [centre + np.c_[dx * rad, dy * rad, np.zeros(len(miss))] for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    rot, _ = cv2.Rodrigues(rv)
    z = (centre @ rot.T + tv.reshape(1, 3))[:, 2]
    c_px = cv2.projectPoints(centre, rv, tv, k, d)[0].reshape(-1, 2)
    r_px = np.max([np.linalg.norm(cv2.projectPoints(r, rv, tv, k, d)[0].reshape(-1, 2) - c_px, axis=1)
                   for r in rim], axis=0)
    m = r_px * 1.5 + margin_px
    w, h = size
    inside = ((z > 0) & (c_px[:, 0] - m > 0) & (c_px[:, 0] + m < w - 1)
              & (c_px[:, 1] - m > 0) & (c_px[:, 1] + m < h - 1))
    return int(inside.sum()), rms


def coverage_fraction(points_xy, size, cells=(16, 12)) -> float:
    """Fraction of the image's cells (``cells`` = (across, down)) holding at least one point."""
    w, h = size
    pts = np.concatenate([np.asarray(p, np.float64).reshape(-1, 2) for p in points_xy]) if len(points_xy) \
        else np.zeros((0, 2))
    if not len(pts):
        return 0.0
    cx = np.clip((pts[:, 0] + 0.5) / w * cells[0], 0, cells[0] - 1).astype(int)
    cy = np.clip((pts[:, 1] + 0.5) / h * cells[1], 0, cells[1] - 1).astype(int)
    return len(set(zip(cx.tolist(), cy.tolist()))) / float(cells[0] * cells[1])


def _tilt_hint(use: list, target: Target, size) -> str:
    """When every view is near front-on (tilt from a pose with a nominal camera: f = image
    width, c = the image centre), the words that say so; else ''."""
    w, h = size
    k = np.array([[w, 0, (w - 1) / 2], [0, w, (h - 1) / 2], [0, 0, 1]], np.float64)
    tilts = []
    for r in use:
        ok, rv, _ = cv2.solvePnP(target.points()[r[1]], np.asarray(r[2], np.float64), k, None)
        if ok:
            tilts.append(float(np.degrees(np.arccos(min(1.0, abs(cv2.Rodrigues(rv)[0][2, 2]))))))
    if tilts and max(tilts) < 15.0:
        return (f"; every view is within about {max(tilts):.0f} deg of front-on: the poses do not pin down f "
                "or c; add views with the target tilted 30-50 deg about the image's horizontal and vertical axes")
    return ""


def _sanity(cam: CameraModel, rms: float, std: dict, poses: list, coverage: float, opts: CalibrationOptions):
    """(refusal or None, warnings): is this calibration plausible, and is it well posed?"""
    w, h = cam.width, cam.height
    ratio = cam.fx / cam.fy
    if not rms <= opts.max_rms_px:
        return (f"RMS {rms:.1f} px (limit {opts.max_rms_px:g}): the target file probably does not describe "
                "this target: rows, cols or grid type"), ()
    if not 0.8 <= ratio <= 1.25:
        return (f"fx / fy = {ratio:.2f} (fx {cam.fx:.0f}, fy {cam.fy:.0f} px): no camera has pixels this far "
                "from square; the target file probably does not describe this target: rows, cols or grid "
                "type"), ()
    if not (0 <= cam.cx < w and 0 <= cam.cy < h):
        return (f"principal point ({cam.cx:.0f}, {cam.cy:.0f}) px lies outside the {w}x{h} image: the views do "
                "not determine the intrinsics (or the target file is wrong)"), ()
    warn = []
    tilts = []
    axes = []
    for pose in poses:
        n = pose.rotation[:, 2]                      # target normal in the camera frame
        tilts.append(float(np.degrees(np.arccos(min(1.0, abs(n[2]))))))
        axes.append(np.array([-n[1], n[0]]))         # image direction the target is tilted about
    tmax = max(tilts) if tilts else 0.0
    rel_f = std.get("fx", np.nan) / cam.fx
    if tmax < 15.0:
        warn.append(f"every view is within {tmax:.0f} deg of front-on: the poses do not pin down f (fx +- "
                    f"{std.get('fx', np.nan):.1f} px) or c; add views with the target tilted 30-50 deg about "
                    "the image's horizontal and vertical axes")
    else:
        big = [a / np.linalg.norm(a) for a, t in zip(axes, tilts) if t >= 15.0 and np.linalg.norm(a) > 0]
        spread = max((abs(float(a[0] * b[1] - a[1] * b[0])) for a in big for b in big), default=0.0)
        if spread < 0.5:
            warn.append("every tilted view is tilted about the same image axis: f and c are coupled; add "
                        "views tilted 30-50 deg about the other axis")
    if np.isfinite(rel_f) and rel_f > 0.005 and tmax >= 15.0:
        warn.append(f"ill-conditioned intrinsics: fx +- {std['fx']:.1f} px ({100 * rel_f:.1f} %), cx +- "
                    f"{std.get('cx', np.nan):.1f}, cy +- {std.get('cy', np.nan):.1f} px; add tilted views "
                    "(30-50 deg, about both axes) and views nearer the camera")
    if coverage < 0.35:
        warn.append(f"the points cover {100 * coverage:.0f} % of the image: distortion is extrapolated "
                    "outside them; add views with the target near the corners and edges")
    return None, tuple(warn)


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
        Falsy with ``reason`` when fewer than 3 images are usable or the sanity check
        refuses the fit; ``warnings`` when it stands but the views are weak.

    Notes
    -----
    A partial view whose labelling is ambiguous on its own (several placements fit the
    visible circles equally) is judged by the calibration of the other views: each
    placement's pose is fitted with those intrinsics. One whose residual is under a quarter
    of the next best's (and under 3 x the median view's, at least 1 px) is used
    (``resolved_by = "calibration"``). Placements that differ by a symmetry of the grid (a
    shift by whole rows, a half turn) are a rigid motion of the target in its own plane:
    they leave exactly the same residual and the same intrinsics. Among them the image
    border decides: each placement is posed with the calibration and the target's circles
    it does not see are projected through the lens; a placement that predicts one fully
    inside the image (where ``extract`` would have found it) is contradicted
    (:func:`border_violations`). One placement left uncontradicted is used
    (``resolved_by = "calibrated border"``). This is identify's own border rule with an
    exact projection: identify extrapolates the seen circles' homography and so keeps one
    grid spacing of margin. If none or several are contradicted alike, the view is used
    with the first (``resolved_by = "any placement"``; its pose is then known only up to
    that motion: nothing in the image tells the placements apart).

    References
    ----------
    Zhang (2000); Heikkila (2000); seed paper section 2.
    """
    opts = options or CalibrationOptions()
    names = [f"image {k}" for k in range(len(images))] if names is None else [str(n) for n in names]
    if len(names) != len(images):
        raise ParameterError(f"{len(images)} images but {len(names)} names")
    polarity = opts.polarity or target.polarity
    ex = ExtractOptions(estimator=opts.estimator, polarity=polarity, threshold=opts.threshold)
    size = None
    records = []            # (name, ids, xy, features, resolved_by) or (name, None, reason, features, alternatives)
    for name, image in zip(names, images):
        gray = to_gray(image)
        h, w = gray.shape
        if size is None:
            size = (w, h)
        if (w, h) != size:
            records.append((name, None, f"image size {w}x{h} differs from the first image's "
                                        f"{size[0]}x{size[1]}", 0, ()))
            continue
        feats = extract(gray, ex)
        if not len(feats):
            records.append((name, None, f"no circles found: {feats.reason}", 0, ()))
            continue
        ident = identify(feats, target, image_size=size)
        if not ident:
            alts = tuple((ids, feats.xy[fi]) for ids, fi in ident.alternatives
                         if len(ids) >= opts.min_features)
            records.append((name, None, f"target not identified: {ident.reason}", 0, alts))
            continue
        if len(ident) < opts.min_features:
            records.append((name, None, f"only {len(ident)} circles identified (need {opts.min_features})",
                            len(ident), ()))
            continue
        records.append((name, ident.ids, ident.image_xy, len(ident), ident.resolved_by))
    usable = [r for r in records if r[1] is not None]
    if len(usable) < 3:
        imgs = tuple(ImageCalibration(r[0], False, r[2] if r[1] is None else "too few usable images", r[3])
                     for r in records)
        return CalibrationResult(None, float("nan"), imgs, model=opts.model,
                                 reason=f"only {len(usable)} usable images, need at least 3")
    resolved_by = {r[0]: r[4] for r in usable}
    dropped: dict = {}
    placed = False
    while True:
        use = [r for r in usable if r[0] not in dropped]
        if len(use) < 3:
            break
        try:
            fit = _fit(use, target, size, opts)
        except cv2.error as exc:
            return CalibrationResult(None, float("nan"), tuple(
                ImageCalibration(r[0], False, "calibration failed", r[3]) for r in records), model=opts.model,
                reason=f"OpenCV calibration failed: {str(exc).strip().splitlines()[-1]}{_tilt_hint(use, target, size)}")
        per_view = fit["per_view"]
        med = float(np.median(per_view))
        bad = [(r[0], float(e)) for r, e in zip(use, per_view) if e > opts.outlier_factor * med and e > 1.0]
        if bad:
            for name, e in bad:
                dropped[name] = f"residual RMS {e:.2f} px is over {opts.outlier_factor:g} x the median {med:.3f} px"
            continue
        if placed:
            break
        placed = True
        # ambiguous partial views: the other views' calibration tells the placements apart
        added = False
        limit = max(3.0 * med, 1.0)
        for n, r in enumerate(records):
            if r[1] is not None or len(r[4]) < 2:
                continue
            scores = sorted((_view_rms(target.points()[ids], xy, fit["k"], fit["d"]), k)
                            for k, (ids, xy) in enumerate(r[4]))
            best, second = scores[0], scores[1]
            if not best[0] < limit:
                continue
            if best[0] < 0.25 * second[0]:
                how = "calibration"
            elif second[0] <= best[0] * 1.01 + 1e-9:
                # placements that differ by a symmetry of the grid are a rigid motion of the
                # target in its own plane: the same residual, the same intrinsics. The image
                # border tells them apart when one predicts circles inside the image that were
                # not found (projected with the calibration: exact, so the margin is the circle)
                tied = [k for e, k in scores if e <= best[0] * 1.01 + 1e-9]
                viol = {k: border_violations(target, r[4][k][0], r[4][k][1], fit["k"], fit["d"], size)[0]
                        for k in tied}
                vmin = min(viol.values())
                fewest = [k for k in tied if viol[k] == vmin]
                if len(fewest) == 1:
                    how, best = "calibrated border", (best[0], fewest[0])
                else:
                    # no placement is contradicted: the view counts fully for the
                    # intrinsics, its pose is known up to that motion
                    how = "any placement"
            else:
                continue
            ids, xy = r[4][best[1]]
            records[n] = (r[0], ids, xy, len(ids), how)
            resolved_by[r[0]] = how
            usable.append(records[n])
            added = True
        if not added:
            break
    use = [r for r in usable if r[0] not in dropped]
    if len(use) < 3:
        imgs = tuple(ImageCalibration(r[0], False, dropped.get(r[0], r[2] if r[1] is None else
                                                               "too few usable images"), r[3]) for r in records)
        return CalibrationResult(None, float("nan"), imgs, model=opts.model,
                                 reason=f"only {len(use)} consistent images, need 3")
    k, d, rms = fit["k"], fit["d"], fit["rms"]
    cam = CameraModel(size[0], size[1], float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]),
                      tuple(float(v) for v in d))
    per = {}
    for r, e, rv, tv, ob, im in zip(use, fit["per_view"], fit["rvecs"], fit["tvecs"], fit["obj"], fit["img"]):
        xy = np.asarray(im, np.float64).reshape(-1, 2)
        proj = cv2.projectPoints(np.asarray(ob, np.float64), rv, tv, k, d)[0].reshape(-1, 2)
        per[r[0]] = (float(e), Pose.from_rvec_tvec(rv, tv), xy, proj - xy, r[3])
    imgs = []
    for r in records:
        if r[0] in per:
            e, pose, xy, res, nf = per[r[0]]
            imgs.append(ImageCalibration(r[0], True, None, nf, e, pose, resolved_by.get(r[0], ""), xy, res))
        elif r[0] in dropped:
            imgs.append(ImageCalibration(r[0], False, dropped[r[0]], r[3]))
        else:
            imgs.append(ImageCalibration(r[0], False, r[2], r[3]))
    names_std = _PARAM_NAMES + (("k4", "k5", "k6") if opts.model == "rational_polynomial" else ())
    std = {n: float(v) for n, v in zip(names_std, fit["std"][: len(names_std)])}
    cover = coverage_fraction([v[2] for v in per.values()], size)
    refusal, warns = _sanity(cam, float(rms), std, [v[1] for v in per.values()], cover, opts)
    return CalibrationResult(cam, float(rms), tuple(imgs), std, fit["rounds"], refusal, opts.model, warns, cover,
                             refusal is not None)


def camera_yaml(camera: CameraModel, *, camera_name: str = "camera") -> str:
    """camera_calibration_parsers YAML (what ROS camera drivers load) for a camera
    (``plumb_bob``, or ``rational_polynomial`` for 8 coefficients).

    The projection matrix is ``[K | 0]`` (monocular, no rectification)."""
    k = camera.K
    data = {
        "image_width": int(camera.width), "image_height": int(camera.height), "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in k.ravel()]},
        "distortion_model": "rational_polynomial" if len(camera.dist) == 8 else "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 8 if len(camera.dist) == 8 else 5,
                                    "data": [float(v) for v in camera.D[:8 if len(camera.dist) == 8 else 5]]},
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
