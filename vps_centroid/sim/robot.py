"""A simulated robot carrying the camera: a serial arm (standard Denavit-Hartenberg), its
errors, and pose sequences that keep a fixed target in the wrist camera's view.

The arm that moves (``true``) and the arm the controller believes in (``nominal``) differ
by the errors the verification is meant to find: a joint offset (encoder zero), a link
length error (DH ``a`` or ``d``), and noise on repeat (each arrival at a commanded pose
lands a little off). The controller *reports* the nominal forward kinematics of the
commanded joints; the camera sees the true arm.

Frames: ``base_T_flange`` from :meth:`SerialArm.forward` (the wrist/toolplate frame);
the camera sits at ``wrist_T_camera`` on it, the target at ``base_T_target``, and the
camera sees ``camera_T_target = wrist_T_camera^-1 . base_T_wrist^-1 . base_T_target``
(:mod:`vps_centroid.handeye`).

References
----------
J. Denavit and R. Hartenberg, J. Appl. Mech. 22, 1955 (standard DH); the UR5's published
DH table (Universal Robots) for :func:`ur5`; seed paper section 1 (a wrist camera viewing
a fixed target at a sequence of positions).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from ..errors import ParameterError
from ..geometry import Pose, rotation_about

__all__ = ["SerialArm", "ur5", "RobotErrors", "RobotMotion", "look_at", "viewing_poses", "robot_motion",
           "render_sequence", "robot_motion_to", "verification_program", "program_motion", "DEFAULT_WRIST_T_CAMERA",
           "DEFAULT_BASE_T_TARGET", "UR5_HOME_RAD"]


def _dh(a, alpha, d, theta) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SerialArm:
    """A serial arm in standard DH parameters (one row per joint, revolute).

    Attributes
    ----------
    a_m, d_m : (J,) float64, m
    alpha_rad, theta_offset_rad : (J,) float64, rad
        ``theta_j = q_j + theta_offset_j``.
    """

    a_m: tuple
    alpha_rad: tuple
    d_m: tuple
    theta_offset_rad: tuple = field(default=())

    def __post_init__(self):
        a = tuple(float(v) for v in self.a_m)
        n = len(a)
        off = tuple(float(v) for v in self.theta_offset_rad) or (0.0,) * n
        for name, v in (("alpha_rad", self.alpha_rad), ("d_m", self.d_m), ("theta_offset_rad", off)):
            if len(v) != n:
                raise ParameterError(f"arm {name} has {len(v)} entries, a_m has {n}")
        vals = a + tuple(self.alpha_rad) + tuple(self.d_m) + off
        if n < 1 or not all(math.isfinite(float(v)) for v in vals):
            raise ParameterError("arm DH parameters must be finite, at least one joint")
        object.__setattr__(self, "a_m", a)
        object.__setattr__(self, "alpha_rad", tuple(float(v) for v in self.alpha_rad))
        object.__setattr__(self, "d_m", tuple(float(v) for v in self.d_m))
        object.__setattr__(self, "theta_offset_rad", off)

    @property
    def joints(self) -> int:
        return len(self.a_m)

    def forward(self, q) -> Pose:
        """``base_T_flange`` at joint angles ``q`` (J,) rad."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if len(q) != self.joints:
            raise ParameterError(f"arm has {self.joints} joints, got {len(q)} angles")
        t = np.eye(4)
        for j in range(self.joints):
            t = t @ _dh(self.a_m[j], self.alpha_rad[j], self.d_m[j], q[j] + self.theta_offset_rad[j])
        u, _, vt = np.linalg.svd(t[:3, :3])
        return Pose(u @ vt, t[:3, 3])

    def inverse(self, pose: Pose, q0) -> np.ndarray:
        """Joint angles reaching ``pose`` (numerical, from ``q0``); ParameterError when the
        pose is out of reach (residual > 1 um / 1 urad)."""
        q0 = np.asarray(q0, dtype=np.float64).reshape(-1)

        def fun(q):
            p = self.forward(q)
            dr = p.rotation @ pose.rotation.T
            w = np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]]) / 2
            return np.concatenate([p.translation_m - pose.translation_m, 0.3 * w])

        sol = least_squares(fun, q0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        if not np.max(np.abs(sol.fun)) < 1e-6:
            raise ParameterError(f"pose out of reach of the arm (residual {np.max(np.abs(sol.fun)):.3g})")
        return sol.x

    def with_errors(self, errors: "RobotErrors") -> "SerialArm":
        """The true arm: nominal DH plus the errors' joint offsets and link length errors."""
        n = self.joints
        dq = np.zeros(n)
        da = np.zeros(n)
        dd = np.zeros(n)
        for j, v in errors.joint_offset_rad.items():
            dq[self._joint(j)] += v
        for j, v in errors.a_error_m.items():
            da[self._joint(j)] += v
        for j, v in errors.d_error_m.items():
            dd[self._joint(j)] += v
        return replace(self, a_m=tuple(np.add(self.a_m, da)), d_m=tuple(np.add(self.d_m, dd)),
                       theta_offset_rad=tuple(np.add(self.theta_offset_rad, dq)))

    def _joint(self, j) -> int:
        if not (isinstance(j, (int, np.integer)) and 0 <= j < self.joints):
            raise ParameterError(f"joint index must be in [0, {self.joints - 1}], got {j!r}")
        return int(j)


def ur5() -> SerialArm:
    """The UR5's nominal DH table (m, rad)."""
    return SerialArm(a_m=(0.0, -0.425, -0.39225, 0.0, 0.0, 0.0),
                     alpha_rad=(math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0),
                     d_m=(0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823))


@dataclass(frozen=True)
class RobotErrors:
    """What makes the true arm differ from the nominal one.

    Attributes
    ----------
    joint_offset_rad : dict joint -> rad
        Encoder zero errors.
    a_error_m, d_error_m : dict joint -> m
        Link length errors (DH a, d).
    repeat_sigma_m, repeat_sigma_rad : float
        Std per axis of the random landing error at every arrival (noise on repeat): a
        translation in base and a small rotation about the flange's axes.
    """

    joint_offset_rad: dict = field(default_factory=dict)
    a_error_m: dict = field(default_factory=dict)
    d_error_m: dict = field(default_factory=dict)
    repeat_sigma_m: float = 0.0
    repeat_sigma_rad: float = 0.0

    def __post_init__(self):
        for name in ("repeat_sigma_m", "repeat_sigma_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name} must be >= 0, got {v!r}")


def look_at(eye_m, centre_m, up=(0.0, -1.0, 0.0)) -> Pose:
    """``frame_T_camera`` of an optical-frame camera at ``eye_m`` looking at ``centre_m``:
    z towards the centre, image-up (-y) as close to ``up`` as the view allows."""
    eye = np.asarray(eye_m, dtype=np.float64)
    z = np.asarray(centre_m, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    ydown = -np.asarray(up, dtype=np.float64)
    x = np.cross(ydown, z)
    if np.linalg.norm(x) < 1e-9:
        raise ParameterError("look_at: up is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Pose(np.stack([x, y, z], axis=1), eye)


def viewing_poses(n: int, rng, *, distance_m=(0.4, 0.6), tilt_deg: float = 25.0, roll_deg: float = 15.0,
                  offset_m: float = 0.02) -> list[Pose]:
    """``n`` random ``camera_T_target`` poses that keep a target in view, front-on within
    ``tilt_deg`` (row 0 towards the top of the image), rolled within ``roll_deg`` about the
    optical axis, its centre within ``offset_m`` of the optical axis.

    Parameters
    ----------
    rng : numpy.random.Generator or int
    """
    rng = np.random.default_rng(rng)
    out = []
    for _ in range(int(n)):
        d = rng.uniform(*distance_m)
        # camera position on a sphere cap around the target normal (target frame z points away)
        ang = math.radians(tilt_deg) * math.sqrt(rng.uniform())
        az = rng.uniform(0, 2 * math.pi)
        eye = -d * np.array([math.sin(ang) * math.cos(az), math.sin(ang) * math.sin(az), math.cos(ang)])
        aim = np.append(rng.uniform(-offset_m, offset_m, 2), 0.0)
        t_T_c = look_at(eye, aim, up=(0.0, -1.0, 0.0))            # target_T_camera
        roll = rotation_about((0, 0, 1), math.radians(rng.uniform(-roll_deg, roll_deg)))
        t_T_c = Pose(t_T_c.rotation @ roll, t_T_c.translation_m)
        rt = t_T_c.rotation.T
        out.append(Pose(rt, -rt @ t_T_c.translation_m))
    return out


@dataclass(frozen=True)
class RobotMotion:
    """A commanded sequence and what came of it.

    Attributes
    ----------
    joints_rad : (P, J) float64
        Commanded joint angles.
    commanded : tuple of Pose
        Reported ``base_T_wrist`` (nominal forward kinematics of the command).
    actual : tuple of Pose
        Where the wrist really was (true arm, plus the repeat noise).
    camera_poses : tuple of Pose
        ``camera_T_target`` the camera saw (truth).
    labels : tuple of str
        Which commanded position each entry is (returns to a position share a label).
    """

    joints_rad: np.ndarray
    commanded: tuple
    actual: tuple
    camera_poses: tuple
    labels: tuple


def robot_motion(arm: SerialArm, errors: RobotErrors, wrist_T_camera: Pose, base_T_target: Pose,
                 targets_in_camera, *, q0, rng=None, labels=None) -> RobotMotion:
    """Command the arm to the wrist poses that would show the target at each of
    ``targets_in_camera`` (``camera_T_target``, nominal arm) and return what the camera saw
    with the true arm.

    Parameters
    ----------
    arm : SerialArm (nominal)
    errors : RobotErrors
    wrist_T_camera, base_T_target : Pose (truth)
    targets_in_camera : sequence of Pose
    q0 : (J,) rad, the first IK seed (each solution seeds the next)
    rng : Generator or int, for the repeat noise
    labels : sequence of str, optional (default: the index)
    """
    from ..handeye import inverse

    xi = inverse(wrist_T_camera)
    wrists = [base_T_target.compose(inverse(t)).compose(xi) for t in targets_in_camera]
    return robot_motion_to(arm, errors, wrist_T_camera, base_T_target, wrists, q0=q0, rng=rng, labels=labels)


def robot_motion_to(arm: SerialArm, errors: RobotErrors, wrist_T_camera: Pose, base_T_target: Pose,
                    wrist_poses, *, q0, rng=None, labels=None) -> RobotMotion:
    """As :func:`robot_motion`, commanding ``base_T_wrist`` poses directly (nominal IK)."""
    from ..handeye import inverse

    rng = np.random.default_rng(rng)
    true_arm = arm.with_errors(errors)
    xi = inverse(wrist_T_camera)
    qs, cmd, act, cams = [], [], [], []
    q = np.asarray(q0, dtype=np.float64)
    for want in wrist_poses:
        q = arm.inverse(want, q)
        qs.append(q.copy())
        cmd.append(arm.forward(q))
        a = true_arm.forward(q)
        if errors.repeat_sigma_m > 0 or errors.repeat_sigma_rad > 0:
            dt = rng.normal(0.0, errors.repeat_sigma_m, 3)
            dr = rng.normal(0.0, errors.repeat_sigma_rad, 3)
            a = Pose(a.rotation @ _exp(dr), a.translation_m + dt)
        act.append(a)
        cams.append(xi.compose(inverse(a)).compose(base_T_target))
    labels = tuple(str(k) for k in range(len(qs))) if labels is None else tuple(str(s) for s in labels)
    return RobotMotion(np.array(qs), tuple(cmd), tuple(act), tuple(cams), labels)


def verification_program(arm: SerialArm, wrist_T_camera: Pose, base_T_target: Pose, *, n_positions: int = 8,
                         returns: int = 3, steps_m=(0.0005, 0.001, 0.002), rng=0, distance_m=(0.3, 0.4),
                         tilt_deg: float = 15.0):
    """A verification program in the seed paper's spirit (section 1): ``n_positions`` wrist
    poses that keep the target in view (accuracy); the first two visited ``returns`` times,
    alternately (repeatability); small steps along base x from the first (incremental motion).

    Returns (wrist poses, labels): labels name the commanded pose (returns share one).
    """
    from ..handeye import inverse

    cams = viewing_poses(n_positions, rng, distance_m=distance_m, tilt_deg=tilt_deg, roll_deg=10.0)
    xi = inverse(wrist_T_camera)
    base = [base_T_target.compose(inverse(t)).compose(xi) for t in cams]
    poses, labels = [], []
    for k, p in enumerate(base):
        poses.append(p)
        labels.append(f"P{k}")
    for _ in range(max(0, returns - 1)):
        for k in (0, 1):
            poses.append(base[k])
            labels.append(f"P{k}")
    poses.append(base[0])
    labels.append("P0")
    total = 0.0
    for s in steps_m:
        total += s
        p0 = base[0]
        poses.append(Pose(p0.rotation, p0.translation_m + np.array([total, 0.0, 0.0])))
        labels.append(f"P0+{total * 1e3:g}mm")
    return poses, labels


def _exp(rvec) -> np.ndarray:
    n = float(np.linalg.norm(rvec))
    return np.eye(3) if n == 0 else rotation_about(rvec, n)


def render_sequence(camera, target, camera_poses, *, effects=(), seed=0, supersample: int = 16):
    """One rendered frame per ``camera_T_target`` pose (the simulator's scene machinery:
    :class:`~vps_centroid.sim.scene.Scene` with the poses as its motion, frame n at pose n),
    through the catalogue ``effects`` with ``seed``. Returns the list of
    :class:`~vps_centroid.sim.scene.Frame` (image and truth)."""
    from .scene import Scene
    from .simulator import Simulator

    poses = tuple(camera_poses)
    sim = Simulator(Scene(camera, target, poses, supersample=supersample), list(effects), seed=seed)
    return sim.render(len(poses))


#: the cell of the simulated UR5 (``bench/bench_verify.py``, ``synthetic_camera``'s robot program):
#: the camera 5 cm beside and 3 cm beyond the flange looking along it, the target 5 cm below
#: the base plane facing up; ``UR5_HOME_RAD`` puts the flange pointing down above it
DEFAULT_WRIST_T_CAMERA = Pose(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.0, 0.05, 0.03])
DEFAULT_BASE_T_TARGET = Pose(np.diag([1.0, -1.0, -1.0]), [-0.55, -0.11, -0.05])
UR5_HOME_RAD = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])


