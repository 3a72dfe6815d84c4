"""Target pose from identified centroids, with tilt and distortion compensation and a
covariance propagated from the measurement noise.

Pipeline (:func:`estimate_pose`):

1. undistort the raw centroids (CameraModel K, D; a rectified camera uses P and no D);
2. planar PnP: OpenCV ``SOLVEPNP_IPPE`` on the ideal pixels, then ``solvePnPRefineLM``;
3. from that pose, the two systematic offsets of :mod:`vps_centroid.tilt` (blob
   distortion in the raw image, tilt in the ideal image) give corrected centres
   ``x_corrected = undistort(m - b_dist) - b_tilt``; refine the pose on them and repeat
   until the pose changes by less than ``tolerance`` (usually 2-3 rounds);
4. residuals, reprojection RMS, and the covariance.

**Covariance.** Order and frames as ``geometry_msgs/PoseWithCovariance``: position
(x, y, z) of the target origin in the camera optical frame (m), then small rotations
(rad) about the *camera's* (header frame's) x, y, z axes, i.e. the perturbation
``R' = exp([dtheta]x) R``, ``t' = t + dt``. It is ``sigma^2 (A^T W A)^-1`` with A the
(2N, 6) Jacobian of the ideal-pixel projections with respect to (dt, dtheta) and W the
per-point weight that maps isotropic raw-pixel noise of std sigma through the
undistortion (so points at the edge of a distorted image count as they should). sigma is
``PoseOptions.sigma_px`` when given, otherwise estimated from the whitened residuals with
2N - 6 degrees of freedom (which also absorbs any unmodelled systematic error, so it is
conservative when the model is wrong: with the ``binary`` estimator the residuals are
mostly its fixed quantization error, about 0.05 px at r = 15, and the covariance is then
about 20 x the frame-to-frame scatter; it describes the error of one frame's pose, not its
repeatability. With ``weighted`` centroids and gray noise the two agree within 20 %). The dependence of the corrections on the pose is
second order and left out of A. Noise shared by all circles of a frame (a whole-image
shift from sync wobble or vibration) leaves no residual and is therefore *not* in this
covariance unless ``PoseOptions.common_shift_sigma_px`` says how large it is; the
block-averaged covariance (:mod:`vps_centroid.averaging`) sees it in the scatter.

References
----------
Seed paper section 1 (pose from the 36 centroids), section 2 items 2-3; T. Collins and
A. Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV 109, 2014 (IPPE);
REP 103 / geometry_msgs/PoseWithCovariance (covariance order).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .camera import CameraModel
from .errors import ParameterError, PoseError
from .geometry import Pose
from .identify import Identification
from .target import Target
from .tilt import distortion_bias_px, tilt_bias_px

__all__ = ["PoseOptions", "PoseEstimate", "estimate_pose", "pose_jacobian", "camera_from_info", "PoseTracker",
           "TrackStep"]


@dataclass(frozen=True)
class PoseOptions:
    """How to compute a pose.

    Attributes
    ----------
    sigma_px : float or None
        Centroid noise std (raw px, per axis). None: estimate it from the residuals.
    compensate_tilt : bool
        Remove the perspective (tilt) bias of the centroids.
    compensate_distortion : bool
        Remove the offset of a distorted blob's centroid from the distorted centre.
    max_iterations : int
        Rounds of pose-and-correction.
    tolerance_m : float, tolerance_rad : float
        Convergence: change of the pose between rounds.
    min_features : int
        Fewest identified circles (>= 4).
    common_shift_sigma_px : float
        Std (raw px, per axis) of a whole-image shift shared by all circles of a frame
        (sync wobble, vibration: DESIGN.md effect catalogue). Residuals cannot see it, since
        it moves every centroid alike and looks like a pose change; give it to have it in
        the per-frame covariance. 0 by default (then only per-circle noise is in it).
    quantization_floor : bool
        Include the estimator's quantization error sigma_q (seed paper eq. 3; see
        :mod:`vps_centroid.quantization`) as a floor: the per-frame sigma is at least
        sigma_q, and the block average keeps ``sigma_q^2 (A^T W A)^-1`` however many
        frames are averaged. Needs ``sigma_q_px`` passed to :func:`estimate_pose`
        (:class:`PoseTracker` computes it from the features).
    target_tolerance_m : float
        Std (m, per in-plane axis) of each circle centre's position on the real target
        (manufacturing tolerance; the paper's target: +-0.006 in). Propagated through the
        pose Jacobian into both covariances; averaging does not remove it. 0 by default.
    """

    sigma_px: float | None = None
    compensate_tilt: bool = True
    compensate_distortion: bool = True
    max_iterations: int = 10
    tolerance_m: float = 1e-7
    tolerance_rad: float = 1e-7
    min_features: int = 4
    common_shift_sigma_px: float = 0.0
    quantization_floor: bool = True
    target_tolerance_m: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.target_tolerance_m) and self.target_tolerance_m >= 0):
            raise ParameterError(f"target_tolerance_m must be >= 0 m, got {self.target_tolerance_m!r}")
        if self.sigma_px is not None and not (math.isfinite(self.sigma_px) and self.sigma_px > 0):
            raise ParameterError(f"sigma_px must be > 0 px or None, got {self.sigma_px!r}")
        if not (isinstance(self.max_iterations, int) and 1 <= self.max_iterations <= 100):
            raise ParameterError(f"max_iterations must be in [1, 100], got {self.max_iterations!r}")
        if not (math.isfinite(self.common_shift_sigma_px) and self.common_shift_sigma_px >= 0):
            raise ParameterError(f"common_shift_sigma_px must be >= 0 px, got {self.common_shift_sigma_px!r}")
        if not (isinstance(self.min_features, int) and self.min_features >= 4):
            raise ParameterError(f"min_features must be a whole number >= 4, got {self.min_features!r}")
        for name in ("tolerance_m", "tolerance_rad"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class PoseEstimate:
    """One frame's pose, or why there is none.

    Attributes
    ----------
    pose : Pose or None
        Target frame in the camera optical frame.
    covariance : (6, 6) float64
        (x, y, z m; rotations about the camera's x, y, z rad), see the module docstring;
        NaN without a pose.
    reprojection_rms_px : float
        sqrt(mean over points of |corrected - projected|^2), ideal px.
    sigma_px : float
        The noise std behind ``covariance`` (given or estimated).
    sigma_source : {"given", "residuals", ""}
    ids : (K,) int64
    corrected_xy : (K, 2) float64, ideal px
        DESIGN.md ``x_corrected``, ``y_corrected``.
    residuals_px : (K, 2) float64, ideal px
    iterations : int
    converged : bool
    reason : str or None
    """

    pose: Pose | None
    covariance: np.ndarray
    reprojection_rms_px: float
    sigma_px: float
    sigma_source: str
    ids: np.ndarray
    corrected_xy: np.ndarray
    residuals_px: np.ndarray
    iterations: int = 0
    converged: bool = False
    reason: str | None = None
    tilt_bias_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    distortion_bias_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    #: (6, 6) the part of ``covariance`` that averaging frames does not remove: the
    #: quantization floor ``sigma_q^2 (A^T W A)^-1`` plus the target tolerance term
    floor_covariance: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))
    sigma_q_px: float = 0.0

    def __bool__(self) -> bool:
        return self.pose is not None

    @property
    def position_m(self) -> np.ndarray:
        return self.pose.translation_m if self.pose is not None else np.full(3, np.nan)

    @property
    def quaternion(self) -> np.ndarray:
        """(qx, qy, qz, qw)."""
        return self.pose.quaternion if self.pose is not None else np.full(4, np.nan)

    @classmethod
    def failed(cls, reason: str, ids=None) -> "PoseEstimate":
        ids = np.zeros(0, np.int64) if ids is None else np.asarray(ids, np.int64)
        nan = np.full((len(ids), 2), np.nan)
        return cls(None, np.full((6, 6), np.nan), float("nan"), float("nan"), "", ids, nan, nan,
                   0, False, reason)

    def to_dict(self) -> dict:
        return {"position": self.position_m.tolist(), "orientation": self.quaternion.tolist(),
                "reprojection_rms_px": self.reprojection_rms_px, "covariance": self.covariance.tolist(),
                "sigma_px": self.sigma_px, "features": int(len(self.ids)), "reason": self.reason}


def camera_from_info(*, width, height, k, d=(), p=None, distortion_model="plumb_bob",
                     rectified=False) -> CameraModel:
    """CameraModel from CameraInfo fields; a degenerate one raises PoseError with the reason."""
    try:
        return CameraModel.from_camera_info(width=width, height=height, k=k, d=d, p=p,
                                            distortion_model=distortion_model, rectified=rectified)
    except (ParameterError, ValueError, TypeError) as exc:
        raise PoseError(f"no pose: {exc}") from None


def pose_jacobian(camera: CameraModel, pose: Pose, points_m: np.ndarray) -> np.ndarray:
    """(N, 2, 6) d(ideal px)/d(dt, dtheta) with ``R' = exp([dtheta]x) R``, ``t' = t + dt``.

    Parameters
    ----------
    camera : CameraModel (fx, fy used)
    pose : Pose
    points_m : (N, 3) float64, m, target frame
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    rx = p @ pose.rotation.T                       # R X
    xc = rx + pose.translation_m
    x, y, z = xc[:, 0], xc[:, 1], xc[:, 2]
    dproj = np.zeros((len(p), 2, 3))
    dproj[:, 0, 0] = camera.fx / z
    dproj[:, 0, 2] = -camera.fx * x / z ** 2
    dproj[:, 1, 1] = camera.fy / z
    dproj[:, 1, 2] = -camera.fy * y / z ** 2
    # d(R X)/d(dtheta) = -[R X]x
    skew = np.zeros((len(p), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2] = -rx[:, 2], rx[:, 1]
    skew[:, 1, 0], skew[:, 1, 2] = rx[:, 2], -rx[:, 0]
    skew[:, 2, 0], skew[:, 2, 1] = -rx[:, 1], rx[:, 0]
    out = np.empty((len(p), 2, 6))
    out[:, :, :3] = dproj
    out[:, :, 3:] = dproj @ (-skew)
    return out


def _undistort_jacobians(camera: CameraModel, raw: np.ndarray) -> np.ndarray:
    """(N, 2, 2) d(ideal px)/d(raw px) by central differences (identity without distortion)."""
    n = len(raw)
    if not camera.has_distortion:
        return np.broadcast_to(np.eye(2), (n, 2, 2)).copy()
    h = 0.25
    off = np.array([[h, 0], [-h, 0], [0, h], [0, -h]])
    u = camera.undistort_pixels((raw[:, None, :] + off[None]).reshape(-1, 2)).reshape(n, 4, 2)
    j = np.empty((n, 2, 2))
    j[:, :, 0] = (u[:, 0] - u[:, 1]) / (2 * h)
    j[:, :, 1] = (u[:, 2] - u[:, 3]) / (2 * h)
    return j


def _project_ideal(camera: CameraModel, pose: Pose, pts: np.ndarray) -> np.ndarray:
    xc = pts @ pose.rotation.T + pose.translation_m
    out = xc[:, :2] / xc[:, 2:3]
    out *= (camera.fx, camera.fy)
    out += (camera.cx, camera.cy)
    return out


_POINTS: dict = {}
_CAMERAS: dict = {}


def _camera_facts(camera: CameraModel) -> tuple[np.ndarray, bool]:
    """(``camera.K`` read-only, ``camera.has_distortion``), computed once per camera object (a
    frozen dataclass: both are constants of it that the per-frame path must not rebuild)."""
    hit = _CAMERAS.get(id(camera))
    if hit is not None and hit[0] is camera:
        return hit[1], hit[2]
    if len(_CAMERAS) > 64:
        _CAMERAS.clear()
    K = camera.K
    K.setflags(write=False)
    distorted = bool(camera.has_distortion)
    _CAMERAS[id(camera)] = (camera, K, distorted)
    return K, distorted


def _target_points(target: Target) -> np.ndarray:
    """``target.points()``, computed once per target object (read-only): a per-target
    constant that the per-frame path must not rebuild."""
    hit = _POINTS.get(id(target))
    if hit is not None and hit[0] is target:
        return hit[1]
    if len(_POINTS) > 64:
        _POINTS.clear()
    pts = target.points()
    pts.setflags(write=False)
    _POINTS[id(target)] = (target, pts, {})
    return pts


def _collinear(target: Target, ids: np.ndarray) -> bool:
    """Whether these circles' centres lie on one line (then no planar pose): per target and
    set of ids, computed once (the same ids frame after frame while tracking)."""
    pts = _target_points(target)
    memo = _POINTS[id(target)][2]
    key = ids.tobytes()
    hit = memo.get(key)
    if hit is None:
        p = pts[ids, :2]
        spread = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
        hit = bool(spread[-1] < 1e-6 * max(spread[0], 1e-12))
        if len(memo) > 256:
            memo.clear()
        memo[key] = hit
    return hit


def _pose(rvec, tvec) -> Pose:
    """``Pose.from_rvec_tvec`` for a finite rotation vector (cv2.Rodrigues gives a rotation
    matrix, so Pose's own checks cannot fail: skipped on the per-frame path)."""
    return _frozen_pose(cv2.Rodrigues(rvec.reshape(3))[0], np.array(tvec, np.float64).reshape(3))


def _angle(a: Pose, b: Pose) -> float:
    """``a.angle_to(b)``: trace(a^T b) = sum of the element products."""
    return math.acos(min(max((float(np.vdot(a.rotation, b.rotation)) - 1.0) / 2.0, -1.0), 1.0))


def _refine(obj, img, K, rvec, tvec):
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-14)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec.copy(), tvec.copy(), crit)
    return rvec, tvec


def _initial_pose(obj, img, K):
    """IPPE (both solutions, the better one), falling back to SQPnP when OpenCV's IPPE
    returns NaN (it does for some exactly symmetric views). A string on failure."""
    for flags in (cv2.SOLVEPNP_IPPE, cv2.SOLVEPNP_SQPNP):
        try:
            ok, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, K, None, flags=flags)
        except cv2.error as exc:
            last = f"PnP failed: {str(exc).strip().splitlines()[-1]}"
            continue
        good = [m for m in range(len(rvecs)) if np.all(np.isfinite(rvecs[m])) and np.all(np.isfinite(tvecs[m]))]
        if ok and good:
            e = np.asarray(errs, dtype=np.float64).reshape(-1)
            m = min(good, key=lambda g: e[g] if np.isfinite(e[g]) else np.inf)
            return rvecs[m], tvecs[m]
        last = "PnP found no finite solution"
    return last


