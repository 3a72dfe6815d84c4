"""Hand-eye calibration: where the camera sits on the wrist (or in the cell), where the
target sits in the base, and what the camera says about the robot's reported poses.

Frames and names. ``a_T_b`` is the rigid transform that maps coordinates in frame ``b``
to frame ``a`` (a :class:`~vps_centroid.geometry.Pose` ``(R, t)``: ``p_a = R p_b + t``).
The robot reports ``base_T_wrist`` per image; the camera measures ``camera_T_target``
(the package's pose: the target frame in the camera optical frame).

``mount="wrist"`` (camera on the wrist, target fixed in the cell; the seed paper's VPS)
    unknowns ``X = wrist_T_camera`` and ``Y = base_T_target``;
    ``camera_T_target_i = X^-1 . base_T_wrist_i^-1 . Y``.
``mount="static"`` (camera fixed in the cell, target on the wrist)
    unknowns ``X = base_T_camera`` and ``Y = wrist_T_target``;
    ``camera_T_target_i = X^-1 . base_T_wrist_i . Y``.

Both are one problem, ``camera_T_target_i = X^-1 . M_i . Y`` with ``M_i`` the robot pose
or its inverse, so one code path serves both (OpenCV's eye-to-hand recipe: give
``calibrateHandEye`` the inverted robot poses).

Method (:func:`calibrate_hand_eye`):

1. every image's own pose from its tilt- and distortion-compensated centroids
   (:func:`vps_centroid.pose.estimate_pose`);
2. OpenCV's five closed forms (``cv2.calibrateHandEye``: Tsai-Lenz, Park-Martin, Horaud,
   Andreff, Daniilidis) for ``X``; ``Y`` from ``X`` through every view, averaged
   (Markley's quaternion mean, mean translation);
3. the closed form with the smallest chain reprojection RMS starts a joint refinement of
   ``X`` and ``Y`` by the reprojection error of every circle in every image
   (``scipy.optimize.least_squares``), the camera-on-wrist problem of robot_cal_tools;
4. outlier images (chain RMS beyond ``reject_factor`` x the median and ``reject_floor_px``,
   or no pose of their own) are dropped with their reason, and step 3 repeated;
5. covariance of the 12 parameters ``sigma^2 (J^T J)^-1``, sigma^2 the residual variance
   with ``2 N - 12`` degrees of freedom; also the image-clustered (sandwich) covariance,
   which stays honest when each image carries its own robot pose error (the residuals of
   one image are then correlated, the iid formula too small).

Covariance order (12): ``X`` position (m, in ``X``'s parent frame: wrist or base), ``X``
small rotations (rad) about the parent frame's axes (``R' = exp([d]x) R``), then the same
for ``Y`` (parent: base, or wrist for ``mount="static"``). As pose.py and
geometry_msgs/PoseWithCovariance do for one pose.

The robot's implied pose error of image i is the camera's ``base_T_wrist`` (from ``X``,
``Y`` and the image's own pose) against the reported one: position difference in base
(m) and the rotation ``R_measured R_reported^T`` (rad, a rotation vector about the base axes).

References
----------
Seed paper section 1 (Stage 1: camera-to-toolplate and target-to-base transformations);
R. Tsai and R. Lenz, IEEE T. Robotics Autom. 5(3), 1989; F. Park and B. Martin, IEEE T.
Robotics Autom. 10(5), 1994; R. Horaud and F. Dornaika, IJRR 14(3), 1995; N. Andreff et
al., 3DIM 1999; K. Daniilidis, IJRR 18(3), 1999; robot_cal_tools (J. Meyer, Apache-2.0),
rct_optimizations camera_on_wrist / static_camera problems.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from .camera import CameraModel
from .errors import ParameterError, PoseError
from .geometry import Pose, average_quaternions

__all__ = ["MOUNTS", "CLOSED_FORMS", "View", "HandEyeImage", "ClosedForm", "HandEyeResult",
           "inverse", "exp_rotation", "log_rotation", "closed_form", "chain_poses", "chain_residuals",
           "calibrate_hand_eye", "implied_robot_poses", "pose_error", "pose_from_dict",
           "orient_by_marker", "view_from_points", "view_from_image", "interpolate_pose",
           "implied_error_jacobians", "SavedHandEye", "load_handeye"]

MOUNTS = ("wrist", "static")
CLOSED_FORMS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


def inverse(p: Pose) -> Pose:
    """``b_T_a`` from ``a_T_b``."""
    rt = p.rotation.T
    return Pose(rt, -rt @ p.translation_m)


def exp_rotation(rvec) -> np.ndarray:
    """(3, 3) rotation of a rotation vector (rad)."""
    return cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3))[0]


def log_rotation(r: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad of a rotation matrix, accurate for tiny angles too
    (``cv2.Rodrigues`` returns exactly 0 below about 1e-5 rad)."""
    r = np.asarray(r, dtype=np.float64)
    s = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    sn = float(np.linalg.norm(s))
    c = 0.5 * (np.trace(r) - 1.0)
    if c < -0.99:                                  # near pi: the skew part loses the axis
        return cv2.Rodrigues(r)[0].reshape(3)
    theta = math.atan2(sn, c)
    return s * (theta / sn) if sn > 1e-300 else s


