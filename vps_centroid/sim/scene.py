"""Scenes: a target seen by a camera at a pose, rendered with ground truth.

:func:`render_target` renders one noiseless frame (area sampling, section 3.1, optionally
under per-line and whole-frame shifts); :class:`Scene` holds everything a recording needs
(camera with frame rate and bit depth, target, gray levels, motion) and is what
:class:`vps_centroid.sim.simulator.Simulator` runs the effect catalogue on.

Gray levels are given on the 8-bit scale (0-255) whatever the output type; for ``uint16``
they are scaled by ``(2**bit_depth - 1) / 255``.

References
----------
Seed paper sections 2 (tilt, lens), 3.1 (area sampling), 3.3 (translation stage).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..camera import CameraModel
from ..errors import ParameterError
from ..geometry import Pose
from ..target import Target
from .formation import METHODS, Formation, check_blur

__all__ = ["Frame", "Scene", "render_target", "full_scale", "quantize", "default_levels",
           "stage_motion", "camera_for_radius"]


@dataclass(frozen=True)
class Frame:
    """One rendered image with its ground truth.

    Attributes
    ----------
    image : (H, W) uint8 or uint16
    centres_px : (N, 2) float64, (x, y) px
        True projection of each circle's centre, raw-image pixels (through the true lens,
        including any distortion), row-major feature ids; NaN when not visible. Electronic
        shifts (line jitter, sync wobble, drift, dropout) are *not* included: they move the
        image, not the target.
    visible : (N,) bool
        The whole projected circle lies inside the image.
    area_centroids_px : (N, 2) float64, (x, y) px
        Centroid of each projected circle's area (differs from ``centres_px`` under tilt);
        NaN when not visible.
    pose : Pose
        Target frame in the camera optical frame.
    shift_px : (2,) float64, (dx, dy) px
        Whole-frame shift applied to this image (sum of the frame-motion effects).
    index : int
        Frame number in its sequence.
    stamp_s : float
        Acquisition time from the first frame (s).
    areas_px2 : (N,) float64, px^2
        Area of each projected circle; NaN when not visible.
    """

    image: np.ndarray
    centres_px: np.ndarray
    visible: np.ndarray
    area_centroids_px: np.ndarray | None = None
    pose: Pose | None = None
    shift_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    index: int = 0
    stamp_s: float = 0.0
    areas_px2: np.ndarray | None = None


def full_scale(dtype, bit_depth: int | None = None) -> float:
    """Largest gray value of an output type (``2**bit_depth - 1`` for uint16 with a depth)."""
    dt = np.dtype(dtype)
    if dt == np.uint8:
        if bit_depth not in (None, 8):
            raise ParameterError(f"bit_depth {bit_depth!r} needs dtype uint16")
        return 255.0
    if dt == np.uint16:
        bd = 16 if bit_depth is None else bit_depth
        if isinstance(bd, bool) or not isinstance(bd, (int, np.integer)) or not 9 <= bd <= 16:
            raise ParameterError(f"bit_depth for uint16 must be a whole number in [9, 16], got {bit_depth!r}")
        return float(2 ** int(bd) - 1)
    raise ParameterError(f"dtype must be uint8 or uint16, got {dt}")


def quantize(values: np.ndarray, dtype, bit_depth: int | None = None) -> np.ndarray:
    """Gray values on the 8-bit scale (float) -> rounded, clipped image of ``dtype``."""
    fs = full_scale(dtype, bit_depth)
    v = values if fs == 255.0 else values * (fs / 255.0)
    out = np.rint(v)
    np.clip(out, 0.0, fs, out=out)
    return out.astype(dtype)


def default_levels(target: Target, plate_level, circle_level) -> tuple[float, float]:
    """Plate and circle gray levels (8-bit scale): 30 and 220 for bright circles, swapped
    for a dark target, unless given."""
    bright = target.polarity == "bright"
    p = (30.0 if bright else 220.0) if plate_level is None else float(plate_level)
    c = (220.0 if bright else 30.0) if circle_level is None else float(circle_level)
    for name, v in (("plate_level", p), ("circle_level", c)):
        if not (math.isfinite(v) and 0.0 <= v <= 255.0):
            raise ParameterError(f"{name} must be a gray level in [0, 255] (8-bit scale), got {v!r}")
    return p, c


def render_target(camera: CameraModel, target: Target, pose: Pose, *, plate_level: float | None = None,
                  circle_level: float | None = None, dtype=np.uint8, supersample: int = 16,
                  method: str = "auto", bit_depth: int | None = None, line_dx_px=None,
                  shift_px=(0.0, 0.0), formation: Formation | None = None,
                  blur_sigma_px: float = 0.0) -> Frame:
    """Render a target seen by a camera at a pose, with ground truth.

    Parameters
    ----------
    camera : CameraModel
        The true camera (its distortion is applied).
    target : Target
    pose : Pose
        Target frame in the camera optical frame.
    plate_level, circle_level : float, optional
        Gray levels (8-bit scale); default 30 / 220 (bright target), swapped for dark.
    dtype : uint8 or uint16
    supersample : int
        Sub-pixels per side where the coverage cannot be analytic (tilt, distortion).
    method : {"auto", "exact", "supersample"}
        See :class:`vps_centroid.sim.formation.Formation`.
    bit_depth : int, optional
        For uint16: significant bits (9-16), default 16.
    line_dx_px : (H,) float64, px, optional
        Horizontal shift of every scan line (line jitter).
    shift_px : (2,) float, px
        Whole-frame shift (dx, dy).
    formation : Formation, optional
        Precomputed tables for this (camera, target, pose), to render many frames fast.
    blur_sigma_px : float
        Optical blur (Gaussian PSF std, px) of the irradiance before pixel sampling; 0:
        sharp. Ignored when ``formation`` is given (it carries its own).

    Returns
    -------
    Frame
        ``image`` (H, W) of ``dtype``; ``centres_px`` (N, 2), ``visible`` (N,).

    References
    ----------
    Seed paper section 3.1.

    Examples
    --------
    >>> from vps_centroid.camera import CameraModel
    >>> from vps_centroid.geometry import Pose
    >>> from vps_centroid.target import load_target
    >>> cam = CameraModel(640, 480, 800.0, 800.0, 319.5, 239.5)
    >>> f = render_target(cam, load_target(), Pose.facing(0.5))
    >>> f.image.shape, int(f.visible.sum())
    ((480, 640), 36)
    """
    p, c = default_levels(target, plate_level, circle_level)
    full_scale(dtype, bit_depth)
    dx, dy = (float(v) for v in shift_px)
    if formation is None:
        need = max(abs(dx), abs(dy), float(np.max(np.abs(line_dx_px))) + abs(dx) if line_dx_px is not None else 0.0)
        formation = Formation(camera, target, pose, supersample=supersample, method=method,
                              max_shift_px=need, blur_sigma_px=blur_sigma_px)
    cov = formation.coverage_image(line_dx_px, dx, dy)
    img = quantize(p + cov * (c - p), dtype, bit_depth)
    return Frame(img, formation.centres_px.copy(), formation.visible.copy(),
                 formation.area_centroids_px.copy(), pose, np.array([dx, dy]), 0, 0.0,
                 formation.areas_px2.copy())


def camera_for_radius(radius_px: float, target: Target, *, width: int = 640, height: int = 480,
                      distance_m: float = 0.5) -> CameraModel:
    """A pinhole camera whose focal length makes ``target``'s circles ``radius_px`` in radius
    at ``distance_m`` front-on (principal point at the image centre)."""
    if not (math.isfinite(radius_px) and radius_px > 0):
        raise ParameterError(f"radius must be > 0 px, got {radius_px!r}")
    f = radius_px * distance_m / target.radius_m
    return CameraModel(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)


def stage_motion(pose: Pose, *, step_m: float = 0.0005, steps: int = 10, axis=(1.0, 0.0, 0.0),
                 frames_per_step: int = 50) -> list[Pose]:
    """Poses of a translation stage stepping the target along ``axis`` (camera frame, unit
    vector) by ``step_m`` (the paper's 0.5 mm, section 3.3), each held ``frames_per_step``
    frames. Returns one pose per frame."""
    if not (math.isfinite(step_m)):
        raise ParameterError(f"step_m must be finite, got {step_m!r}")
    for name, v in (("steps", steps), ("frames_per_step", frames_per_step)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ParameterError(f"{name} must be a whole number >= 1, got {v!r}")
    a = np.asarray(axis, dtype=np.float64)
    if a.shape != (3,) or not np.linalg.norm(a) > 0:
        raise ParameterError(f"axis must be a non-zero 3-vector, got {axis!r}")
    a = a / np.linalg.norm(a)
    out = []
    for k in range(steps):
        pk = Pose(pose.rotation, pose.translation_m + k * step_m * a)
        out.extend([pk] * frames_per_step)
    return out


@dataclass(frozen=True)
class Scene:
    """Everything about what the camera sees.

    Attributes
    ----------
    camera : CameraModel
        The camera *model* (published as CameraInfo). Extra lens distortion the model lacks
        is the ``lens_distortion`` effect.
    target : Target
    poses : tuple of Pose
        One pose (stationary target) or a motion: pose of frame ``n`` is
        ``poses[min(n, len - 1)]``.
    fps : float
        Frame rate (Hz); 15 as in the paper (section 3.2.2).
    plate_level, circle_level : float or None
        Gray levels on the 8-bit scale (None: 30 / 220 swapped for dark targets).
    dtype : uint8 or uint16
    bit_depth : int or None
        Significant bits of uint16 output.
    supersample : int
    method : {"auto", "exact", "supersample"}
    blur_sigma_px : float
        Optics: std (px) of the lens's Gaussian point-spread function (defocus, aberrations),
        applied to the irradiance before the pixels sample it; 0 (default): perfectly sharp
        edges, the analytic fast path. See :mod:`vps_centroid.sim.formation`.
    """

    camera: CameraModel
    target: Target
    poses: tuple
    fps: float = 15.0
    plate_level: float | None = None
    circle_level: float | None = None
    dtype: object = np.uint8
    bit_depth: int | None = None
    supersample: int = 16
    method: str = "auto"
    blur_sigma_px: float = 0.0

    def __post_init__(self):
        poses = (self.poses,) if isinstance(self.poses, Pose) else tuple(self.poses)
        if not poses or not all(isinstance(p, Pose) for p in poses):
            raise ParameterError("scene poses must be a Pose or a non-empty sequence of Pose")
        object.__setattr__(self, "poses", poses)
        if not (isinstance(self.fps, (int, float)) and math.isfinite(self.fps) and self.fps > 0):
            raise ParameterError(f"fps must be > 0 Hz, got {self.fps!r}")
        object.__setattr__(self, "dtype", np.dtype(self.dtype))
        full_scale(self.dtype, self.bit_depth)
        default_levels(self.target, self.plate_level, self.circle_level)
        if self.method not in METHODS:
            raise ParameterError(f"formation method must be one of {METHODS}, got {self.method!r}")
        object.__setattr__(self, "blur_sigma_px", check_blur(self.blur_sigma_px))

    @property
    def levels(self) -> tuple[float, float]:
        """(plate, circle) gray levels, 8-bit scale."""
        return default_levels(self.target, self.plate_level, self.circle_level)

    def pose_at(self, n: int) -> Pose:
        return self.poses[min(int(n), len(self.poses) - 1)]

    @classmethod
    def stationary(cls, *, radius_px: float = 15.0, target: Target | None = None, width: int = 640,
                   height: int = 480, distance_m: float = 0.5, offset_px=(0.0, 0.0), **kw) -> "Scene":
        """A front-on stationary target with circles of ``radius_px`` at the image centre,
        shifted by ``offset_px`` (sub-pixel placement)."""
        from ..target import load_target
        tgt = target if target is not None else load_target()
        cam = camera_for_radius(radius_px, tgt, width=width, height=height, distance_m=distance_m)
        ox = offset_px[0] * distance_m / cam.fx
        oy = offset_px[1] * distance_m / cam.fy
        return cls(cam, tgt, (Pose.facing(distance_m, offset_m=(ox, oy)),), **kw)