def estimate_pose(identification, target: Target, camera: CameraModel | None,
                  options: PoseOptions | None = None, *, image_xy=None, quantization=None,
                  initial: Pose | None = None) -> PoseEstimate:
    """Pose of the target from one frame's identified centroids.

    Parameters
    ----------
    identification : Identification or (K,) int ids
        Ids and raw-image centroids; with plain ids give ``image_xy``.
    target : Target
    camera : CameraModel or None
        None gives a failed estimate ("no camera info").
    options : PoseOptions, optional
    image_xy : (K, 2) float64, (x, y) raw px, optional
    quantization : (estimator, radius_px, contrast_levels or None), optional
        Whose quantization error makes the covariance floor of eq. (3) (when
        ``options.quantization_floor``): the circles' errors with their correlations
        over the grid (:func:`vps_centroid.quantization.quantization_covariance`),
        propagated through the weighted least squares of the pose.
    initial : Pose, optional
        A start for the solver (the last frame's pose, when tracking): the Levenberg-Marquardt
        refinement starts there instead of at IPPE's solutions, and falls back to them when it
        ends more than 1 px RMS from the points. Same minimum, same stopping rule, so the same
        pose to the solver's precision.

    Returns
    -------
    PoseEstimate
        Falsy with ``reason`` when no pose can be computed (fewer than
        ``min_features`` circles, no camera, a degenerate solution).

    References
    ----------
    Seed paper sections 1-2; Collins and Bartoli (2014) for IPPE.
    """
    opts = options or PoseOptions()
    if isinstance(identification, Identification):
        if not identification:
            return PoseEstimate.failed(f"no identification: {identification.reason}")
        ids = identification.ids
        raw = identification.image_xy
    else:
        ids = np.asarray(identification, dtype=np.int64).reshape(-1)
        raw = np.asarray(image_xy, dtype=np.float64).reshape(-1, 2)
        if len(raw) != len(ids):
            raise ParameterError(f"{len(ids)} ids but {len(raw)} image points")
    if camera is None:
        return PoseEstimate.failed("no camera info", ids)
    ok = np.isfinite(raw).all(axis=1) & (ids >= 0) & (ids < target.count)
    ids, raw = ids[ok], raw[ok]
    if len(ids) < opts.min_features:
        return PoseEstimate.failed(f"only {len(ids)} identified features, need {opts.min_features}", ids)
    s_ids = np.sort(ids)
    if len(ids) > 1 and not (s_ids[1:] != s_ids[:-1]).all():
        raise ParameterError("identification holds repeated ids")
    obj_all = _target_points(target)[ids]
    K, distorted = _camera_facts(camera)
    ideal = camera.undistort_pixels(raw) if distorted else raw.copy()
    if not np.isfinite(ideal).all():
        return PoseEstimate.failed("undistortion failed (points far outside the calibrated field)", ids)
    # planar points must not be collinear
    if _collinear(target, ids):
        return PoseEstimate.failed(f"the {len(ids)} identified features are collinear", ids)
    obj = obj_all.reshape(-1, 1, 3)
    compensate = opts.compensate_tilt or (opts.compensate_distortion and distorted)
    result = None
    if not distorted:
        # no lens distortion: the whole round in one compiled call (vps_centroid._kernels)
        result = _rounds_ideal(initial, ideal, obj, obj_all, K, camera, target, opts)
    elif initial is not None and np.all(np.isfinite(initial.translation_m)) and initial.translation_m[2] > 0:
        # warm start (tracking): the pose-and-correction rounds start at the last pose (its
        # corrections, one refinement per round); kept when it lands on the points
        r0 = initial.rvec.reshape(3, 1)
        t0 = np.array(initial.translation_m, np.float64).reshape(3, 1)
        if not compensate:
            r0, t0 = _refine(obj, ideal.reshape(-1, 1, 2), K, r0, t0)
        result = _rounds(r0, t0, initial if compensate else None, raw, ideal, obj, obj_all, K, camera, target,
                         opts, compensate, distorted)
        if isinstance(result, str) or not result[5] <= 1.0:
            result = None
    if result is None and distorted:
        start = _initial_pose(obj, ideal.reshape(-1, 1, 2), K)
        if isinstance(start, str):
            return PoseEstimate.failed(start, ids)
        rvec, tvec = _refine(obj, ideal.reshape(-1, 1, 2), K, *start)
        if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
            return PoseEstimate.failed("PnP refinement diverged", ids)
        result = _rounds(rvec, tvec, None, raw, ideal, obj, obj_all, K, camera, target, opts, compensate, distorted)
    if isinstance(result, str):
        return PoseEstimate.failed(result, ids)
    pose, corrected, b_t, b_d, res, rms, it, converged, at = result
    n = len(ids)
    # the final pose's Jacobian (and, without distortion, the normal matrix's inverse): those
    # of the rounds' last stopping test when it was taken at this pose
    jac = at[1] if at is not None else pose_jacobian(camera, pose, obj_all)    # (N, 2, 6)
    a = jac.reshape(2 * n, 6)
    if distorted:
        ju = _undistort_jacobians(camera, raw)                        # (N, 2, 2)
        wk = np.linalg.inv(ju @ np.transpose(ju, (0, 2, 1)))          # (N, 2, 2)
        wa = np.einsum("nab,nbj->naj", wk, jac).reshape(2 * n, 6)     # W A
        chi2 = float(np.einsum("na,nab,nb->", res, wk, res))
        # d(normal eq.)/d(raw) = A^T W Ju
        h = np.einsum("nai,nab,nbc->inc", jac, wk, ju).reshape(6, 2 * n)
    else:
        # no distortion: Ju = I and W = I, so A^T W A = A^T A (the same sums, as one product)
        wa = a
        chi2 = float(np.dot(res.ravel(), res.ravel()))
        h = a.T
    dof = 2 * n - 6
    if opts.sigma_px is not None:
        sigma, source = float(opts.sigma_px), "given"
    elif dof > 0:
        sigma, source = math.sqrt(chi2 / dof), "residuals"
    else:
        sigma, source = float("nan"), "residuals"
    try:
        # the normal matrix A^T W A is only formed when the rounds did not leave its inverse
        ninv = at[2] if at is not None and not distorted else np.linalg.inv(a.T @ wa)
    except np.linalg.LinAlgError:
        return PoseEstimate.failed("pose is unobservable from these features (singular normal matrix)", ids)
    floor = np.zeros((6, 6))
    sq = 0.0
    if opts.quantization_floor and quantization is not None:
        from .quantization import quantization_floor

        q_est, q_r, q_c = quantization
        # g Q g^T for the (2N, 2N) raw px^2 quantization covariance Q (quantization_covariance)
        floor, sq = quantization_floor(q_est, q_r, raw, ninv @ h, q_c)
    if opts.target_tolerance_m > 0:
        # circle k off by dX (in the target plane) moves its ideal point by J_X dX, J_X = d/dt R[:, :2];
        # the weighted least squares maps that through G = N^-1 A^T W
        jx = jac[:, :, :3] @ pose.rotation[:, :2]                     # (N, 2, 2) px per m
        wk_ = wk if distorted else np.broadcast_to(np.eye(2), (n, 2, 2))
        b = np.einsum("nai,nab,nbc,ndc,nde,nej->ij", jac, wk_, jx, jx, wk_, jac)
        floor = floor + opts.target_tolerance_m ** 2 * (ninv @ b @ ninv)
    # per frame: the residuals' sigma (which sees the independent part of quantization) plus
    # the floor (which holds it too, and the part shared by neighbouring circles the residuals
    # cannot see): conservative by at most sigma_q^2 (A^T W A)^-1
    cov = sigma ** 2 * ninv + floor
    if opts.common_shift_sigma_px > 0:
        # a shift s of the whole raw image moves ideal point k by J_k s; the pose moves by G J s
        g = ninv @ h.reshape(6, n, 2).sum(axis=1)                     # (6, 2)
        cov = cov + opts.common_shift_sigma_px ** 2 * (g @ g.T)
    cov = 0.5 * (cov + cov.T)
    return PoseEstimate(pose, cov, rms, sigma, source, ids, corrected, res, it, bool(converged), None,
                        b_t, b_d, 0.5 * (floor + floor.T), sq)