def _perturb(p: Pose, d: np.ndarray) -> Pose:
    """``(exp([d[3:]]x) R, t + d[:3])``: the covariance convention of this module."""
    return Pose(exp_rotation(d[3:]) @ p.rotation, p.translation_m + d[:3])


def pose_error(reported: Pose, measured: Pose) -> tuple[np.ndarray, np.ndarray]:
    """(position difference measured - reported (3,) m in the parent frame,
    rotation vector of ``R_measured R_reported^T`` (3,) rad, about the parent frame's axes:
    the covariance convention, ``R_measured = exp([d]x) R_reported``)."""
    dr = measured.rotation @ reported.rotation.T
    return measured.translation_m - reported.translation_m, log_rotation(dr)


@dataclass(frozen=True)
class View:
    """One image of the target with the robot's pose at that moment.

    Attributes
    ----------
    name : str
    robot_pose : Pose
        ``base_T_wrist`` reported by the robot.
    ids : (K,) int64
        Target ids of the circles.
    ideal_xy : (K, 2) float64, ideal px
        Circle centres as the ideal pinhole of K would image them (distortion and tilt bias
        removed: :attr:`vps_centroid.pose.PoseEstimate.corrected_xy`). NaN-free.
    camera_pose : Pose or None
        ``camera_T_target`` from this image alone (None: the image gave no pose).
    reason : str or None
        Why there is no pose (then the view is rejected).
    camera_covariance : (6, 6) float64 or None
        Of ``camera_pose`` (pose.py's convention: position m, rotations about the camera's
        axes rad); gives the implied robot pose error its uncertainty.
    """

    name: str
    robot_pose: Pose
    ids: np.ndarray
    ideal_xy: np.ndarray
    camera_pose: Pose | None
    reason: str | None = None
    camera_covariance: np.ndarray | None = None

    def __post_init__(self):
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        xy = np.asarray(self.ideal_xy, dtype=np.float64).reshape(-1, 2)
        if len(ids) != len(xy):
            raise ParameterError(f"view {self.name!r}: {len(ids)} ids but {len(xy)} points")
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "ideal_xy", xy)


@dataclass(frozen=True)
class HandEyeImage:
    """Per image result of a calibration.

    Attributes
    ----------
    name : str
    used : bool
    reason : str or None
        Why the image was rejected (None when used).
    points : int
    rms_px : float
        Chain reprojection RMS of this image's circles (ideal px) under the final X, Y.
    own_rms_px : float
        RMS of this image's circles about its own single-view pose (what the chain adds
        beyond it is the robot's and the calibration's error).
    position_error_m : (3,) float64
        The robot's implied position error (camera's minus reported wrist position, base).
    rotation_error_rad : (3,) float64
        The robot's implied rotation error (rotation vector about the base axes;
        ``R_camera = exp([d]x) R_reported``).
    error_covariance : (6, 6) float64
        Of (position error, rotation error): this image's own pose covariance and the
        calibration's covariance propagated through the chain (NaN when unknown).
    """

    name: str
    used: bool
    reason: str | None
    points: int
    rms_px: float
    own_rms_px: float
    position_error_m: np.ndarray
    rotation_error_rad: np.ndarray
    error_covariance: np.ndarray = field(default_factory=lambda: np.full((6, 6), np.nan))

    @property
    def error_std(self) -> tuple[np.ndarray, np.ndarray]:
        """(position std (3,) m, rotation std (3,) rad) of the implied error."""
        s = np.sqrt(np.diag(self.error_covariance))
        return s[:3], s[3:]

    def to_dict(self) -> dict:
        return {"name": self.name, "used": self.used, "reason": self.reason, "points": self.points,
                "rms_px": self.rms_px, "own_rms_px": self.own_rms_px,
                "position_error_mm": (1e3 * self.position_error_m).tolist(),
                "position_error_norm_mm": float(1e3 * np.linalg.norm(self.position_error_m)),
                "rotation_error_deg": np.rad2deg(self.rotation_error_rad).tolist(),
                "rotation_error_norm_deg": float(np.rad2deg(np.linalg.norm(self.rotation_error_rad))),
                "position_error_std_mm": (1e3 * self.error_std[0]).tolist(),
                "rotation_error_std_deg": np.rad2deg(self.error_std[1]).tolist()}


