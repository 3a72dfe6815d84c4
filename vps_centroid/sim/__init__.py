"""The simulator: scene, image formation and the effect catalogue (no rclpy).

>>> from vps_centroid.sim import Scene, Simulator, preset_effects
>>> sim = Simulator(Scene.stationary(radius_px=15.0), preset_effects("camera_sync"), seed=1)
>>> frame = next(sim.run(1))
>>> frame.image.shape, int(frame.visible.sum())
((480, 640), 36)
"""
from .effects import (
                      EFFECTS,
                      VOLTS_FULL_SCALE,
                      CoherentNoise,
                      Dropout,
                      Effect,
                      Gain,
                      GrayNoise,
                      LensDistortion,
                      LineJitter,
                      Lowpass,
                      SlowDrift,
                      SyncWobble,
                      Vibration,
                      VideoTiming,
                      gray_to_volts,
                      make_effect,
                      parse_effect,
                      volts_to_gray,
)
from .formation import Formation, project_truth
from .presets import PAPER, PRESETS, preset_effects
from .render import RENDER_MODES, disc_coverage_stack, render_discs
from .scene import Frame, Scene, camera_for_radius, render_target, stage_motion
from .simulator import Simulator, effect_rng

__all__ = [
    "RENDER_MODES", "disc_coverage_stack", "render_discs", "Formation", "project_truth",
    "Frame", "Scene", "render_target", "camera_for_radius", "stage_motion", "Simulator", "effect_rng",
    "EFFECTS", "Effect", "GrayNoise", "LineJitter", "SyncWobble", "SlowDrift", "Dropout", "Vibration",
    "Lowpass", "Gain", "CoherentNoise", "LensDistortion", "VideoTiming", "VOLTS_FULL_SCALE",
    "gray_to_volts", "volts_to_gray", "make_effect", "parse_effect", "PRESETS", "PAPER", "preset_effects",
]