def program_motion(program: str, *, joint_offset_rad=(), repeat_sigma_m: float = 0.0, seed: int = 0) -> RobotMotion:
    """A named program of the simulated UR5 in its default cell: ``verification``
    (:func:`verification_program`) or ``calibration`` (15 varied views for hand-eye)."""
    arm = ur5()
    err = RobotErrors(joint_offset_rad={j: float(v) for j, v in enumerate(joint_offset_rad) if v},
                      repeat_sigma_m=float(repeat_sigma_m))
    if program == "verification":
        wp, labels = verification_program(arm, DEFAULT_WRIST_T_CAMERA, DEFAULT_BASE_T_TARGET, rng=seed + 2)
        return robot_motion_to(arm, err, DEFAULT_WRIST_T_CAMERA, DEFAULT_BASE_T_TARGET, wp, q0=UR5_HOME_RAD,
                               labels=labels, rng=seed + 3)
    if program == "calibration":
        cams = viewing_poses(15, seed + 1, distance_m=(0.3, 0.4), tilt_deg=20.0)
        return robot_motion(arm, err, DEFAULT_WRIST_T_CAMERA, DEFAULT_BASE_T_TARGET, cams, q0=UR5_HOME_RAD, rng=seed)
    raise ParameterError(f"robot program must be 'verification' or 'calibration', got {program!r}")