@dataclass(frozen=True)
class ClosedForm:
    """One of OpenCV's closed forms, evaluated on the same views as the refinement."""

    method: str
    x: Pose | None
    y: Pose | None
    rms_px: float
    per_image_rms_px: np.ndarray
    reason: str | None = None
    names: tuple = ()

    def to_dict(self) -> dict:
        return {"method": self.method, "rms_px": self.rms_px, "reason": self.reason,
                "per_image_rms_px": dict(zip(self.names, self.per_image_rms_px.tolist())),
                "x": _pose_dict(self.x), "y": _pose_dict(self.y)}


def _pose_dict(p: Pose | None) -> dict | None:
    if p is None:
        return None
    return {"position_m": p.translation_m.tolist(), "quaternion_xyzw": p.quaternion.tolist(),
            "rvec_rad": p.rvec.tolist()}


@dataclass(frozen=True)
class HandEyeResult:
    """A hand-eye calibration.

    Attributes
    ----------
    mount : {"wrist", "static"}
    x : Pose
        ``wrist_T_camera`` (wrist) or ``base_T_camera`` (static).
    y : Pose
        ``base_T_target`` (wrist) or ``wrist_T_target`` (static).
    covariance : (12, 12) float64
        Of (X position m, X rotation rad, Y position m, Y rotation rad); module docstring.
    covariance_clustered : (12, 12) float64
        Image-clustered sandwich covariance (NaN with fewer than 13 images).
    sigma_px : float
        Residual std (ideal px per axis) behind ``covariance``.
    rms_px : float
        Chain reprojection RMS over every used circle.
    images : tuple of HandEyeImage
    closed_forms : tuple of ClosedForm
    start : str
        The closed form the refinement started from.
    converged : bool
    message : str
    """

    mount: str
    x: Pose
    y: Pose
    covariance: np.ndarray
    covariance_clustered: np.ndarray
    sigma_px: float
    rms_px: float
    images: tuple
    closed_forms: tuple
    start: str
    converged: bool
    message: str = ""
    dof: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def x_std(self) -> tuple[np.ndarray, np.ndarray]:
        """(position std (3,) m, rotation std (3,) rad) of X."""
        s = np.sqrt(np.diag(self.covariance))
        return s[0:3], s[3:6]

    @property
    def y_std(self) -> tuple[np.ndarray, np.ndarray]:
        s = np.sqrt(np.diag(self.covariance))
        return s[6:9], s[9:12]

    @property
    def used(self) -> int:
        return sum(1 for im in self.images if im.used)

    def to_dict(self) -> dict:
        names = ("wrist_T_camera", "base_T_target") if self.mount == "wrist" else \
            ("base_T_camera", "wrist_T_target")
        sx, sy = np.sqrt(np.diag(self.covariance)), np.sqrt(np.diag(self.covariance_clustered))
        out = {"mount": self.mount, "rms_px": self.rms_px, "sigma_px": self.sigma_px, "dof": self.dof,
               "start": self.start, "converged": self.converged, "message": self.message,
               "images_used": self.used, "images_total": len(self.images),
               "covariance_order": "X position (m), X rotation (rad, about parent axes), Y position, Y rotation",
               "covariance": self.covariance.tolist(),
               "covariance_clustered": self.covariance_clustered.tolist()}
        for k, (name, p) in enumerate(zip(names, (self.x, self.y))):
            d = _pose_dict(p)
            d["position_std_mm"] = (1e3 * sx[6 * k:6 * k + 3]).tolist()
            d["rotation_std_deg"] = np.rad2deg(sx[6 * k + 3:6 * k + 6]).tolist()
            d["position_std_clustered_mm"] = (1e3 * sy[6 * k:6 * k + 3]).tolist()
            d["rotation_std_clustered_deg"] = np.rad2deg(sy[6 * k + 3:6 * k + 6]).tolist()
            out[name] = d
        out["images"] = [im.to_dict() for im in self.images]
        out["closed_forms"] = [c.to_dict() for c in self.closed_forms]
        out.update(self.extra)
        return out