_ROUND_FAILED = {1: "pose and correction did not converge (non-finite)",
                 2: "pose is unobservable from these features (singular normal matrix)",
                 3: "PnP refinement diverged", 4: "PnP put the target behind the camera"}


def _frozen_pose(rot: np.ndarray, t: np.ndarray) -> Pose:
    """A Pose of a rotation matrix the solver built (products of exact rotations: Pose's own
    checks cannot fail, skipped on the per-frame path)."""
    rot.setflags(write=False)
    t.setflags(write=False)
    pose = object.__new__(Pose)
    object.__setattr__(pose, "rotation", rot)
    object.__setattr__(pose, "translation_m", t)
    return pose


def _rounds_ideal(initial, ideal, obj, obj_all, K, camera, target, opts):
    """``_rounds`` for a camera without distortion, in one call of the compiled kernel
    (:func:`vps_centroid._kernels.pose_rounds`: Levenberg-Marquardt, the tilt bias, the
    Jacobian and the normal matrix, in place of ``solvePnPRefineLM`` + ``tilt_bias_px`` +
    ``pose_jacobian`` + ``_project_ideal``). From ``initial`` (a warm start, kept when it
    ends within 1 px RMS of the points) or else IPPE's pose: ``_rounds``' result, or a
    string saying why there is none."""
    from . import _kernels

    fx, fy, cx, cy = camera.fx, camera.fy, camera.cx, camera.cy
    tilt = bool(opts.compensate_tilt)
    starts = []
    if initial is not None and np.isfinite(initial.translation_m).all() and initial.translation_m[2] > 0:
        starts.append((initial.rotation, initial.translation_m, not tilt, True))
    starts.append((None, None, True, False))
    for rot0, t0, refine_first, warm in starts:
        if rot0 is None:
            start = _initial_pose(obj, ideal.reshape(-1, 1, 2), K)
            if isinstance(start, str):
                return start
            rot0, t0 = cv2.Rodrigues(start[0].reshape(3))[0], start[1].reshape(3)
        rot = np.array(rot0, np.float64)
        t = np.array(t0, np.float64).reshape(3)
        status, it, converged, corrected, b_t, res, rms, jac, ninv = _kernels.pose_rounds(
            fx, fy, cx, cy, rot, t, obj_all, ideal, float(target.radius_m), tilt, refine_first,
            opts.max_iterations, float(opts.tolerance_m), float(opts.tolerance_rad))
        if warm and (status != 0 or not rms <= 1.0):
            continue
        if status != 0:
            return _ROUND_FAILED[status]
        pose = _frozen_pose(rot, t)
        at = (pose, jac, ninv) if np.isfinite(ninv).all() else None
        return pose, corrected, b_t, np.zeros_like(b_t), res, rms, it, bool(converged), at
    return "PnP found no pose"


