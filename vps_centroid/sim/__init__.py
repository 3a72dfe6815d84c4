"""The simulator: scene, image formation and the effect catalogue (no rclpy)."""
from .formation import Formation, project_truth
from .render import RENDER_MODES, disc_coverage_stack, render_discs
from .scene import Frame, Scene, camera_for_radius, render_target, stage_motion

__all__ = ["RENDER_MODES", "disc_coverage_stack", "render_discs", "Formation", "project_truth",
           "Frame", "Scene", "render_target", "camera_for_radius", "stage_motion"]