def _check_mount(mount: str) -> None:
    if mount not in MOUNTS:
        raise ParameterError(f"mount must be one of {MOUNTS}, got {mount!r}")


def _m(view: View, mount: str) -> Pose:
    """``M_i`` of ``camera_T_target_i = X^-1 M_i Y``."""
    return inverse(view.robot_pose) if mount == "wrist" else view.robot_pose


def chain_poses(x: Pose, y: Pose, views, mount: str = "wrist") -> list[Pose]:
    """``camera_T_target`` of every view predicted by X, Y and the robot's poses."""
    _check_mount(mount)
    xi = inverse(x)
    return [xi.compose(_m(v, mount)).compose(y) for v in views]


def _project(camera: CameraModel, pose: Pose, pts: np.ndarray) -> np.ndarray:
    xc = pose.apply(pts)
    z = xc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([camera.fx * xc[:, 0] / z + camera.cx, camera.fy * xc[:, 1] / z + camera.cy], axis=1)


def chain_residuals(x: Pose, y: Pose, views, points_m: np.ndarray, camera: CameraModel,
                    mount: str = "wrist") -> list[np.ndarray]:
    """Per view (K, 2) ideal-px residuals ``observed - projected`` through the chain."""
    out = []
    for v, p in zip(views, chain_poses(x, y, views, mount)):
        out.append(v.ideal_xy - _project(camera, p, points_m[v.ids]))
    return out


def _rms(res: np.ndarray) -> float:
    r = np.asarray(res).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(r ** 2, axis=1)))) if len(r) else float("nan")


def _average_poses(poses) -> Pose:
    q = np.array([p.quaternion for p in poses])
    t = np.mean([p.translation_m for p in poses], axis=0)
    return Pose.from_quaternion(average_quaternions(q), t)


def _y_from_x(x: Pose, views, mount: str) -> Pose:
    """Y through every view: ``Y = M_i^-1 X camera_T_target_i``, averaged."""
    return _average_poses([inverse(_m(v, mount)).compose(x).compose(v.camera_pose) for v in views])