def _rounds(rvec, tvec, pose, raw, ideal, obj, obj_all, K, camera, target, opts, compensate, distorted):
    """Pose-and-correction rounds from (rvec, tvec) (``pose``: the same as a Pose, or None)
    until the pose moves less than the tolerance: (pose, corrected, b_t, b_d, residuals, rms,
    rounds, converged), or a string saying why not.

    A round whose corrections (recomputed at its new pose) changed so little that the next
    refinement would move the pose by less than half the tolerance (to first order: the
    least-squares step of the change) ends the loop too: that round would be the stopping
    rule's last, so it is skipped. That is what makes a warm start (the last frame's pose)
    cost one refinement."""
    n = len(obj_all)
    b_t = np.zeros((n, 2))
    b_d = np.zeros((n, 2))
    corrected = ideal
    converged = not compensate
    it = 1
    at = None                  # (pose, its Jacobian, (A^T A)^-1) of the last stopping test
    if pose is None:
        pose = _pose(rvec, tvec)

    def corrections(p):
        bd = distortion_bias_px(camera, p, obj_all, target.radius_m) if opts.compensate_distortion and distorted \
            else b_d
        c = camera.undistort_pixels(raw - bd) if opts.compensate_distortion and distorted else ideal
        bt = b_t
        if opts.compensate_tilt:
            bt = tilt_bias_px(camera, p, obj_all, target.radius_m)
            c = c - bt
        return c, bt, bd

    if not converged and it < opts.max_iterations and pose.translation_m[2] > 0:
        corrected, b_t, b_d = corrections(pose)
    while not converged and it < opts.max_iterations:
        if pose.translation_m[2] <= 0:
            break
        r2, t2 = _refine(obj, corrected.reshape(-1, 1, 2), K, rvec, tvec)
        if not (np.all(np.isfinite(r2)) and np.all(np.isfinite(t2)) and np.all(np.isfinite(corrected))):
            return "pose and correction did not converge (non-finite)"
        p2 = _pose(r2, t2)
        dr = _angle(p2, pose)
        dt = float(np.linalg.norm(t2.reshape(3) - tvec.reshape(3)))
        rvec, tvec, pose = r2, t2, p2
        it += 1
        converged = dr < opts.tolerance_rad and dt < opts.tolerance_m
        if converged or it >= opts.max_iterations or pose.translation_m[2] <= 0:
            break
        c2, bt2, bd2 = corrections(pose)
        if not np.all(np.isfinite(c2)):
            return "pose and correction did not converge (non-finite)"
        # the next refinement's step, to first order: the least-squares pose change that the
        # corrections' change asks for (G = (A^T A)^-1 A^T); under half the tolerance, the round
        # it would take is the stopping rule's last one, so it is not taken
        # (normal equations: the 6 x 6 inverse is the covariance's own, kept for it below when
        # this pose is the last)
        jac = pose_jacobian(camera, pose, obj_all)
        a = jac.reshape(-1, 6)
        try:
            ninv = np.linalg.inv(a.T @ a)
        except np.linalg.LinAlgError:
            return "pose is unobservable from these features (singular normal matrix)"
        step = ninv @ (a.T @ (c2 - corrected).reshape(-1))
        at = (pose, jac, ninv)
        corrected, b_t, b_d = c2, bt2, bd2
        converged = (float(np.linalg.norm(step[3:])) < 0.5 * opts.tolerance_rad
                     and float(np.linalg.norm(step[:3])) < 0.5 * opts.tolerance_m)
    if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
        return "PnP refinement diverged"
    if pose.translation_m[2] <= 0:
        return "PnP put the target behind the camera"
    res = corrected - _project_ideal(camera, pose, obj_all)
    rms = float(np.sqrt(np.dot(res.ravel(), res.ravel()) / n))
    return pose, corrected, b_t, b_d, res, rms, it, converged, (at if at is not None and at[0] is pose else None)


