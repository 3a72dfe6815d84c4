"""The baseline: the recording's scene as a careful engineer would simulate it.

Target from the target file, camera from the recorded CameraInfo, pose fitted to the
recording's mean centroids (PnP through the CameraInfo's own distortion), plate and circle
gray levels and gray-level noise measured from the images by the §3.2.1 method (per-pixel
std over 100 images in flat regions; a linear fall with intensity between the plate and
circle levels, as Fig. 3 shows), quantization always (the simulator's image formation).
The measured per-pixel std includes the output rounding (variance 1/12 gray^2), which the
simulator adds again, so it is removed from the noise given to the simulator.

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

__all__ = ["Baseline", "fit_pose", "make_baseline", "simulate"]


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

    def describe(self) -> dict:
        g = self.gray_noise
        return {"camera": self.scene.camera.to_dict(), "pose_translation_m": self.pose.translation_m.tolist(),
                "pose_quaternion": list(map(float, self.pose.quaternion)), "fps": self.fps,
                "n_frames": self.n_frames, "plate_level": self.scene.plate_level,
                "circle_level": self.scene.circle_level, "gray_noise": {
                    "sigma_gray": g.sigma_gray, "slope_per_gray": g.slope_per_gray,
                    "reference_gray": g.reference_gray}, "estimator": self.estimator}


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


def make_baseline(obs: Observations, camera: CameraModel, target: Target) -> Baseline:
    """Build the baseline of a (stationary) recording's observations."""
    pose = snap_front_on(fit_pose(camera, target, obs.ids, obs.ref_xy))
    nm = obs.noise
    # the simulator takes levels and noise on the 8-bit scale and renders mono16 at 257 units
    # per level: image units / k, with the rounding noise (1/12 unit^2) taken out first
    k = float(obs.gray_scale)
    if nm is None:
        plate, circle = (v / k for v in obs.levels)
        g = GrayNoise(sigma_gray=0.0)
    else:
        plate, circle = nm.plate_level / k, nm.circle_level / k
        sp = math.sqrt(max(nm.sigma_plate ** 2 - 1.0 / 12.0, 0.0)) / k
        sc = math.sqrt(max(nm.sigma_circle ** 2 - 1.0 / 12.0, 0.0)) / k
        slope = (sc - sp) / (circle - plate) if abs(circle - plate) > 1 else 0.0
        g = GrayNoise(sigma_gray=sp, slope_per_gray=slope, reference_gray=float(np.clip(plate, 0, 255)))
    scene = Scene(camera, target, (pose,), fps=obs.fps if math.isfinite(obs.fps) else 15.0,
                  plate_level=float(np.clip(plate, 0, 255)), circle_level=float(np.clip(circle, 0, 255)),
                  dtype=np.uint8 if k == 1.0 else np.uint16)
    return Baseline(scene, g, pose, obs.n_frames, scene.fps, obs.estimator)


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
                   plate_level=sc.plate_level, circle_level=sc.circle_level, dtype=sc.dtype)
    fx = [baseline.gray_noise] if baseline.gray_noise.sigma_gray > 0 or baseline.gray_noise.slope_per_gray else []
    sim = Simulator(sc, fx + list(effects), seed=int(seed))
    n = int(n_frames or baseline.n_frames)
    frames = ((f.stamp_s, f.image) for f in sim.run(n))
    return measure(frames, sc.target, estimator=baseline.estimator, n_frames=n, progress=progress, keep_rows=False)