def closed_form(views, method: str = "tsai", mount: str = "wrist") -> tuple[Pose, Pose]:
    """X by one of OpenCV's closed forms, Y averaged through the views.

    Parameters
    ----------
    views : sequence of View, each with a ``camera_pose``; at least 3
    method : {"tsai", "park", "horaud", "andreff", "daniilidis"}
    mount : {"wrist", "static"}

    Raises
    ------
    PoseError
        Too few views or OpenCV failed (the message carries OpenCV's).
    """
    _check_mount(mount)
    if method not in CLOSED_FORMS:
        raise ParameterError(f"closed form must be one of {tuple(CLOSED_FORMS)}, got {method!r}")
    views = [v for v in views if v.camera_pose is not None]
    if len(views) < 3:
        raise PoseError(f"hand-eye needs at least 3 views with a pose, got {len(views)}")
    g2b = [inverse(_m(v, mount)) for v in views]          # gripper2base (wrist) / base2gripper (static)
    try:
        r, t = cv2.calibrateHandEye([g.rotation for g in g2b], [g.translation_m.reshape(3, 1) for g in g2b],
                                    [v.camera_pose.rotation for v in views],
                                    [v.camera_pose.translation_m.reshape(3, 1) for v in views],
                                    method=CLOSED_FORMS[method])
    except cv2.error as exc:
        raise PoseError(f"{method}: OpenCV failed: {str(exc).strip().splitlines()[-1]}") from None
    r = np.asarray(r, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
        raise PoseError(f"{method}: OpenCV returned a non-finite transform")
    # re-orthonormalise (some closed forms return a slightly non-orthogonal matrix)
    u, _, vt = np.linalg.svd(r)
    r = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    x = Pose(r, t)
    return x, _y_from_x(x, views, mount)


def implied_robot_poses(x: Pose, y: Pose, camera_poses, mount: str = "wrist") -> list[Pose | None]:
    """``base_T_wrist`` the camera implies for each ``camera_T_target`` (None stays None)."""
    _check_mount(mount)
    out = []
    for c in camera_poses:
        if c is None:
            out.append(None)
            continue
        m = x.compose(c).compose(inverse(y))                 # = M_i
        out.append(inverse(m) if mount == "wrist" else m)
    return out


def _stack(views):
    ids = np.concatenate([v.ids for v in views])
    obs = np.concatenate([v.ideal_xy for v in views])
    owner = np.concatenate([np.full(len(v.ids), k) for k, v in enumerate(views)])
    return ids, obs, owner


def _refine(x0: Pose, y0: Pose, views, pts: np.ndarray, camera: CameraModel, mount: str):
    ids, obs, owner = _stack(views)
    ms = [_m(v, mount) for v in views]
    mr = np.array([m.rotation for m in ms])[owner]               # (N, 3, 3)
    mt = np.array([m.translation_m for m in ms])[owner]          # (N, 3)
    p = pts[ids]

    def fun(d):
        return (_predict_at(x0, y0, p, mr, mt, camera, d) - obs).ravel()

    sol = least_squares(fun, np.zeros(12), jac="3-point", method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        max_nfev=2000)
    x = _perturb(x0, sol.x[:6])
    y = _perturb(y0, sol.x[6:])
    # Jacobian at the solution, re-centred there (the perturbation convention is about the answer)
    sol_j = least_squares(lambda d: (_predict_at(x, y, p, mr, mt, camera, d) - obs).ravel(), np.zeros(12),
                          jac="3-point", method="lm", max_nfev=1)
    return x, y, sol, sol_j.jac, owner


def _predict_at(x0, y0, p, mr, mt, camera, d):
    x = _perturb(x0, d[:6])
    y = _perturb(y0, d[6:])
    py = p @ y.rotation.T + y.translation_m
    pm = np.einsum("nij,nj->ni", mr, py) + mt
    pc = (pm - x.translation_m) @ x.rotation
    z = pc[:, 2]
    return np.stack([camera.fx * pc[:, 0] / z + camera.cx, camera.fy * pc[:, 1] / z + camera.cy], axis=1)


def _covariances(jac: np.ndarray, res: np.ndarray, owner: np.ndarray):
    n = res.size
    dof = n - 12
    s2 = float(res @ res / dof) if dof > 0 else float("nan")
    jtj = jac.T @ jac
    try:
        inv = np.linalg.inv(jtj)
    except np.linalg.LinAlgError:
        raise PoseError("hand-eye is unobservable from these views (singular normal matrix): "
                        "the robot's rotations need two non-parallel axes") from None
    cov = s2 * inv
    groups = np.unique(owner)
    if len(groups) > 12:
        meat = np.zeros((12, 12))
        own2 = np.repeat(owner, 2)
        for g in groups:
            m = own2 == g
            s = jac[m].T @ res[m]
            meat += np.outer(s, s)
        g = len(groups)
        clustered = inv @ meat @ inv * (g / (g - 1)) * ((n - 1) / dof)
    else:
        clustered = np.full((12, 12), np.nan)
    return 0.5 * (cov + cov.T), 0.5 * (clustered + clustered.T), math.sqrt(s2), dof


def calibrate_hand_eye(views, points_m: np.ndarray, camera: CameraModel, *, mount: str = "wrist",
                       start: str = "best", reject_factor: float = 4.0, reject_floor_px: float = 1.0,
                       min_points: int = 4) -> HandEyeResult:
    """Hand-eye calibration from views of a planar target.

    Parameters
    ----------
    views : sequence of View
    points_m : (N, 3) float64, m
        Target points by id (``Target.points()``).
    camera : CameraModel
        Its K defines the ideal pixels of ``View.ideal_xy``.
    mount : {"wrist", "static"}
    start : {"best", "tsai", "park", "horaud", "andreff", "daniilidis"}
        The closed form that starts the refinement (``best``: smallest chain RMS).
    reject_factor, reject_floor_px : float
        An image whose chain RMS exceeds both ``reject_factor`` x the median image RMS and
        ``reject_floor_px`` is rejected (one at a time, the worst first, refitting between).
    min_points : int
        Fewest circles for an image to be used.

    Returns
    -------
    HandEyeResult

    Raises
    ------
    PoseError
        Fewer than 3 usable images, or no closed form succeeded.
    """
    _check_mount(mount)
    if start != "best" and start not in CLOSED_FORMS:
        raise ParameterError(f"start must be 'best' or one of {tuple(CLOSED_FORMS)}, got {start!r}")
    if not (reject_factor > 1 and reject_floor_px > 0):
        raise ParameterError(f"reject_factor must be > 1 and reject_floor_px > 0, got "
                             f"{reject_factor!r}, {reject_floor_px!r}")
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    views = list(views)
    rejected: dict[str, str] = {}
    for v in views:
        if v.camera_pose is None:
            rejected[v.name] = v.reason or "no pose from this image"
        elif len(v.ids) < min_points:
            rejected[v.name] = f"only {len(v.ids)} circles, need {min_points}"
        elif np.any(v.ids < 0) or np.any(v.ids >= len(pts)):
            rejected[v.name] = "ids outside the target"
    good = [v for v in views if v.name not in rejected]
    if len(good) < 3:
        raise PoseError(f"hand-eye needs at least 3 usable images, got {len(good)}"
                        + (f" ({'; '.join(f'{k}: {r}' for k, r in rejected.items())})" if rejected else ""))

    forms = []
    for name in CLOSED_FORMS:
        try:
            x, y = closed_form(good, name, mount)
        except PoseError as exc:
            forms.append(ClosedForm(name, None, None, float("nan"), np.full(len(good), np.nan), str(exc),
                                    tuple(v.name for v in good)))
            continue
        res = chain_residuals(x, y, good, pts, camera, mount)
        forms.append(ClosedForm(name, x, y, _rms(np.concatenate(res)), np.array([_rms(r) for r in res]), None,
                                tuple(v.name for v in good)))
    ok = [f for f in forms if f.x is not None and math.isfinite(f.rms_px)]
    if not ok:
        raise PoseError("no closed form succeeded: " + "; ".join(f"{f.method}: {f.reason}" for f in forms))
    first = min(ok, key=lambda f: f.rms_px) if start == "best" else next((f for f in ok if f.method == start), None)
    if first is None:
        raise PoseError(f"closed form {start!r} failed: {next(f.reason for f in forms if f.method == start)}")

    x, y = first.x, first.y
    while True:
        x, y, sol, jac, owner = _refine(x, y, good, pts, camera, mount)
        res = chain_residuals(x, y, good, pts, camera, mount)
        rms = np.array([_rms(r) for r in res])
        med = float(np.median(rms))
        worst = int(np.argmax(rms))
        if len(good) > 3 and rms[worst] > reject_factor * med and rms[worst] > reject_floor_px:
            rejected[good[worst].name] = (f"chain reprojection RMS {rms[worst]:.2f} px > {reject_factor:g} x the "
                                          f"median {med:.2f} px")
            good = good[:worst] + good[worst + 1:]
            x, y = first.x, first.y
            continue
        break
    flat = np.concatenate([r.ravel() for r in res])
    cov, clustered, sigma, dof = _covariances(jac, -flat, owner)

    # per-image summaries (rejected images too, where they have a pose)
    cam_poses = [v.camera_pose for v in views]
    implied = implied_robot_poses(x, y, cam_poses, mount)
    images = []
    for v, imp in zip(views, implied):
        used = v.name not in rejected
        if v.camera_pose is not None and len(v.ids):
            r = chain_residuals(x, y, [v], pts, camera, mount)[0]
            own = v.ideal_xy - _project(camera, v.camera_pose, pts[v.ids])
            dp, dr = pose_error(v.robot_pose, imp)
            ecov = _implied_error_covariance(x, y, v, cov, mount)
            images.append(HandEyeImage(v.name, used, rejected.get(v.name), len(v.ids), _rms(r), _rms(own), dp, dr,
                                       ecov))
        else:
            images.append(HandEyeImage(v.name, False, rejected.get(v.name), len(v.ids), float("nan"), float("nan"),
                                       np.full(3, np.nan), np.full(3, np.nan)))
    return HandEyeResult(mount, x, y, cov, clustered, sigma, _rms(flat), tuple(images), tuple(forms),
                         first.method, bool(sol.success), str(sol.message), dof)


def implied_error_jacobians(x: Pose, y: Pose, robot_pose: Pose, camera_pose: Pose, mount: str = "wrist"):
    """The robot's implied pose error (camera's minus reported, :func:`pose_error`) and its
    Jacobians (central differences) in the camera pose (6: pose.py's convention) and in X, Y
    (12: this module's convention).

    Returns
    -------
    (error (6,): position m, rotation rad; J_camera (6, 6); J_xy (6, 12))
    """
    def err(d_cam, d_xy):
        c = _perturb(camera_pose, d_cam)
        imp = implied_robot_poses(_perturb(x, d_xy[:6]), _perturb(y, d_xy[6:]), [c], mount)[0]
        return np.concatenate(pose_error(robot_pose, imp))

    h = 1e-6
    z6, z12 = np.zeros(6), np.zeros(12)
    jc = np.stack([(err(z6 + h * e, z12) - err(z6 - h * e, z12)) / (2 * h) for e in np.eye(6)], axis=1)
    jx = np.stack([(err(z6, z12 + h * e) - err(z6, z12 - h * e)) / (2 * h) for e in np.eye(12)], axis=1)
    return err(z6, z12), jc, jx


def _implied_error_covariance(x: Pose, y: Pose, view: View, cov_xy: np.ndarray, mount: str) -> np.ndarray:
    """Covariance of (position error, rotation error) of one image's implied robot pose."""
    _, jc, jx = implied_error_jacobians(x, y, view.robot_pose, view.camera_pose, mount)
    if view.camera_covariance is None or not np.all(np.isfinite(view.camera_covariance)):
        return np.full((6, 6), np.nan)
    out = jx @ cov_xy @ jx.T + jc @ view.camera_covariance @ jc.T
    return 0.5 * (out + out.T)


def pose_from_dict(d: dict) -> Pose:
    """Pose from a mapping with x, y, z, qx, qy, qz, qw (robot_cal_tools' pose files)."""
    try:
        t = [float(d[k]) for k in ("x", "y", "z")]
        q = [float(d[k]) for k in ("qx", "qy", "qz", "qw")]
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"pose needs x, y, z, qx, qy, qz, qw: {exc}") from None
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5):
        raise ParameterError(f"pose is not finite or its quaternion is not unit: {d}")
    return Pose.from_quaternion(np.asarray(q) / np.linalg.norm(q), t)



