"""The baseline: the recording's scene as a careful engineer would simulate it.

Target from the target file, camera from the recorded CameraInfo, pose fitted to the
recording's mean centroids (PnP through the CameraInfo's own distortion), plate and circle
gray levels and gray-level noise measured from the images by the §3.2.1 method (per-pixel
std over 100 images in flat regions; a linear fall with intensity between the plate and
circle levels, as Fig. 3 shows), quantization always (the simulator's image formation).
The measured per-pixel variance is that of the *rounded, clipped* values, which the
simulator forms again, so the baseline's level and noise are the latent ones that give the
measured mean and variance after the camera's own rounding and clipping
(:func:`latent_noise`): a faint noise (std below half a level) is not the measured
variance minus 1/12, and a circle at full scale has no noise at all. Saturation is kept as
the camera had it: circles at full scale with no variance keep the plate's noise and are put
5 sigma above full scale (a gain on the signal, the plate's level divided by it), so every
interior pixel clips as in the recording.

Nothing else: no effect of the catalogue, no ground truth.

References
----------
Seed paper sections 3.1 (area sampling), 3.2.1 (gray-level noise).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from vps_centroid.camera import CameraModel
from vps_centroid.errors import PoseError
from vps_centroid.geometry import Pose
from vps_centroid.sim.effects import GrayNoise
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator
from vps_centroid.target import Target

from .measure import Observations, measure

__all__ = ["Baseline", "fit_pose", "latent_noise", "make_baseline", "quantized_moments", "simulate"]


def quantized_moments(mu: float, sigma: float, full_scale: float = 255.0) -> tuple[float, float]:
    """Mean and variance (image units) of ``clip(rint(mu + sigma e), 0, full_scale)``, e ~ N(0, 1).

    Exact sum over the output levels within 9 sigma (every level a rounding interval; the
    two ends take the clipped tails).
    """
    from scipy.special import ndtr
    if sigma <= 1e-9:
        q = float(np.clip(np.rint(mu), 0.0, full_scale))
        return q, 0.0
    lo = max(0.0, math.floor(mu - 9 * sigma))
    hi = min(full_scale, math.ceil(mu + 9 * sigma))
    k = np.arange(lo, hi + 1.0)
    if k.size > 20000:                                   # a wide noise: rounding adds 1/12 (Sheppard)
        a, b = (0.0 - mu) / sigma, (full_scale - mu) / sigma
        if a < -8 and b > 8:
            return float(mu), float(sigma * sigma + 1.0 / 12.0)
        k = np.linspace(lo, hi, 20001)
    up = ndtr((k + 0.5 - mu) / sigma)
    dn = ndtr((k - 0.5 - mu) / sigma)
    up[-1] = 1.0 if k[-1] >= full_scale else up[-1]
    dn[0] = 0.0 if k[0] <= 0 else dn[0]
    p = np.clip(up - dn, 0.0, None)
    p /= max(p.sum(), 1e-300)
    m = float(np.dot(p, k))
    return m, float(np.dot(p, (k - m) ** 2))


def latent_noise(mean: float, var: float, full_scale: float = 255.0) -> tuple[float, float]:
    """(level, sigma) of a Gaussian whose rounded, clipped values have ``mean`` and ``var``.

    A region of one latent level (the simulator's plate and circle interiors are); the level
    is kept within [0, full_scale] (a saturated region: level at full scale, sigma 0 when
    nothing varies).
    """
    from scipy import optimize
    if not (math.isfinite(mean) and math.isfinite(var)):
        return float(mean), float("nan")
    if var <= 0:
        return float(mean), 0.0
    s0 = math.sqrt(max(var - 1.0 / 12.0, 0.25 * var))

    def res(v):
        m, vv = quantized_moments(v[0], v[1], full_scale)
        return [m - mean, math.sqrt(vv) - math.sqrt(var)]
    best = None
    # a faint noise's variance hardly depends on the level's fraction near a whole level:
    # several starts, the best match (ties: the level nearest the measured mean)
    for sg in sorted({s0, 0.1, 0.2, 0.35, 0.6}):
        r = optimize.least_squares(res, [min(max(mean, 0.0), full_scale), sg],
                                   bounds=([0.0, 0.0], [full_scale, max(4 * s0, 10.0)]), xtol=1e-12, ftol=1e-14)
        key = (round(float(r.cost), 14), abs(float(r.x[0]) - mean))
        if best is None or key < best[0]:
            best = (key, r.x)
    return float(best[1][0]), float(best[1][1])


def fit_pose(camera: CameraModel, target: Target, ids, xy) -> Pose:
    """Planar PnP (IPPE, then Levenberg-Marquardt) of ``xy`` (K, 2) raw px of target ids."""
    ids = np.asarray(ids)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    ok = np.all(np.isfinite(xy), 1)
    if ok.sum() < 4:
        raise PoseError(f"only {int(ok.sum())} features with a position, need 4 for a pose")
    obj = target.points()[ids[ok]].astype(np.float64)
    img = xy[ok].reshape(-1, 1, 2)
    good, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.D, flags=cv2.SOLVEPNP_IPPE)
    if not good:
        raise PoseError("PnP failed on the mean centroids")
    good, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.D, rvec, tvec, True, cv2.SOLVEPNP_ITERATIVE)
    return Pose.from_rvec_tvec(rvec.ravel(), tvec.ravel())


def project(camera: CameraModel, target: Target, pose: Pose, ids) -> np.ndarray:
    """(K, 2) raw px of target ids under ``pose`` through ``camera`` (its distortion)."""
    pts = pose.apply(target.points()[np.asarray(ids)])
    return camera.project(pts)


@dataclass(frozen=True)
class Baseline:
    """The baseline scene and what it was built from.

    Attributes
    ----------
    scene : Scene
    gray_noise : GrayNoise
    pose : Pose
    n_frames : int
    fps : float
    estimator : str
    """

    scene: Scene
    gray_noise: GrayNoise
    pose: Pose
    n_frames: int
    fps: float
    estimator: str
    effects: tuple = ()
    name: str = "ideal"

    def describe(self) -> dict:
        g = self.gray_noise
        return {"camera": self.scene.camera.to_dict(), "pose_translation_m": self.pose.translation_m.tolist(),
                "pose_quaternion": list(map(float, self.pose.quaternion)), "fps": self.fps,
                "n_frames": self.n_frames, "plate_level": self.scene.plate_level,
                "circle_level": self.scene.circle_level, "gray_noise": {
                    "sigma_gray": g.sigma_gray, "slope_per_gray": g.slope_per_gray,
                    "reference_gray": g.reference_gray}, "estimator": self.estimator, "name": self.name,
                "effects": [e.to_dict() for e in self.effects]}


#: a fitted tilt below this (deg) is rounded to front-on (in-plane rotation kept), so the
#: simulator's exact area sampling applies; 36 centroids cannot resolve such a tilt anyway
FRONT_ON_TOL_DEG = 0.05


def snap_front_on(pose: Pose) -> Pose:
    r = pose.rotation
    if math.degrees(math.acos(min(1.0, abs(r[2, 2])))) >= FRONT_ON_TOL_DEG or r[2, 2] < 0:
        return pose
    a = math.atan2(r[1, 0], r[0, 0])
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return Pose(rz, pose.translation_m)


def make_baseline(obs: Observations, camera: CameraModel, target: Target, *, effects=(), name: str = "ideal",
                  plate_level: float | None = None, circle_level: float | None = None,
                  blur_px: float = 0.0) -> Baseline:
    """Build the baseline of a (stationary) recording's observations.

    ``effects`` (a simulator configuration's chain, e.g. a preset's: the user's own
    simulator) are simulated on top of the recording's scene; a ``gray_noise`` among them
    replaces the measured one. ``plate_level``, ``circle_level`` (8-bit scale) and
    ``blur_px`` replace the measured levels / the sharp optics when given.
    """
    pose = snap_front_on(fit_pose(camera, target, obs.ids, obs.ref_xy))
    nm = obs.noise
    # the simulator takes levels and noise on the 8-bit scale and renders mono16 at 257 units
    # per level: image units / k, with the rounding noise (1/12 unit^2) taken out first
    k = float(obs.gray_scale)
    gain = 1.0
    if nm is None:
        plate, circle = (v / k for v in obs.levels)
        g = GrayNoise(sigma_gray=0.0)
    else:
        if math.isfinite(nm.var_plate):
            lp, sp = latent_noise(nm.mean_plate, nm.var_plate, nm.full_scale)
            lc, sc = latent_noise(nm.mean_circle, nm.var_circle, nm.full_scale)
            plate, circle, sp, sc = lp / k, lc / k, sp / k, sc / k
        else:                                            # an older measurement: rounding removed as 1/12
            plate, circle = nm.plate_level / k, nm.circle_level / k
            sp = math.sqrt(max(nm.sigma_plate ** 2 - 1.0 / 12.0, 0.0)) / k
            sc = math.sqrt(max(nm.sigma_circle ** 2 - 1.0 / 12.0, 0.0)) / k
        saturated = math.isfinite(nm.var_plate) and circle >= 255.0 - 0.5 / k and sc < 0.25 * sp
        if saturated:
            # circles clipped at full scale: their zero variance is the clipping's, not a noise
            # falling to zero; the noise stays the plate's, and the circles sit above full
            # scale (by 5 sigma: every interior pixel clips, as in the recording), reached by a
            # gain on the signal with the plate's level divided by it
            sc = sp
            gain = (255.0 + 5.0 * sp) / 255.0
        slope = (sc - sp) / (circle - plate) if abs(circle - plate) > 1 else 0.0
        g = GrayNoise(sigma_gray=sp, slope_per_gray=slope, reference_gray=float(np.clip(plate, 0, 255)))
    effects = tuple(effects)
    own = [e for e in effects if e.name == "gray_noise"]
    if own:
        g = own[0]
    effects = tuple(e for e in effects if e.name != "gray_noise")
    if gain > 1.0:
        from vps_centroid.sim.effects import Gain
        plate, circle = plate / gain, 255.0
        effects = (Gain(amplitude_vpp=1.5 * gain, nominal_vpp=1.5),) + effects
    plate = plate if plate_level is None else float(plate_level)
    circle = circle if circle_level is None else float(circle_level)
    scene = Scene(camera, target, (pose,), fps=obs.fps if math.isfinite(obs.fps) else 15.0,
                  plate_level=float(np.clip(plate, 0, 255)), circle_level=float(np.clip(circle, 0, 255)),
                  dtype=np.uint8 if k == 1.0 else np.uint16, blur_sigma_px=float(blur_px))
    return Baseline(scene, g, pose, obs.n_frames, scene.fps, obs.estimator, effects, name)


def _offset_pose(pose: Pose, camera: CameraModel, offset_px) -> Pose:
    z = float(pose.translation_m[2])
    d = np.array([offset_px[0] * z / camera.fx, offset_px[1] * z / camera.fy, 0.0])
    return Pose(pose.rotation, pose.translation_m + d)


def simulate(baseline: Baseline, *, seed: int, effects=(), n_frames: int | None = None,
             phase_jitter: bool = True, progress=None) -> Observations:
    """One simulation of the baseline (plus ``effects``), measured like the recording.

    ``phase_jitter`` moves the pose by a random sub-pixel offset (from ``seed``) so that the
    replicas' spread covers the quantization error's dependence on sub-pixel phase, which
    the fitted pose cannot pin down.
    """
    rng = np.random.default_rng([int(seed), 7])
    sc = baseline.scene
    if phase_jitter:
        off = rng.uniform(-0.5, 0.5, 2)
        sc = Scene(sc.camera, sc.target, (_offset_pose(baseline.pose, sc.camera, off),), fps=sc.fps,
                   plate_level=sc.plate_level, circle_level=sc.circle_level, dtype=sc.dtype,
                   blur_sigma_px=sc.blur_sigma_px)
    fx = [baseline.gray_noise] if baseline.gray_noise.sigma_gray > 0 or baseline.gray_noise.slope_per_gray else []
    sim = Simulator(sc, fx + list(baseline.effects) + list(effects), seed=int(seed))
    n = int(n_frames or baseline.n_frames)
    frames = ((f.stamp_s, f.image) for f in sim.run(n))
    return measure(frames, sc.target, estimator=baseline.estimator, n_frames=n, progress=progress, keep_rows=False)
