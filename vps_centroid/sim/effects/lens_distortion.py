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


#: the lens a recording must be able to show before its gap may be called unexplained: a
#: strong machine-vision lens's radial term (|k1| 0.1 moves a VGA image corner by pixels). On
#: a small target the pose absorbs most of a radial pattern (scale, then perspective): what
#: is left after the pose fit grows as the target's extent cubed, e.g. at 0.5 m with 11 px
#: circles (VGA) 0.039 px rms per unit k1 on 3x3, 0.57 on 6x6, 2.1 on 10x8, so with the
#: spatial statistics' 0.002 px resolution k1 >= 0.15 shows on 3x3, 0.011 on 6x6, 0.003 on 10x8
K1_MATTERS = 0.1
#: the smallest |k1| the spatial statistics show at their best resolution (3 x 0.002 px), per
#: target size, times the circles' radius (px): front-on at 0.5 m, the matrix's 0.02 m pitch
#: and 0.005 m circles; the residual after the pose fit grows with the focal length, so the
#: limit falls as 1 / radius (``test_geometric`` recomputes these with :func:`_limit`)
LIMIT_K1_TIMES_RADIUS_PX = {"3x3": 1.72, "6x6": 0.123, "10x8": 0.032}
#: the k1 of the sensitivity computation (the pattern is linear in k1 this small)
_K1_PROBE = 0.01


def _limit(fc, target) -> float:
    """Smallest |k1| whose residual pattern after the pose fit (``fc.spatial_rms``) stands
    ``fc.screen_z`` of the spatial statistic's standard error out, for ``target`` seen at the
    baseline's pose (inf when the target leaves the image or the fit fails)."""
    pts = fc.pose.apply(target.points())
    d0 = fc.camera.project(pts)
    w, h = fc.camera.width, fc.camera.height
    if not (np.all(np.isfinite(d0)) and d0[:, 0].min() > 0 and d0[:, 1].min() > 0 and d0[:, 0].max() < w
            and d0[:, 1].max() < h):
        return float("inf")
    d1 = LensDistortion(k1=_K1_PROBE).distort(fc.camera).project(pts)
    ids = np.arange(len(d1))
    sens = (fc.spatial_rms(d1, ids, target) - fc.spatial_rms(d0, ids, target)) / _K1_PROBE
    u = fc.u_all("spatial_rms")
    return float(fc.screen_z * u / sens) if sens > 0 and np.isfinite(u) else float("inf")


def _unseen(fc):
    """Too few features for the lens: the smallest k1 this target shows is above
    ``K1_MATTERS``, so an unexplained gap cannot exclude a lens (with the limit for larger
    grids of the same circles and pitch, when they fit the image)."""
    tgt = fc.target
    lim = _limit(fc, tgt)
    if not lim > K1_MATTERS:
        return None
    alt = []
    for r, c in ((6, 6), (8, 10)):
        if r * c <= tgt.rows * tgt.cols:
            continue
        a = _limit(fc, type(tgt)(rows=r, cols=c, pitch_m=tgt.pitch_m, radius_m=tgt.radius_m, polarity=tgt.polarity,
                                 grid=tgt.grid))
        if np.isfinite(a):
            alt.append(f"{c}x{r}: k1 >= {a:.2g}")
    n = tgt.rows * tgt.cols
    more = (f"; the same circles in a larger grid would show {', '.join(alt)}" if alt
            else "; a target with more features further from the image centre would")
    return {"effects": ["lens_distortion"],
            "reason": f"a lens distortion the CameraInfo lacks, but too few features to show one: on these {n} "
                      f"features the pose fit absorbs a radial pattern below k1 = {lim:.2g} (a lens that matters "
                      f"has |k1| up to {K1_MATTERS:g}){more}",
            "seconds": float("nan")}


def _words(p):
    return f"lens distortion the CameraInfo lacks: radial k1 = {p['k1']:+.4f}"


EFFECT = LensDistortion
#: held out by features (a checkerboard: one colour fit, the other held out); a static pattern
GAP = GapModel(kind="centroid", stats=("spatial_rms", "radial_coef"), split="features", fit=_fit, proxy=_proxy,
               static=True, min_features_per_split=6, unseen=_unseen, words=_words)