# -- observations ----------------------------------------------------------------------------
def _rot_labels(rc: np.ndarray, rows: int, cols: int, k: int) -> np.ndarray:
    """(row, col) labels turned by k quarter turns on a square grid."""
    r, c = rc[:, 0].copy(), rc[:, 1].copy()
    for _ in range(k % 4):
        r, c = c, rows - 1 - r
    return np.stack([r, c], axis=1)


def orient_by_marker(rc: np.ndarray, image_xy: np.ndarray, marker_xy, target, marker_rc) -> np.ndarray:
    """Relabel a square grid's (row, col) so that the marker dot lands at ``marker_rc``.

    A square grid looks alike after a quarter turn; a marker at a corner (robot_cal_tools'
    double-size origin dot) fixes it. The labels are first made right-handed in the image
    (column axis x row axis > 0 with y down, as a target seen front-on in the DESIGN.md
    target frame), then turned so the grid position nearest the marker is ``marker_rc``.

    Parameters
    ----------
    rc : (K, 2) int64, (row, col) as some detector labelled them
    image_xy : (K, 2) float64, raw px
    marker_xy : (2,) float64, raw px of the marker blob
    target : Target (square: rows == cols)
    marker_rc : (row, col) a corner of the grid

    Returns
    -------
    (K, 2) int64 relabelled (row, col)

    Raises
    ------
    PoseError
        The marker is not at a corner of the labelled grid.
    """
    rc = np.asarray(rc, dtype=np.int64).reshape(-1, 2)
    xy = np.asarray(image_xy, dtype=np.float64).reshape(-1, 2)
    if target.rows != target.cols:
        raise ParameterError("orient_by_marker needs a square grid")
    h, _ = cv2.findHomography(rc[:, ::-1].astype(np.float64), xy, 0)
    if h is None:
        raise PoseError("no homography from the labelled circles")
    # handedness: image direction of +col and +row at the grid centre
    c0 = np.array([(target.cols - 1) / 2, (target.rows - 1) / 2])
    pts = cv2.perspectiveTransform(np.array([[c0, c0 + [1, 0], c0 + [0, 1]]]), h)[0]
    if _cross2(pts[1] - pts[0], pts[2] - pts[0]) < 0:
        rc = rc[:, ::-1].copy()
        h, _ = cv2.findHomography(rc[:, ::-1].astype(np.float64), xy, 0)
    g = cv2.perspectiveTransform(np.asarray(marker_xy, dtype=np.float64).reshape(1, 1, 2), np.linalg.inv(h))[0, 0]
    mc, mr = int(round(g[0])), int(round(g[1]))
    n = target.rows - 1
    if (mr, mc) not in ((0, 0), (0, n), (n, 0), (n, n)) or np.hypot(g[0] - mc, g[1] - mr) > 0.3:
        raise PoseError(f"the marker sits at grid ({g[1]:.2f}, {g[0]:.2f}), not at a corner")
    for k in range(4):
        if tuple(_rot_labels(np.array([[mr, mc]]), target.rows, target.cols, k)[0]) == tuple(marker_rc):
            return _rot_labels(rc, target.rows, target.cols, k)
    raise PoseError(f"marker_rc {marker_rc!r} is not a corner of the grid")


