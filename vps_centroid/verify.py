"""Verification of a manipulator by its wrist camera: the robot's reported tool poses held
against the camera's measurement of them (seed paper section 1: the VPS's purpose).

At every *station* (the robot at rest at a commanded pose) the camera's block-averaged
``camera_T_target`` and the hand-eye transforms give the wrist's actual pose in base,
``base_T_wrist = Y . camera_T_target^-1 . X^-1`` (:mod:`vps_centroid.handeye`). Then

accuracy
    per station, actual minus reported: position (m, base axes) and rotation (rad, about
    the base axes); uncertainty = camera jitter (the block mean's covariance) + the error
    averaging leaves (quantization: ``Station.systematic_covariance``) + calibration (the
    hand-eye covariance; common to all stations, so a systematic error);
repeatability
    stations sharing a label are returns to one commanded pose: the spread of their actual
    poses about their mean (the calibration cancels: camera part only);
incremental motion
    consecutive stations whose commanded step is small: measured step minus commanded step
    (jitter and quantization of both ends; the calibration's effect on a small step is
    second order and left out).

Per requirement (the FTS's, :data:`FTS_REQUIREMENTS`) the verdict is whether the
measurement can verify it: ``can verify`` when the expanded uncertainty (k = 2) is at most
a quarter of the tolerance (a 4:1 test uncertainty ratio), ``marginal`` when it is at most
the tolerance, else ``cannot``; and the number of images M that averaging needs to reach
4:1, from the measured per-frame jitter and its correlation (the block's effective sample
size: ``u(M)^2 = u_1^2 c / M``, ``c = n / n_eff`` of the station's block; section 3.2.2,
:mod:`vps_centroid.averaging`).

References
----------
Seed paper section 1 (FTS requirements: accuracy +-1.0 in / +-3 deg, incremental motion
0.001 in / 0.01 deg, repeatability +-0.005 in / +-0.05 deg); ISO/IEC Guide 98-3 (GUM,
expanded uncertainty); ANSI/NCSL Z540.3 (4:1 test uncertainty ratio).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from .errors import ParameterError
from .geometry import Pose
from .handeye import implied_error_jacobians, implied_robot_poses, inverse, pose_error

__all__ = ["Requirement", "FTS_REQUIREMENTS", "Station", "Verdict", "VerifyResult", "verify", "fit_joint_offsets",
           "JointFit", "LiveVerifier", "LiveDeviation"]

INCH_M = 0.0254


@dataclass(frozen=True)
class Requirement:
    """A tolerance on position (m) and on rotation (rad), per axis (+-)."""

    name: str
    position_m: float
    rotation_rad: float
    text: str = ""


FTS_REQUIREMENTS = (
    Requirement("accuracy", 1.0 * INCH_M, math.radians(3.0), "+-1.0 in, +-3 deg"),
    Requirement("incremental", 0.001 * INCH_M, math.radians(0.01), "0.001 in, 0.01 deg"),
    Requirement("repeatability", 0.005 * INCH_M, math.radians(0.05), "+-0.005 in, +-0.05 deg"),
)


@dataclass(frozen=True)
class Station:
    """The robot at rest at one commanded pose, seen by the camera.

    Attributes
    ----------
    label : str
        Stations with one label are returns to the same commanded pose.
    reported : Pose
        ``base_T_wrist`` the robot reports (or was commanded to).
    camera_pose : Pose
        Block-averaged ``camera_T_target``.
    camera_covariance : (6, 6) float64
        Of the mean (:class:`vps_centroid.averaging.AveragedPose.covariance`).
    frame_covariance : (6, 6) float64
        Per-frame scatter (``scatter_covariance``): the jitter of one image.
    n_frames : int
    n_eff : float
        Effective sample size of the block (``n_frames`` for white jitter).
    stamp_s : float
    joints_rad : (J,) float64 or None
        Commanded joint angles, when known (for :func:`fit_joint_offsets`).
    systematic_covariance : (6, 6) float64 or None
        What averaging does not remove: the covariance of the pose fitted to the station's
        time-averaged centroids, from its residuals (quantization, the part of the seed
        paper's sigma_q that is fixed while the target is; eq. 3). Enters accuracy and
        incremental motion (a step moves the circles to new sub-pixel phases), not
        repeatability (a return to the same pose meets the same error).
    """

    label: str
    reported: Pose
    camera_pose: Pose
    camera_covariance: np.ndarray
    frame_covariance: np.ndarray
    n_frames: int
    n_eff: float
    stamp_s: float = float("nan")
    joints_rad: np.ndarray | None = None
    systematic_covariance: np.ndarray | None = None

    @classmethod
    def from_average(cls, label: str, reported: Pose, averaged, *, joints_rad=None,
                     systematic_covariance=None) -> "Station":
        """From a :class:`vps_centroid.averaging.AveragedPose` (n_eff: the smallest of its
        per-component effective sample sizes, the conservative one)."""
        neff = float(np.min(averaged.n_effective)) if np.all(np.isfinite(averaged.n_effective)) \
            else float(averaged.n_frames)
        return cls(str(label), reported, averaged.pose, np.asarray(averaged.covariance),
                   np.asarray(averaged.scatter_covariance), int(averaged.n_frames), neff, float(averaged.stamp_s),
                   None if joints_rad is None else np.asarray(joints_rad, dtype=np.float64),
                   None if systematic_covariance is None else np.asarray(systematic_covariance, dtype=np.float64))


@dataclass(frozen=True)
class Verdict:
    """Whether a requirement can be verified with this camera at this range."""

    requirement: Requirement
    u_position_m: float
    u_rotation_rad: float
    verdict: str
    images_needed: int | None
    images_now: float
    limited_by: str
    measured_position_m: float = float("nan")
    measured_rotation_rad: float = float("nan")
    meets: bool | None = None

    def to_dict(self) -> dict:
        r = self.requirement
        return {"requirement": r.name, "tolerance": r.text, "tolerance_mm": 1e3 * r.position_m,
                "tolerance_deg": math.degrees(r.rotation_rad),
                "standard_uncertainty_mm": 1e3 * self.u_position_m,
                "standard_uncertainty_deg": math.degrees(self.u_rotation_rad),
                "expanded_uncertainty_k2_mm": 2e3 * self.u_position_m,
                "expanded_uncertainty_k2_deg": 2 * math.degrees(self.u_rotation_rad),
                "verdict": self.verdict, "images_needed_M": self.images_needed, "images_averaged_now": self.images_now,
                "limited_by": self.limited_by, "measured_worst_mm": 1e3 * self.measured_position_m,
                "measured_worst_deg": math.degrees(self.measured_rotation_rad), "robot_meets_it": self.meets}


@dataclass(frozen=True)
class VerifyResult:
    accuracy: list
    repeatability: list
    incremental: list
    verdicts: tuple
    measured: tuple
    joint_fit: object = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        out = {"accuracy": self.accuracy, "repeatability": self.repeatability, "incremental": self.incremental,
               "verdicts": [v.to_dict() for v in self.verdicts],
               "frames": "positions in base (mm), rotations about the base axes (deg)"}
        if self.joint_fit is not None:
            out["joint_fit"] = self.joint_fit.to_dict()
        out.update(self.extra)
        return out


def _std(cov):
    s = np.sqrt(np.clip(np.diag(cov), 0, None))
    return s[:3], s[3:]


def _verdict(req, u_p, u_r, u_cam1_p, u_cam1_r, u_fix_p, u_fix_r, c_inflate, n_now, scale,
             worst_p=float("nan"), worst_r=float("nan"), fixed_name="calibration"):
    """Verdict and the images needed for 4:1 (scale: how camera variances combine, e.g. 2 for a
    difference of two stations)."""
    lim_p, lim_r = req.position_m / 8.0, req.rotation_rad / 8.0           # 2u <= tol/4
    if u_p <= lim_p and u_r <= lim_r:
        verdict = "can verify"
    elif 2 * u_p <= req.position_m and 2 * u_r <= req.rotation_rad:
        verdict = "marginal"
    else:
        verdict = "cannot"
    need = []
    limited = "camera jitter"
    for u1, uf, lim in ((u_cam1_p, u_fix_p, lim_p), (u_cam1_r, u_fix_r, lim_r)):
        room = lim ** 2 - uf ** 2
        if room <= 0:
            need.append(None)
            limited = fixed_name
            continue
        need.append(max(1, math.ceil(scale * u1 ** 2 * c_inflate / room)))
    m = None if any(n is None for n in need) else max(need)
    meets = None
    if math.isfinite(worst_p) and verdict != "cannot":
        meets = bool(worst_p <= req.position_m and worst_r <= req.rotation_rad)
    return Verdict(req, u_p, u_r, verdict, m, n_now, limited, worst_p, worst_r, meets)


def verify(stations, x: Pose, y: Pose, covariance_xy: np.ndarray, *, mount: str = "wrist",
           requirements=FTS_REQUIREMENTS, step_max_m: float = 0.005, step_max_rad: float = math.radians(0.5),
           arm=None) -> VerifyResult:
    """Accuracy, repeatability and incremental motion of a robot against its wrist camera.

    Parameters
    ----------
    stations : sequence of Station, in time order
    x, y : Pose
        Hand-eye transforms (:class:`vps_centroid.handeye.HandEyeResult` ``x``, ``y``).
    covariance_xy : (12, 12) float64
        Their covariance (the image-clustered one is the honest choice on real robots).
    mount : {"wrist", "static"}
    requirements : sequence of Requirement named accuracy, incremental, repeatability
    step_max_m, step_max_rad : float
        Consecutive stations whose commanded step is below both are an incremental step.
    arm : SerialArm or None
        With joint angles in the stations, also fit joint offsets (:func:`fit_joint_offsets`).

    Returns
    -------
    VerifyResult
    """
    st = list(stations)
    if not st:
        raise ParameterError("verify needs at least one station")
    cov_xy = np.asarray(covariance_xy, dtype=np.float64).reshape(12, 12)
    acc, meas, jcs = [], [], []
    u_cal, u_cam, u_cam1, u_sys, cinf = [], [], [], [], []
    for s in st:
        e, jc, jx = implied_error_jacobians(x, y, s.reported, s.camera_pose, mount)
        c_cam = jc @ s.camera_covariance @ jc.T
        c_cal = jx @ cov_xy @ jx.T
        c_one = jc @ s.frame_covariance @ jc.T
        c_sys = jc @ s.systematic_covariance @ jc.T if s.systematic_covariance is not None else np.zeros((6, 6))
        u_sys.append(_std(c_sys))
        jcs.append(jc)
        meas.append(implied_robot_poses(x, y, [s.camera_pose], mount)[0])
        sp_cam, sr_cam = _std(c_cam)
        sp_cal, sr_cal = _std(c_cal)
        u_cam.append((sp_cam, sr_cam))
        u_cal.append((sp_cal, sr_cal))
        u_cam1.append(_std(c_one))
        cinf.append(s.n_frames / s.n_eff if s.n_eff > 0 else float("inf"))
        sp, sr = _std(c_cam + c_cal + c_sys)
        acc.append({"label": s.label, "stamp_s": s.stamp_s, "frames": s.n_frames, "n_eff": s.n_eff,
                    "position_error_mm": (1e3 * e[:3]).tolist(), "position_error_norm_mm": 1e3 * np.linalg.norm(e[:3]),
                    "rotation_error_deg": np.rad2deg(e[3:]).tolist(),
                    "rotation_error_norm_deg": math.degrees(np.linalg.norm(e[3:])),
                    "position_std_mm": (1e3 * sp).tolist(), "rotation_std_deg": np.rad2deg(sr).tolist(),
                    "position_std_camera_mm": (1e3 * sp_cam).tolist(),
                    "position_std_calibration_mm": (1e3 * sp_cal).tolist(),
                    "rotation_std_camera_deg": np.rad2deg(sr_cam).tolist(),
                    "rotation_std_calibration_deg": np.rad2deg(sr_cal).tolist()})
    errs = np.array([[*a["position_error_mm"], *a["rotation_error_deg"]] for a in acc])

    # repeatability: returns to one commanded pose
    rep = []
    groups: dict[str, list[int]] = {}
    for k, s in enumerate(st):
        groups.setdefault(s.label, []).append(k)
    for label, idx in groups.items():
        if len(idx) < 2:
            continue
        p = np.array([meas[k].translation_m for k in idx])
        pm = p.mean(axis=0)
        ref = meas[idx[0]]
        rots = np.array([pose_error(ref, meas[k])[1] for k in idx])
        rm = rots.mean(axis=0)
        dp = p - pm
        dr = rots - rm
        up = np.sqrt(np.mean([u_cam[k][0] ** 2 for k in idx], axis=0))
        ur = np.sqrt(np.mean([u_cam[k][1] ** 2 for k in idx], axis=0))
        rep.append({"label": label, "returns": len(idx),
                    "position_spread_max_mm": (1e3 * np.max(np.abs(dp), axis=0)).tolist(),
                    "position_std_mm": (1e3 * dp.std(axis=0, ddof=1)).tolist(),
                    "rotation_spread_max_deg": np.rad2deg(np.max(np.abs(dr), axis=0)).tolist(),
                    "rotation_std_deg": np.rad2deg(dr.std(axis=0, ddof=1)).tolist(),
                    "camera_std_per_visit_mm": (1e3 * up).tolist(),
                    "camera_std_per_visit_deg": np.rad2deg(ur).tolist(),
                    "reported_spread_mm": 1e3 * float(np.max(np.linalg.norm(
                        [st[k].reported.translation_m - st[idx[0]].reported.translation_m for k in idx], axis=1)))})

    # incremental motion: small consecutive commanded steps
    inc = []
    for k in range(len(st) - 1):
        a, b = st[k], st[k + 1]
        cmd_dp, cmd_dr = pose_error(a.reported, b.reported)
        if not (np.linalg.norm(cmd_dp) <= step_max_m and np.linalg.norm(cmd_dr) <= step_max_rad):
            continue
        if np.linalg.norm(cmd_dp) == 0 and np.linalg.norm(cmd_dr) == 0:
            continue
        m_dp, m_dr = pose_error(meas[k], meas[k + 1])
        up = np.sqrt(u_cam[k][0] ** 2 + u_cam[k + 1][0] ** 2 + u_sys[k][0] ** 2 + u_sys[k + 1][0] ** 2)
        ur = np.sqrt(u_cam[k][1] ** 2 + u_cam[k + 1][1] ** 2 + u_sys[k][1] ** 2 + u_sys[k + 1][1] ** 2)
        inc.append({"from": a.label, "to": b.label, "commanded_step_mm": (1e3 * cmd_dp).tolist(),
                    "commanded_step_deg": np.rad2deg(cmd_dr).tolist(),
                    "measured_step_mm": (1e3 * m_dp).tolist(), "measured_step_deg": np.rad2deg(m_dr).tolist(),
                    "step_error_mm": (1e3 * (m_dp - cmd_dp)).tolist(),
                    "step_error_deg": np.rad2deg(m_dr - cmd_dr).tolist(),
                    "step_error_std_mm": (1e3 * up).tolist(), "step_error_std_deg": np.rad2deg(ur).tolist()})

    # verdicts: worst axis of the typical station
    def worst(arrs, i):
        return float(np.median([np.max(a[i]) for a in arrs]))

    cam_p, cam_r = worst(u_cam, 0), worst(u_cam, 1)
    cal_p, cal_r = worst(u_cal, 0), worst(u_cal, 1)
    sys_p, sys_r = worst(u_sys, 0), worst(u_sys, 1)
    one_p, one_r = worst(u_cam1, 0), worst(u_cam1, 1)
    c_inf = float(np.median(cinf))
    n_now = float(np.median([s.n_frames for s in st]))
    reqs = {r.name: r for r in requirements}
    verdicts = []
    if "accuracy" in reqs:
        wp = float(np.max(np.abs(errs[:, :3]))) * 1e-3
        wr = math.radians(float(np.max(np.abs(errs[:, 3:]))))
        fix_p, fix_r = math.hypot(cal_p, sys_p), math.hypot(cal_r, sys_r)
        verdicts.append(_verdict(reqs["accuracy"], math.hypot(cam_p, fix_p), math.hypot(cam_r, fix_r), one_p, one_r,
                                 fix_p, fix_r, c_inf, n_now, 1.0, wp, wr, "calibration (hand-eye) and quantization"))
    if "incremental" in reqs:
        wp = max((np.max(np.abs(i["step_error_mm"])) for i in inc), default=float("nan")) * 1e-3
        wr = math.radians(max((np.max(np.abs(i["step_error_deg"])) for i in inc), default=float("nan")))
        verdicts.append(_verdict(reqs["incremental"], math.sqrt(2) * math.hypot(cam_p, sys_p),
                                 math.sqrt(2) * math.hypot(cam_r, sys_r), one_p, one_r, math.sqrt(2) * sys_p,
                                 math.sqrt(2) * sys_r, c_inf, n_now, 2.0, wp, wr, "quantization (fixed per pose)"))
    if "repeatability" in reqs:
        wp = max((np.max(r["position_spread_max_mm"]) for r in rep), default=float("nan")) * 1e-3
        wr = math.radians(max((np.max(r["rotation_spread_max_deg"]) for r in rep), default=float("nan")))
        verdicts.append(_verdict(reqs["repeatability"], cam_p, cam_r, one_p, one_r, 0.0, 0.0, c_inf, n_now, 1.0,
                                 wp, wr))
    fit = None
    if arm is not None and all(s.joints_rad is not None for s in st):
        fit = fit_joint_offsets(arm, st, x, y, mount=mount)
    return VerifyResult(acc, rep, inc, tuple(verdicts), tuple(meas), fit)


@dataclass(frozen=True)
class JointFit:
    """Joint offsets that explain the camera's view of the robot (with X, Y refitted)."""

    joints: tuple
    offsets_rad: np.ndarray
    std_rad: np.ndarray
    rms_before: float
    rms_after: float

    def to_dict(self) -> dict:
        return {"joints": list(self.joints), "offsets_deg": np.rad2deg(self.offsets_rad).tolist(),
                "std_deg": np.rad2deg(self.std_rad).tolist(),
                "whitened_rms_before": self.rms_before, "whitened_rms_after": self.rms_after,
                "significant": [int(j) for j, o, s in zip(self.joints, self.offsets_rad, self.std_rad)
                                if abs(o) > 4 * s]}


def _whitener(cov: np.ndarray) -> np.ndarray:
    """W with W C W^T = I on C's range; eigenvalues floored at 1e-8 of the largest (a block of
    few frames gives a nearly singular covariance)."""
    c = 0.5 * (np.asarray(cov, dtype=np.float64) + np.asarray(cov, dtype=np.float64).T)
    if not np.all(np.isfinite(c)):
        raise ParameterError("a station's camera covariance is not finite")
    lam, v = np.linalg.eigh(c)
    lam = np.maximum(lam, max(float(lam.max()), 1e-30) * 1e-8)
    return (v / np.sqrt(lam)).T


def fit_joint_offsets(arm, stations, x: Pose, y: Pose, *, mount: str = "wrist", joints=None) -> JointFit:
    """Joint zero offsets of ``arm`` (nominal DH) that, with X and Y refitted, best explain
    the camera poses of the stations (residuals whitened by each station's covariance).

    The first and last joints' offsets are indistinguishable from a rotation of Y and X and
    are left out by default (``joints``: the indices fitted).
    """
    from .handeye import _perturb

    st = list(stations)
    j_idx = tuple(range(1, arm.joints - 1)) if joints is None else tuple(int(j) for j in joints)
    chol = [_whitener(s.camera_covariance + (s.systematic_covariance if s.systematic_covariance is not None else 0.0))
            for s in st]

    def res(p):
        xx = _perturb(x, p[:6])
        yy = _perturb(y, p[6:12])
        dq = np.zeros(arm.joints)
        dq[list(j_idx)] = p[12:]
        out = []
        for s, w in zip(st, chol):
            b = arm.forward(np.asarray(s.joints_rad) + dq)
            m = inverse(b) if mount == "wrist" else b
            pred = inverse(xx).compose(m).compose(yy)
            dt, dr = pose_error(s.camera_pose, pred)
            out.append(w @ np.concatenate([dt, dr]))
        return np.concatenate(out)

    p0 = np.zeros(12 + len(j_idx))
    r0 = res(np.concatenate([np.zeros(12), np.zeros(len(j_idx))]))
    # X, Y alone first (the hand-eye fit on this data may differ), then with the joints
    sol = least_squares(res, p0, method="lm", x_scale="jac", xtol=1e-14, ftol=1e-14, max_nfev=5000)
    jac = sol.jac
    dof = max(1, len(sol.fun) - len(p0))
    s2 = float(sol.fun @ sol.fun / dof)
    cov = np.linalg.pinv(jac.T @ jac) * max(s2, 1.0)
    return JointFit(j_idx, sol.x[12:], np.sqrt(np.diag(cov))[12:], float(np.sqrt(np.mean(r0 ** 2))),
                    float(np.sqrt(np.mean(sol.fun ** 2))))


@dataclass(frozen=True)
class LiveDeviation:
    """One camera pose turned into the tool's measured pose and its deviation.

    Attributes
    ----------
    stamp_ns : int
        The image's stamp.
    measured : Pose
        ``base_T_wrist`` from the camera.
    reported : Pose
        The robot's pose interpolated to ``stamp_ns``.
    position_error_m : (3,) float64, base axes
    rotation_error_rad : (3,) float64, rotation vector about the base axes
    """

    stamp_ns: int
    measured: Pose
    reported: Pose
    position_error_m: np.ndarray
    rotation_error_rad: np.ndarray


class LiveVerifier:
    """The live path's core (``verify_node``): robot poses in, camera poses in, for every
    camera pose the camera-measured tool pose in base and its deviation from the robot's
    pose interpolated to the image stamp.

    A camera pose newer than the last robot pose waits (at most ``max_pending``) until a
    robot pose after its stamp arrives; one older than the robot buffer, or between robot
    poses more than ``max_gap_ns`` apart, is rejected with its reason.

    Parameters
    ----------
    x, y : Pose
        Hand-eye transforms; ``mount`` as :mod:`vps_centroid.handeye`.
    buffer : int
        Robot poses kept.
    """

    def __init__(self, x: Pose, y: Pose, *, mount: str = "wrist", buffer: int = 2000, max_gap_ns: int = 200_000_000,
                 max_pending: int = 30):
        from collections import deque

        if buffer < 2 or max_pending < 1 or max_gap_ns <= 0:
            raise ParameterError(f"buffer must be >= 2, max_pending >= 1, max_gap_ns > 0; got {buffer}, "
                                 f"{max_pending}, {max_gap_ns}")
        self.x, self.y, self.mount = x, y, mount
        self.max_gap_ns = int(max_gap_ns)
        self._robot = deque(maxlen=int(buffer))
        self._pending = deque(maxlen=int(max_pending))
        self.rejected: dict[str, int] = {}

    def reject(self, reason: str) -> str:
        """Count a rejection (its reason up to the first parenthesis) and return the reason."""
        key = reason.split(" (")[0]
        self.rejected[key] = self.rejected.get(key, 0) + 1
        return reason

    def add_robot(self, stamp_ns: int, pose: Pose) -> list:
        """A robot pose; returns the deviations of camera poses it released (maybe [])."""
        stamp_ns = int(stamp_ns)
        if self._robot and stamp_ns <= self._robot[-1][0]:
            if stamp_ns < self._robot[-1][0]:
                self.reject("robot pose older than the previous one")
            return []
        self._robot.append((stamp_ns, pose))
        out = []
        while self._pending and self._pending[0][0] <= stamp_ns:
            t, c = self._pending.popleft()
            r = self._evaluate(t, c)
            if isinstance(r, LiveDeviation):
                out.append(r)
        return out

    def add_camera(self, stamp_ns: int, camera_pose: Pose):
        """A camera pose (``camera_T_target``); a LiveDeviation, None (waiting for the robot)
        or a str reason."""
        stamp_ns = int(stamp_ns)
        if self._robot and stamp_ns > self._robot[-1][0]:
            if len(self._pending) == self._pending.maxlen:
                self.reject("camera pose waited too long for a robot pose")
            self._pending.append((stamp_ns, camera_pose))
            return None
        return self._evaluate(stamp_ns, camera_pose)

    def _evaluate(self, stamp_ns, camera_pose):
        from .handeye import interpolate_pose

        if not self._robot:
            return self.reject("no robot pose received yet")
        st = [s for s, _ in self._robot]
        rp = interpolate_pose(st, [p for _, p in self._robot], stamp_ns, max_gap_ns=self.max_gap_ns)
        if isinstance(rp, str):
            return self.reject(rp)
        meas = implied_robot_poses(self.x, self.y, [camera_pose], self.mount)[0]
        dp, dr = pose_error(rp, meas)
        return LiveDeviation(stamp_ns, meas, rp, dp, dr)
