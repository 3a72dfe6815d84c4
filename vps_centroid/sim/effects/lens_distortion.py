"""``lens_distortion``: see :class:`LensDistortion` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...camera import CameraModel
from ._base import Effect, FitPlan, GapModel, check

__all__ = ['LensDistortion']


@dataclass(frozen=True)
class LensDistortion(Effect):
    """Radial/tangential distortion of the true lens not in the published model (section 2).

    The plumb_bob coefficients are *added* to the camera model's when forming the image
    (the CameraInfo keeps the model's), so centroids land where the real lens puts them and
    an analysis that trusts the model sees the difference.

    Moves: the mean positions (a static, position-dependent bias growing with distance
    from the principal point) and so the pose; not the repeatability.

    Parameters
    ----------
    k1, k2, p1, p2, k3 : float
        OpenCV plumb_bob coefficients (dimensionless, normalized image coordinates).
    """

    name: ClassVar[str] = "lens_distortion"
    stage: ClassVar[str] = "lens"
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0

    def __post_init__(self):
        for n in ("k1", "k2", "p1", "p2", "k3"):
            check(f"lens_distortion.{n}", getattr(self, n))

    def distort(self, camera: CameraModel) -> CameraModel:
        d = tuple(float(a) + b for a, b in zip(camera.dist[:5], (self.k1, self.k2, self.p1, self.p2, self.k3)))
        return CameraModel(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy, d,
                           camera.rectified)


# -- gap diagnosis ------------------------------------------------------------------------
def _proxy(px, params):
    """Each feature moves by the difference of its projections through the lens with and
    without the extra coefficients (static)."""
    F, N = px.t.size, px.W.shape[1]
    ld = LensDistortion(**{k: float(v) for k, v in params.items()})
    pts = px.pose.apply(px.target.points()[px.ids])
    d0 = px.camera.project(pts)
    d1 = ld.distort(px.camera).project(pts)
    return np.broadcast_to((d1 - d0)[None], (F, N, 2)).copy()


def _fit(fc):
    """Only k1 is identifiable from one pose (k2, k3 and the tangential terms trade with it
    and with the pose): a bounded search in [-0.6, 0.6]."""
    def unpack(v):
        return {"k1": float(v[0])}
    return FitPlan(np.array([0.0]), unpack, method="bounded", bounds=(-0.6, 0.6),
                   options={"xatol": 1e-3, "maxiter": 40})


def _words(p):
    return f"lens distortion the CameraInfo lacks: radial k1 = {p['k1']:+.4f}"


EFFECT = LensDistortion
#: held out by features (a checkerboard: one colour fit, the other held out); a static pattern
GAP = GapModel(kind="centroid", stats=("spatial_rms", "radial_coef"), split="features", fit=_fit, proxy=_proxy,
               static=True, min_features_per_split=6, words=_words)