def _cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def view_from_points(name: str, robot_pose: Pose, ids, raw_xy, target, camera: CameraModel,
                     options=None) -> View:
    """A :class:`View` from one image's identified raw centroids: the image's own pose with
    tilt and distortion compensation (:func:`vps_centroid.pose.estimate_pose`) gives the
    corrected centres; a failed pose gives a view with its reason."""
    from .pose import estimate_pose

    est = estimate_pose(np.asarray(ids, np.int64), target, camera, options,
                        image_xy=np.asarray(raw_xy, np.float64).reshape(-1, 2))
    if not est:
        return View(name, robot_pose, np.zeros(0, np.int64), np.zeros((0, 2)), None, est.reason)
    return View(name, robot_pose, est.ids, est.corrected_xy, est.pose, None, est.covariance)


def view_from_image(name: str, robot_pose: Pose, image, target, camera: CameraModel, *,
                    extract_options=None, pose_options=None) -> View:
    """A :class:`View` from one image: the package's extraction and identification, then
    :func:`view_from_points`. A failed step gives a view with its reason."""
    from .extract import ExtractOptions, extract
    from .identify import identify

    opts = extract_options or ExtractOptions(polarity=target.polarity)
    feats = extract(image, opts)
    ident = identify(feats, target, image_size=(camera.width, camera.height))
    if not ident:
        return View(name, robot_pose, np.zeros(0, np.int64), np.zeros((0, 2)), None,
                    f"no identification: {ident.reason}")
    return view_from_points(name, robot_pose, ident.ids, ident.image_xy, target, camera, pose_options)


