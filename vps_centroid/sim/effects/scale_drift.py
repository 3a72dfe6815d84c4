"""``scale_drift``: see :class:`ScaleDrift` (physics, parameters, what it moves) and ``GAP``
(its model in the gap diagnosis)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...camera import CameraModel
from ._base import Effect, FitPlan, GapModel, check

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


# -- gap diagnosis ------------------------------------------------------------------------
def _proxy(px, params):
    """Each feature moves radially about the CameraInfo's principal point by
    ``(x - pp) (f(t) / f0 - 1)`` at the replica's frame times (its projected position)."""
    a = float(np.clip(params.get("amplitude_ppm", 0.0), -MAX_AMPLITUDE_PPM, MAX_AMPLITUDE_PPM))
    tau = float(params.get("time_constant_s", 0.0))
    if a == 0.0 or not tau > 0.0:                   # the diagnosis's "off" (zeroed) parameters
        return np.zeros((px.t.size, len(px.ids), 2))
    sd = ScaleDrift(amplitude_ppm=a, time_constant_s=tau)
    d0 = px.camera.project(px.pose.apply(px.target.points()[px.ids]))            # (N, 2)
    rel = d0 - np.array([px.camera.cx, px.camera.cy])
    return (sd.scale_at(px.t) - 1.0)[:, None, None] * rel[None, :, :]


def scale_series(xy: np.ndarray) -> np.ndarray:
    """(F,) scale change of each frame's positions about their mean (relative to the
    recording's mean), least squares on (x - m) with a free translation; NaN-tolerant."""
    ref = np.nanmean(xy, axis=0)                                  # (N, 2)
    r = xy - ref[None]
    ok = np.isfinite(r).all(axis=2)                              # (F, N)
    s = np.zeros(xy.shape[0])
    for n in range(xy.shape[0]):
        q = ok[n]
        if q.sum() < 3:
            continue
        rel = ref[q] - ref[q].mean(axis=0)
        rn = r[n, q] - r[n, q].mean(axis=0)                       # the translation removed
        s[n] = float(np.sum(rn * rel) / np.sum(rel * rel))
    return s


#: the time constant is told apart from the amplitude when the fit's relative standard error
#: of tau is below this (20 % is then 2.5 standard errors); beyond, only the rate a / tau is
TAU_REL_SE_MAX = 0.08


def direct_fit(t: np.ndarray, s: np.ndarray, duration_s: float) -> tuple[float, float, float]:
    """Least-squares fit of ``a (1 - exp(-t / tau)) + c`` to a scale series ``s``: a and c
    linear on a grid of 240 tau from 1/50 of the recording to 50 times it, then tau refined
    by a bounded 1-D search between the grid's neighbours.

    Returns (a, tau, rel_se): ``rel_se`` is the standard error of log tau from the curvature
    of the profile sum of squares (a and c refitted at each tau) and the residual variance:
    large when tau is far beyond the recording (a straight line: a and tau trade off)."""
    t = np.asarray(t, dtype=np.float64)
    T = float(duration_s)

    def sse(tau):
        A = np.stack([-np.expm1(-t / tau), np.ones_like(t)], axis=1)
        coef, *_ = np.linalg.lstsq(A, s, rcond=None)
        return float(np.sum((A @ coef - s) ** 2)), float(coef[0])
    grid = np.geomspace(T / 50, 50 * T, 240)
    e = [sse(tau)[0] for tau in grid]
    k = int(np.argmin(e))
    lo, hi = math.log(grid[max(k - 1, 0)]), math.log(grid[min(k + 1, grid.size - 1)])
    from scipy.optimize import minimize_scalar
    r = minimize_scalar(lambda u: sse(math.exp(u))[0], bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-4})
    tau = float(math.exp(r.x)) if r.fun <= e[k] else float(grid[k])
    e0, a = sse(tau)
    h = 0.05
    curv = (sse(tau * math.exp(h))[0] - 2 * e0 + sse(tau * math.exp(-h))[0]) / (h * h)
    var = e0 / max(t.size - 3, 1)
    rel_se = math.sqrt(2.0 * var / curv) if curv > 0 else float("inf")
    return a, tau, rel_se


def _fit(fc):
    """The direct estimate, kept as it is (method ``none``): the per-frame scale of the
    positions about their mean (:func:`scale_series`), fitted by ``a (1 - exp(-t / tau)) + c``
    (:func:`direct_fit`). That least-squares fit on every frame's scale is what identifies tau;
    the gap's block statistics hardly do (a Nelder-Mead on the gap walked along the a-tau
    valley: tau 26 % short on the test recording, the direct fit 1.7 %). When tau's relative
    standard error exceeds :data:`TAU_REL_SE_MAX` (tau well beyond the recording: a straight
    line over it), only a / tau is identified: noted, and ``cannot tell`` a from tau."""
    t = np.asarray(fc.rec.t_s, dtype=np.float64)
    s = scale_series(fc.rec.xy)
    T = float(fc.duration_s)
    a, tau, rel_se = direct_fit(t, s, T)
    note = ""
    if not rel_se <= TAU_REL_SE_MAX:
        note = (f"time constant {tau:.3g} s (+-{100 * min(rel_se, 9.99):.0f} %) against a recording of {T:.3g} s: "
                f"the scale grows nearly linearly over it, at {a * 1e6 / tau:.3g} ppm/s; only amplitude / time "
                f"constant is identified")

    def unpack(v):
        return {"amplitude_ppm": float(np.clip(v[0] * 1e3, -MAX_AMPLITUDE_PPM, MAX_AMPLITUDE_PPM)),
                "time_constant_s": float(math.exp(min(max(v[1], -7.0), 16.0))),   # 1 ms .. 100 days
                "time_constant_rel_se": float(min(rel_se, 1e3))}
    return FitPlan(np.array([a * 1e6 / 1e3, math.log(tau)]), unpack, method="none", note=note)


def _cannot_tell(params, fc):
    """The time constant not told from the amplitude (relative standard error above
    :data:`TAU_REL_SE_MAX`): only their ratio, the rate, is seen."""
    se = float(params.get("time_constant_rel_se", 0.0))
    if not se > TAU_REL_SE_MAX:
        return None
    tau, a = float(params["time_constant_s"]), float(params["amplitude_ppm"])
    T = float(fc.duration_s)
    return {"effects": ["scale_drift"],
            "reason": f"a thermal scale drift growing nearly linearly over the recording ({a / tau:.3g} ppm/s): "
                      f"its final amplitude and time constant (fitted {a:.3g} ppm, {tau:.3g} s +-{100 * min(se, 9.99):.0f} "
                      f"%) trade off until the recording spans about a time constant",
            "seconds": max(T, min(tau, 1e6))}


def _describe(p) -> str:
    a, tau = float(p["amplitude_ppm"]), float(p["time_constant_s"])
    return (f"thermal scale drift: the focal length grows by {a:.3g} ppm with a time constant of "
            f"{tau:.3g} s ({math.log(2) * tau:.3g} s to half)")


EFFECT = ScaleDrift
#: held out by features (a checkerboard): the drift is one function of time for all of them,
#: and their time series are all seen; it moves the per-feature scatter (far features more)
GAP = GapModel(kind="centroid", stats=("dif_std", "std_x", "std_y"), split="features", fit=_fit, proxy=_proxy,
               min_features_per_split=6, cannot_tell=_cannot_tell, words=_describe)