@dataclass(frozen=True)
class TrackStep:
    """What :meth:`PoseTracker.process` made of one frame."""

    identification: Identification
    estimate: PoseEstimate
    averaged: object = None          # AveragedPose when a block completed, else None
    block_restarted: bool = False


class PoseTracker:
    """Per-frame identification, pose and block averaging for a stream of frames: the one
    implementation the live node and ``vps_analysis pose`` share.

    Parameters
    ----------
    target : Target
    camera : CameraModel or None
        May be set later (:attr:`camera`); frames before it give "no camera info".
    options : PoseOptions, optional
    block_size : int
        Frames per averaged pose (the paper's M of section 3.2.2).
    move_threshold_m, move_threshold_rad : float
        A frame whose pose differs from the first frame since the last restart by more
        than this starts a new block (and drops the autocorrelation history), so averages never
        straddle a move.
    image_size : (width, height), optional
        For identification of partial views (defaults to the camera's size).
    reidentify_every : int
        Frames between full identifications (1: every frame); between them the previous
        frame's labelling is carried over where it holds (same blobs, each within a quarter
        pitch of where it was: :func:`vps_centroid.identify.reidentify`).
    consistency : ConsistencyOptions, optional
        The test every pose passes before it is reported (:mod:`vps_centroid.consistency`:
        enough features spread over the target, the target's circle size at that pose,
        a reprojection RMS the noise allows); a pose failing it is "no pose" with the reason.
    """

    def __init__(self, target: Target, camera: CameraModel | None = None, options: PoseOptions | None = None,
                 *, block_size: int = 32, move_threshold_m: float = 2e-4,
                 move_threshold_rad: float = math.radians(0.05), history_blocks: int = 8,
                 consistency=None, max_candidates: int | None = None, reidentify_every: int = 30):
        from .averaging import BlockAverager
        from .consistency import ConsistencyOptions

        if not (move_threshold_m > 0 and move_threshold_rad > 0):
            raise ParameterError(f"move thresholds must be > 0, got {move_threshold_m!r}, {move_threshold_rad!r}")
        self.target = target
        self.camera = camera
        self.options = options or PoseOptions()
        self.move_threshold_m = float(move_threshold_m)
        self.move_threshold_rad = float(move_threshold_rad)
        self.averager = BlockAverager(block_size, history_blocks=history_blocks)
        self.previous: Identification | None = None
        self._block_first: Pose | None = None
        self.consistency = consistency or ConsistencyOptions()
        #: more candidate circles than this and identification is not tried (its cost
        #: grows with them; a target image shows at most its own circles and some clutter)
        self.max_candidates = int(max_candidates) if max_candidates is not None else 4 * target.count + 200
        self._floors: list = []
        #: frames between full identifications; between them the previous frame's labelling is
        #: carried over where it holds (:func:`vps_centroid.identify.reidentify`); 1: every frame
        self.reidentify_every = int(reidentify_every)
        self._since_identify = 0
        self._last_pose = None
        if self.options.quantization_floor:
            from . import quantization

            quantization.warm_up()          # its imports (scipy) off the first frame's path

    def reset(self) -> None:
        self.previous = None
        self._last_pose = None
        self._block_first = None
        self.averager.reset()
        self._floors = []

    @staticmethod
    def _quantization(features, ident):
        """(estimator, median measured radius px, contrast levels) of this frame's circles,
        for the quantization floor; None when unknown."""
        est = getattr(features, "estimator", None)
        area = getattr(features, "area", None)
        levels = getattr(features, "levels", None)
        if est is None or area is None or not len(ident.feature_index):
            return None
        a = np.asarray(area, np.float64)[np.asarray(ident.feature_index)]
        a = a[np.isfinite(a) & (a > 0)]
        if not len(a):
            return None
        from .consistency import _median_finite

        r = math.sqrt(_median_finite(a) / math.pi)
        contrast = abs(levels.foreground - levels.background) if levels is not None else None
        r = min(max(r, 0.5), 500.0)
        from .quantization import prefetch

        prefetch(est, r, contrast)          # the neighbouring keys, off this thread
        return est, r, contrast

    def process(self, features, *, stamp_s: float = float("nan"), searched: bool | None = None) -> TrackStep:
        """One frame's features (``extract`` output) -> identification, pose, maybe an average.

        ``searched``: whether the features come from a search of the whole image (True) or
        from tracking (False; :attr:`vps_centroid.track.FeatureTracker.last_full`). Given, the
        labelling is identified afresh exactly on searched frames (and whenever it cannot be
        carried over), instead of every ``reidentify_every`` frames: a tracker whose safety
        net is spread over the frames then costs no frame a full identification while
        tracking holds."""
        from .consistency import check_pose
        from .identify import identify, reidentify

        size = (self.camera.width, self.camera.height) if self.camera is not None else None
        n_cand = len(getattr(features, "xy", features))
        if n_cand > self.max_candidates:
            ident = Identification.failed(f"{n_cand} candidate circles, more than the {self.max_candidates} "
                                          f"looked at for a {self.target.rows} x {self.target.cols} target",
                                          unmatched=n_cand)
            return TrackStep(ident, PoseEstimate.failed(f"no identification: {ident.reason}"))
        ident = None
        carry = (not searched) if searched is not None else (
            self.reidentify_every > 1 and self._since_identify < self.reidentify_every)
        if carry:
            ident = reidentify(features, self.previous)          # the previous labelling, when it holds
        carried = ident is not None
        self._since_identify = 1 if ident is None else self._since_identify + 1
        try:
            if ident is None:
                with np.errstate(invalid="ignore", divide="ignore", over="ignore"):   # degenerate fits give NaN
                    ident = identify(features, self.target, image_size=size, previous=self.previous,
                                     min_features=self.options.min_features)
        except (np.linalg.LinAlgError, cv2.error, FloatingPointError) as exc:   # degenerate blobs
            ident = Identification.failed(f"identification failed on degenerate blobs: {type(exc).__name__}: "
                                          f"{str(exc)[:80]}", unmatched=len(getattr(features, "xy", features)))
        if ident:
            self.previous = ident
        quant = self._quantization(features, ident) if ident and self.options.quantization_floor else None
        try:
            warm = self._last_pose if carried else None           # PnP warm start while tracking
            est = estimate_pose(ident, self.target, self.camera, self.options, quantization=quant, initial=warm)
        except (ParameterError, PoseError, cv2.error) as exc:     # a stream must not stop on one frame
            est = PoseEstimate.failed(f"pose failed: {exc}", ident.ids)
        if est:
            why = check_pose(est, ident, features if hasattr(features, "area") else None, self.target,
                             self.camera, self.consistency)
            if why is not None:
                self.previous = None           # an inconsistent labelling must not steer the next frame
                est = PoseEstimate.failed(f"inconsistent pose: {why}", est.ids)
        self._last_pose = est.pose if est else None
        if not est:
            return TrackStep(ident, est)
        restarted = False
        if self._block_first is not None:
            d = est.pose.translation_m - self._block_first.translation_m
            moved = (math.sqrt(float(d.dot(d))) > self.move_threshold_m         # np.linalg.norm's own sum
                     or est.pose.angle_to(self._block_first) > self.move_threshold_rad)
            if moved:
                self.averager.reset()
                self._floors = []
                self._block_first = None
                restarted = True
        if self._block_first is None:
            self._block_first = est.pose
        self._floors.append(est.floor_covariance)
        avg = self.averager.add(est.position_m, est.quaternion, stamp_s=stamp_s, rms_px=est.reprojection_rms_px)
        if avg is not None:
            # eq. (3): the block's scatter is the jitter averaged down; quantization and the
            # target's tolerance stay whatever the number of frames
            floor = np.mean(self._floors[-avg.n_frames:], axis=0)
            self._floors = []
            avg = dataclasses.replace(avg, covariance=avg.covariance + floor, floor_covariance=floor)
        return TrackStep(ident, est, avg, restarted)
