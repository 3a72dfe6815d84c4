"""Fast proxies of the centroid-moving catalogue effects, checked against the simulator.

A proxy adds to a baseline simulation's measured positions (F, N, 2) the displacement the
effect gives each feature, instead of re-rendering the images: whole-frame shifts
(``sync_wobble``, ``slow_drift``, ``dropout``, ``vibration``) move every centroid by the
shift itself (the simulator's own ``frame_shifts`` is called, so the models are the
catalogue's); ``line_jitter`` moves a feature by the mean of its scan lines' shifts weighted
by each line's share of the circle's area (what the weighted centroid does to an
area-sampled disc: each line's first moment moves with the line); ``lens_distortion``
moves each feature by the difference of its projections through the lens with and without
the extra coefficients. ``test/gap/test_proxy.py`` checks each against full simulation.

Randomness: the standard draws of each (replica, effect) come from a generator seeded by
(replica seed, effect name) and are reused for every parameter value: common random
numbers, so the fit's objective is a smooth, deterministic function of the parameters.

References
----------
Seed paper sections 2 (lens), 3.2.2 (jitter, sync, VCR/TBC), 3.2.4 (jitter vs radius).
"""
from __future__ import annotations

import math
import zlib

import numpy as np
from scipy.signal import lfilter

from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose
from vps_centroid.sim.effects import LensDistortion, make_effect
from vps_centroid.target import Target

__all__ = ["CENTROID_EFFECTS", "line_weights", "Proxy"]

CENTROID_EFFECTS = ("line_jitter", "sync_wobble", "slow_drift", "dropout", "vibration", "lens_distortion")


def line_weights(ref_xy: np.ndarray, radius_px: np.ndarray, height: int, sub: int = 8) -> np.ndarray:
    """(H, N) share of each feature's area on each image row (columns sum to 1).

    ref_xy : (N, 2) px centres; radius_px : (N,) px; rows span y in [i - 0.5, i + 0.5].
    """
    n = len(ref_xy)
    w = np.zeros((height, n))
    ys = (np.arange(sub) + 0.5) / sub - 0.5
    for j, ((_cx, cy), r) in enumerate(zip(ref_xy, radius_px)):
        if not (np.isfinite(cy) and np.isfinite(r)):
            continue
        lo, hi = max(0, int(math.floor(cy - r - 1))), min(height, int(math.ceil(cy + r + 2)))
        rows = np.arange(lo, hi)
        yy = rows[:, None] + ys[None, :] - cy
        chord = 2.0 * np.sqrt(np.clip(r * r - yy * yy, 0.0, None))
        w[lo:hi, j] = chord.mean(1)
    s = w.sum(0)
    return w / np.where(s > 0, s, 1.0)


def _rng(seed: int, name: str, stream: int = 0) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(name.encode()), stream])


#: displacements kept per replica (the fixed effects of a combination plus recent trials)
MEMO_SIZE = 16


class Proxy:
    """Displacements of catalogue effects for one replica (its seed, times, features).

    Parameters
    ----------
    seed : int
        The replica's seed (common random numbers across parameter values).
    t_s : (F,) s
    ref_xy : (N, 2) px, radius_px : (N,) px
    height : int, image rows
    camera : CameraModel (the CameraInfo model), target : Target, pose : Pose, ids : (N,) int
    """

    def __init__(self, seed, t_s, ref_xy, radius_px, height, camera: CameraModel, target: Target,
                 pose: Pose, ids):
        self.seed = int(seed)
        self.t = np.asarray(t_s, dtype=np.float64)
        self.W = line_weights(ref_xy, radius_px, height)
        self.height = height
        self.camera, self.target, self.pose, self.ids = camera, target, pose, np.asarray(ids)
        self._e = None
        self._ec = None
        self._memo: dict = {}

    def _jitter_clipped(self):
        if self._ec is None:
            self._ec = np.clip(self._jitter_normals(), -6, 6)
        return self._ec

    def _jitter_normals(self):
        if self._e is None:
            self._e = _rng(self.seed, "line_jitter").standard_normal((self.t.size, self.height))
        return self._e

    def displacement(self, name: str, params: dict) -> np.ndarray:
        """(F, N, 2) px displacement of effect ``name`` with ``params`` (read-only array).

        Memoised on (name, params): a fit re-evaluates the fixed effects of a combination at
        every step, and the displacement depends only on them and the replica's seed.
        """
        key = (name, tuple(sorted((k, v if not isinstance(v, list) else tuple(v)) for k, v in params.items())))
        d = self._memo.get(key)
        if d is None:
            d = self._displacement(name, params)
            d.setflags(write=False)
            if len(self._memo) >= MEMO_SIZE:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = d
        return d

    def _displacement(self, name: str, params: dict) -> np.ndarray:
        F, N = self.t.size, self.W.shape[1]
        if name == "line_jitter":
            sigma = float(params.get("sigma_px", 0.0))
            # (white_equivalent_sigma_px is derived, for reports)
            rho = float(params.get("line_correlation", 0.0))
            if rho > 0:
                e = self._jitter_normals()
                c = math.sqrt(1.0 - rho * rho)
                e = e.copy()
                e[:, 0] /= c
                e = np.clip(lfilter([c], [1.0, -rho], e, axis=1), -6, 6)
            else:
                e = self._jitter_clipped()
            d = np.zeros((F, N, 2))
            d[:, :, 0] = sigma * (e @ self.W)
            return d
        if name == "lens_distortion":
            ld = LensDistortion(**{k: float(v) for k, v in params.items()})
            pts = self.pose.apply(self.target.points()[self.ids])
            d0 = self.camera.project(pts)
            d1 = ld.distort(self.camera).project(pts)
            return np.broadcast_to((d1 - d0)[None], (F, N, 2)).copy()
        if name == "vibration" and float(params.get("white_fraction", 0.0)) > 0.0:
            # a white and a correlated component: each the catalogue's Vibration, own draws
            wf = float(params["white_fraction"])
            sx, sy = float(params["sigma_x_px"]), float(params["sigma_y_px"])
            cor = make_effect(name, sigma_x_px=sx * math.sqrt(1 - wf), sigma_y_px=sy * math.sqrt(1 - wf),
                              correlation_time_s=float(params["correlation_time_s"]))
            wh = make_effect(name, sigma_x_px=sx * math.sqrt(wf), sigma_y_px=sy * math.sqrt(wf),
                             correlation_time_s=0.0)
            sh = cor.frame_shifts(self.t, _rng(self.seed, name)) + wh.frame_shifts(self.t, _rng(self.seed, name, 1))
            return np.broadcast_to(sh[:, None, :], (F, N, 2)).copy()
        eff = make_effect(name, **{k: v for k, v in params.items() if not k.startswith("white_")})
        sh = eff.frame_shifts(self.t, _rng(self.seed, name))
        return np.broadcast_to(sh[:, None, :], (F, N, 2)).copy()
