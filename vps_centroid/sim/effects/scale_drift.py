"""``scale_drift``: see :class:`ScaleDrift` (physics, parameters, what it moves). No ``GAP``
yet: the gap diagnosis does not fit it."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...camera import CameraModel
from ._base import Effect, GapModel, check

__all__ = ["ScaleDrift"]

#: largest |amplitude_ppm| accepted (1 %: far beyond a lens's thermal focal change)
MAX_AMPLITUDE_PPM = 1e4


@dataclass(frozen=True)
class ScaleDrift(Effect):
    """Thermal warm-up of the camera: the true focal length grows exponentially to a new value.

    ``f(t) = f0 (1 + a (1 - exp(-t / tau)))`` with ``a = amplitude_ppm * 1e-6``, on both fx and
    fy, ``t`` from the first frame (s). The principal point stays, so every feature moves
    radially about it, by ``rho (f(t) / f0 - 1)`` at radius ``rho`` px, and grows by the same
    factor. It acts in image formation, like ``lens_distortion``: the formed image changes,
    the published CameraInfo (the scene's camera) does not; each frame is formed through its
    own camera (:meth:`camera_at`), and the frame's truth (``centres_px``) is where that
    camera puts the features.

    Moves: the mean positions, slowly (a trend over the recording, larger away from the
    principal point) and so the pose's distance; the radial coefficient of the residuals
    changes over time; not the repeatability within a block.

    Parameters
    ----------
    amplitude_ppm : float
        Final relative growth of the focal length (parts per million), in
        [-10000, 10000] (negative: it shrinks).
    time_constant_s : float
        Warm-up time constant tau (s), > 0.
    """

    name: ClassVar[str] = "scale_drift"
    stage: ClassVar[str] = "lens"
    amplitude_ppm: float = 100.0
    time_constant_s: float = 600.0

    def __post_init__(self):
        check("scale_drift.amplitude_ppm", self.amplitude_ppm, lo=-MAX_AMPLITUDE_PPM, hi=MAX_AMPLITUDE_PPM)
        check("scale_drift.time_constant_s", self.time_constant_s, lo=0.0, lo_open=True)

    def scale_at(self, t_s) -> np.ndarray:
        """f(t) / f0 at times ``t_s`` (s)."""
        t = np.asarray(t_s, dtype=np.float64)
        return 1.0 + self.amplitude_ppm * 1e-6 * -np.expm1(-t / self.time_constant_s)

    def distort(self, camera: CameraModel) -> CameraModel:
        """The static part of the true lens: none (f(0) = f0)."""
        return camera

    def camera_at(self, camera: CameraModel, t_s: float) -> CameraModel:
        """The true camera at time ``t_s``: fx and fy scaled by f(t) / f0, the rest kept."""
        k = float(self.scale_at(t_s))
        if k == 1.0:
            return camera
        return CameraModel(camera.width, camera.height, camera.fx * k, camera.fy * k, camera.cx, camera.cy,
                           camera.dist, camera.rectified)

    @property
    def max_shift_px(self) -> float:
        return 0.0


def _describe(p) -> str:
    a, tau = float(p["amplitude_ppm"]), float(p["time_constant_s"])
    return (f"thermal scale drift: the focal length grows by {a:.3g} ppm with a time constant of "
            f"{tau:.3g} s ({math.log(2) * tau:.3g} s to half)")


EFFECT = ScaleDrift
GAP = GapModel(kind="none", not_fitted="scale_drift is not fitted by this version of the gap diagnosis",
               words=_describe)