def interpolate_pose(stamps_ns, poses, t_ns: int, *, max_gap_ns: int | None = None) -> Pose | str:
    """The robot's pose at ``t_ns`` from its stamped poses: translation linear, rotation by
    slerp between the two neighbours. A str reason when ``t_ns`` lies outside the stamps or
    between two more than ``max_gap_ns`` apart.

    Parameters
    ----------
    stamps_ns : (P,) int, ascending
    poses : sequence of P Pose
    t_ns : int
    """
    st = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
    if len(st) == 0:
        return "no robot pose received yet"
    if len(st) != len(poses):
        raise ParameterError(f"{len(st)} stamps but {len(poses)} poses")
    t_ns = int(t_ns)
    if t_ns < st[0] or t_ns > st[-1]:
        return (f"image stamp {t_ns} ns outside the robot poses' {st[0]}..{st[-1]} ns "
                f"({(t_ns - (st[0] if t_ns < st[0] else st[-1])) * 1e-6:+.1f} ms)")
    k = int(np.searchsorted(st, t_ns, side="right")) - 1
    if k >= len(st) - 1 or st[k] == t_ns:
        return poses[k]
    gap = int(st[k + 1] - st[k])
    if max_gap_ns is not None and gap > max_gap_ns:
        return f"robot poses {gap * 1e-6:.1f} ms apart around the image stamp (more than {max_gap_ns * 1e-6:.1f} ms)"
    f = (t_ns - st[k]) / gap
    a, b = poses[k], poses[k + 1]
    rel = log_rotation(b.rotation @ a.rotation.T)
    r = exp_rotation(f * rel) @ a.rotation
    return Pose(r, (1 - f) * a.translation_m + f * b.translation_m)


@dataclass(frozen=True)
class SavedHandEye:
    """A hand-eye result read back from ``vps_analysis handeye --json``."""

    mount: str
    x: Pose
    y: Pose
    covariance: np.ndarray
    covariance_clustered: np.ndarray


def load_handeye(path) -> SavedHandEye:
    """Read the JSON ``vps_analysis handeye`` writes; ParameterError names what is wrong."""
    import json
    from pathlib import Path

    try:
        d = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ParameterError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{str(path)!r} is not JSON: {exc}") from None
    try:
        mount = d["mount"]
        _check_mount(mount)
        xn, yn = ("wrist_T_camera", "base_T_target") if mount == "wrist" else ("base_T_camera", "wrist_T_target")
        x = Pose.from_quaternion(d[xn]["quaternion_xyzw"], d[xn]["position_m"])
        y = Pose.from_quaternion(d[yn]["quaternion_xyzw"], d[yn]["position_m"])
        cov = np.asarray(d["covariance"], dtype=np.float64).reshape(12, 12)
        ccl = np.asarray([[np.nan if v is None else v for v in row] for row in d["covariance_clustered"]],
                         dtype=np.float64).reshape(12, 12)
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"{str(path)!r} is not a vps_analysis handeye result ({exc})") from None
    return SavedHandEye(mount, x, y, cov, ccl)
