"""The simulator: scene, image formation and the effect catalogue (no rclpy)."""
from .render import RENDER_MODES, disc_coverage_stack, render_discs

__all__ = ["RENDER_MODES", "disc_coverage_stack", "render_discs"]
