"""Scenes and effect lists from plain option values: the one builder shared by
``vps_analysis simulate`` (its command-line options) and the ``synthetic_camera`` node (its
parameters), so that a live run and a simulated recording of the same values see the same
camera.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vps_centroid.errors import ParameterError, TargetError
from vps_centroid.geometry import Pose
from vps_centroid.target import load_target

from .effects import make_effect, parse_effect
from .formation import project_truth
from .presets import preset_effects
from .scene import Scene, camera_for_radius, stage_motion
from .simulator import Simulator

__all__ = ["SceneOptions", "build_scene", "build_effects", "check_fits"]


@dataclass(frozen=True)
class SceneOptions:
    """What a simulated scene is made of (``vps_analysis simulate``'s options).

    Attributes
    ----------
    target_file : str or None
        Target YAML; None: the packaged 6 x 6.
    radius_px : float, px
        Circle radius in the image front-on at ``distance_m`` (sets the focal length).
    width, height : int, px
    distance_m : float, m
    tilt_deg : float, deg
    tilt_axis : ``"x"`` or ``"y"`` (target-frame axis of the tilt)
    offset_px : (2,) float, (dx, dy) px
        Image offset of the target: its sub-pixel placement.
    stage_step_mm : float or None, mm
        Move the target along camera x by this step every ``frames_per_step`` frames.
    frames_per_step : int
    frames : int
        Frames the stage motion must cover.
    fps : float, Hz
    plate_level, circle_level : float or None, 8-bit gray
    encoding : ``"mono8"`` or ``"mono16"``
    blur_px : float, px (Gaussian PSF sigma before pixel sampling)
    """

    target_file: str | None = None
    radius_px: float = 15.0
    width: int = 640
    height: int = 480
    distance_m: float = 0.5
    tilt_deg: float = 0.0
    tilt_axis: str = "y"
    offset_px: tuple = (0.0, 0.0)
    stage_step_mm: float | None = None
    frames_per_step: int = 50
    frames: int = 1
    fps: float = 15.0
    plate_level: float | None = None
    circle_level: float | None = None
    encoding: str = "mono8"
    blur_px: float = 0.0


def build_effects(preset: str, specs, check_parameters=None) -> tuple:
    """The preset's effects with changes applied.

    ``specs`` are ``NAME:param=value,...`` strings: a new effect, or a change to the
    preset's effect of that name; ``NAME:off`` removes it. ``check_parameters(name,
    params)``, if given, is called on each spec first (it raises to refuse one, e.g. with
    the valid parameters named).
    """
    effects = list(preset_effects(preset))
    for spec in specs:
        off = spec.partition(":")[2].strip().lower() == "off"
        name, params = parse_effect(spec.partition(":")[0] if off else spec)
        if check_parameters is not None:
            check_parameters(name, params)
        idx = [k for k, e in enumerate(effects) if e.name == name]
        if off:
            effects = [e for e in effects if e.name != name]
        elif idx:
            try:
                effects[idx[0]] = replace(effects[idx[0]], **params)
            except TypeError as exc:
                raise ParameterError(f"effect {name}: {exc}") from None
        else:
            effects.append(make_effect(name, **params))
    return tuple(effects)


def build_scene(opts: SceneOptions) -> Scene:
    """The :class:`~vps_centroid.sim.scene.Scene` of ``opts`` (raises ParameterError /
    TargetError naming the bad value)."""
    target = load_target(opts.target_file)
    if not (math.isfinite(opts.radius_px) and opts.radius_px > 0):
        raise ParameterError(f"--radius must be > 0 px, got {opts.radius_px!r}")
    if not (math.isfinite(opts.distance_m) and opts.distance_m > 0):
        raise ParameterError(f"--distance must be > 0 m, got {opts.distance_m!r}")
    if opts.width < 8 or opts.height < 8:
        raise ParameterError(f"image size must be at least 8 x 8 px, got {opts.width} x {opts.height}")
    dx, dy = (float(v) for v in opts.offset_px)
    cam = camera_for_radius(opts.radius_px, target, width=opts.width, height=opts.height,
                            distance_m=opts.distance_m)
    off = (dx * opts.distance_m / cam.fx, dy * opts.distance_m / cam.fy)
    axis = (1.0, 0.0, 0.0) if opts.tilt_axis == "x" else (0.0, 1.0, 0.0)
    pose = Pose.facing(opts.distance_m, tilt_deg=opts.tilt_deg, tilt_axis=axis, offset_m=off)
    poses = (pose,)
    if opts.stage_step_mm is not None:
        steps = max(1, math.ceil(opts.frames / opts.frames_per_step))
        poses = tuple(stage_motion(pose, step_m=opts.stage_step_mm * 1e-3, steps=steps,
                                   frames_per_step=opts.frames_per_step))
    dtype = np.uint8 if opts.encoding == "mono8" else np.uint16
    return Scene(cam, target, poses, fps=opts.fps, plate_level=opts.plate_level, circle_level=opts.circle_level,
                 dtype=dtype, blur_sigma_px=opts.blur_px)


def check_fits(sim: Simulator) -> None:
    """Raise TargetError unless every circle stays inside the image under every pose (with a
    margin for the largest image shift)."""
    s = sim.scene
    margin = sim.max_shift_px + 1.0
    seen = set()
    for pose in s.poses:
        if id(pose) in seen:
            continue
        seen.add(id(pose))
        _, _, vis, _, _ = project_truth(sim.true_camera, s.target, pose, margin_px=margin)
        if not vis.all():
            bad = np.flatnonzero(~vis)
            raise TargetError(
                f"target does not fit in the image: {bad.size} of {vis.size} circles (ids {bad[:6].tolist()}"
                f"{'...' if bad.size > 6 else ''}) leave the {s.camera.width} x {s.camera.height} image "
                f"(radius {s.target.radius_m * s.camera.fx / pose.translation_m[2]:.1f} px, margin {margin:.1f} px); "
                "use a smaller --radius or a larger --width/--height")
