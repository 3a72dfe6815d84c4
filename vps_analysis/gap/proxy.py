"""Fast proxies of the centroid-moving catalogue effects, checked against the simulator.

A proxy adds to a baseline simulation's measured positions (F, N, 2) the displacement the
effect gives each feature, instead of re-rendering the images: whole-frame shifts
(``sync_wobble``, ``slow_drift``, ``dropout``, ``vibration``) move every centroid by the
shift itself (the simulator's own ``frame_shifts`` is called, so the models are the
catalogue's); ``line_jitter`` moves a feature by the mean of its scan lines' shifts weighted
by each line's share of the circle's area (what the weighted centroid does to an
area-sampled disc: each line's first moment moves with the line); ``lens_distortion``
moves each feature by the difference of its projections through the lens with and without
the extra coefficients. Each proxy is its effect module's ``GAP.proxy``
(:mod:`vps_centroid.sim.effects`); an effect without one moves every feature by its own
``frame_shifts``. ``test/gap/test_proxy.py`` checks each against full simulation.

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
from dataclasses import fields

import numpy as np

from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose
from vps_centroid.sim.effects import EFFECTS, REGISTRY, gap_model
from vps_centroid.target import Target

__all__ = ["CENTROID_EFFECTS", "centroid_effects", "line_weights", "Proxy"]



def centroid_effects() -> tuple:
    """The catalogue's centroid-moving effects the gap fits (``GAP.kind == "centroid"``), in
    catalogue order (read from the registry each time: a user's effect registered later
    counts)."""
    return tuple(n for n, g in REGISTRY.items() if g is not None and g.kind == "centroid")


#: the built-in ones, as of import (kept for callers of the older name)
CENTROID_EFFECTS = centroid_effects()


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
        #: measured inputs an effect's fit leaves for its proxy (rolling_shutter: the
        #: recording's own whole-frame motion rate), keyed by the effect
        self.shared: dict = {}

    # -- helpers for the effect modules' proxies (vps_centroid.sim.effects.*.GAP.proxy) -----
    def line_normals(self, key: str = "line_jitter") -> np.ndarray:
        """(F, H) standard normals of the replica, one per frame and image row (cached)."""
        if self._e is None:
            self._e = _rng(self.seed, key).standard_normal((self.t.size, self.height))
        return self._e

    def line_normals_clipped(self) -> np.ndarray:
        """:meth:`line_normals` clipped at 6 (as the catalogue clips at 6 sigma)."""
        if self._ec is None:
            self._ec = np.clip(self.line_normals(), -6, 6)
        return self._ec

    def rng(self, name: str, stream: int = 0) -> np.random.Generator:
        """A fresh generator of (replica seed, effect name, stream): the same draws for every
        parameter value (common random numbers)."""
        return _rng(self.seed, name, stream)

    @staticmethod
    def fields_of(cls, params: dict) -> dict:
        """The entries of ``params`` that are fields of effect class ``cls`` (a fit's derived
        quantities, e.g. ``white_fraction``, are not)."""
        known = {f.name for f in fields(cls)}
        return {k: v for k, v in params.items() if k in known}

    def frame_shift_displacement(self, effect, name: str) -> np.ndarray:
        """(F, N, 2): every feature moved by the effect's own whole-frame ``frame_shifts``."""
        F, N = self.t.size, self.W.shape[1]
        sh = effect.frame_shifts(self.t, _rng(self.seed, name))
        return np.broadcast_to(sh[:, None, :], (F, N, 2)).copy()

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
        gm = gap_model(name)
        if gm is not None and gm.proxy is not None:
            return gm.proxy(self, params)
        cls = EFFECTS[name]
        return self.frame_shift_displacement(cls(**self.fields_of(cls, params)), name)
