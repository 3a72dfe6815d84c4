"""``compression``: JPEG as a compressed image transport delivers frames (see
:class:`Compression`) and ``GAP``."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from ...errors import ParameterError
from ._base import Effect, FitPlan, GapModel, RenderedModel, check

__all__ = ["Compression"]


@dataclass(frozen=True)
class Compression(Effect):
    """Each quantized frame encoded as JPEG at ``quality`` and decoded again, with OpenCV
    (``cv2.imencode('.jpg', img, [IMWRITE_JPEG_QUALITY, q])``, then ``cv2.imdecode``): what
    ``image_transport``'s ``compressed`` plugin delivers. Acts in the ``image`` stage, after
    quantization (the camera's own output). 8-bit frames only (JPEG is 8-bit).

    Moves: the gray-level noise (8x8 blocks quantize it away at low quality and add block
    edges), the edge profile of each circle (ringing), and so centroids by up to a few
    hundredths of a pixel at q < 50, differently for each circle's phase against the 8x8 grid.

    Parameters
    ----------
    quality : int
        JPEG quality, a whole number in [1, 100].
    """

    name: ClassVar[str] = "compression"
    stage: ClassVar[str] = "image"
    quality: float = 80

    def __post_init__(self):
        check("compression.quality", self.quality, lo=1, hi=100, integer=True)

    def apply_image(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if img.dtype != np.uint8:
            raise ParameterError(f"compression needs 8-bit frames (JPEG), got {img.dtype}")
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(self.quality)])
        if not ok:                                   # pragma: no cover - OpenCV always encodes uint8
            raise ParameterError("compression: OpenCV could not encode the frame")
        return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)


# -- gap diagnosis ------------------------------------------------------------------------
#: qualities tried by the recompression test
GHOST_QUALITIES = tuple(range(1, 101))
#: a frame is JPEG at quality q when recompressing it at q changes it by less than this
#: fraction of the change at the qualities within 3 of q, and by less than at q = 100 (the
#: same encoder's tables reproduce a decoded frame almost exactly, 0 at q <= 55 here, a third
#: of its neighbours' at q = 90; an uncompressed frame's change falls steadily toward q = 100)
GHOST_RATIO = 0.6


def _recompress(img: np.ndarray, q: int) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(q)])
    return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)


def jpeg_ghost(frames) -> dict:
    """The JPEG recompression test ("JPEG ghost") of 8-bit frames.

    Each frame is encoded again with OpenCV at every quality q in 1..100 and decoded; the mean
    absolute change ``err(q)`` is near 0 at the quality the frame was compressed with (the
    same quantization tables put every DCT coefficient back on its grid) and larger on both
    sides. An uncompressed frame's change only falls toward q = 100 (:data:`GHOST_RATIO`).

    Returns dict ``quality`` (the q of the dip, or None when there is none), ``err`` (its
    change, gray), ``neighbours`` (the smallest change at the qualities within 3 of it, gray),
    ``err_100`` (the change at q = 100, gray).
    """
    fr = [np.asarray(f) for f in frames if np.asarray(f).dtype == np.uint8]
    if not fr:
        return {"quality": None, "err": float("nan"), "neighbours": float("nan"), "err_100": float("nan")}
    err = np.array([np.mean([np.mean(np.abs(_recompress(f, q).astype(np.float64) - f)) for f in fr])
                    for q in GHOST_QUALITIES])
    cand = err[:-1]                                   # a dip below q = 100 (100 is every frame's floor)
    k = int(np.argmin(cand))
    nb = np.concatenate([err[max(k - 3, 0):k], err[k + 1:k + 4]])
    nmin = float(nb.min()) if nb.size else float("nan")
    q = GHOST_QUALITIES[k] if nb.size and err[k] < GHOST_RATIO * nmin and err[k] < err[-1] else None
    return {"quality": q, "err": float(err[k]), "neighbours": nmin, "err_100": float(err[-1])}


def _screen(zs, fc):
    """A candidate when the recording's frames are JPEG (:func:`jpeg_ghost` finds a quality)."""
    g = getattr(fc.rec, "jpeg", None)
    if g is None:
        return False, ("not fitted: the recording's frames were not tested for JPEG (not 8-bit); JPEG moves "
                       "centroids only as more per-feature scatter, which centroids alone cannot tell from "
                       "gray noise")
    if g["quality"] is None:
        return False, (f"not fitted: no sign in this recording (recompressing its frames changes them at every "
                       f"quality: least {g['err']:.3g} gray against {g['neighbours']:.3g} next to it)")
    return True, ""


#: the baseline replica rendered again through JPEG at the quality (the same seed: the same
#: gray-noise draws), measured, minus the replica's own positions: JPEG's own displacement of
#: every feature in every frame
def _key(params) -> int:
    return int(round(float(params.get("quality", 0))))


_RENDERED = RenderedModel("compression", _key)


#: bisection steps of the noise before JPEG (each a render of NOISE_FRAMES frames), and its range
NOISE_STEPS = 10
NOISE_FRAMES = 8
NOISE_MAX = 8.0


def noise_before_jpeg(fc, q: int):
    """The gray noise the camera had before JPEG at quality ``q``: the baseline's noise is
    measured (§3.2.1) on the decoded frames, in which JPEG has quantized most of it away
    (0.7 gray at the plate reads 0.016 at q 55), so a replica rendered through JPEG with it
    would be smoother than the recording. An extra :class:`~vps_centroid.sim.effects.GrayNoise`
    (plate and circle std, linear in the level between them, as the baseline's) is found by
    bisection, each region on its own, such that the baseline rendered with it and JPEG at
    ``q`` (:data:`NOISE_FRAMES` frames, the first replica's seed) has the recording's measured
    per-pixel variance in both regions (the smallest such noise: below JPEG's dead zone any
    noise gives 0). Returns that GrayNoise, or None (no measurement)."""
    from .gray_noise import GrayNoise
    nm, bl = fc.rec.noise, fc.baseline
    if nm is None or bl is None:
        return None
    # the same for every fit of one diagnosis (the recording's noise, the baseline, the first
    # replica's seed, q): found once, kept on the first replica's proxy helper
    cache = fc.proxies[0].shared.setdefault("compression_noise", {})
    key = (int(q), fc.proxies[0].seed)
    if key in cache:
        return cache[key]
    P, C = float(bl.scene.plate_level), float(bl.scene.circle_level)
    want = np.array([nm.var_plate, nm.var_circle])
    lo, hi = np.zeros(2), np.full(2, NOISE_MAX)

    def extra(s):
        slope = (s[1] - s[0]) / (C - P) if abs(C - P) > 1 else 0.0
        return GrayNoise(sigma_gray=float(s[0]), slope_per_gray=float(slope), reference_gray=float(np.clip(P, 0, 255)))
    for _ in range(NOISE_STEPS):
        mid = 0.5 * (lo + hi)
        m = fc.simulate_replica(fc.proxies[0].seed, (extra(mid), Compression(quality=q)), n_frames=NOISE_FRAMES).noise
        got = np.array([m.var_plate, m.var_circle])
        # ">=": where JPEG quantizes a region's noise away entirely (0 at q 40 on the plate),
        # every noise below its dead zone gives the recording's 0: the smallest is kept
        hi, lo = np.where(got >= want, mid, hi), np.where(got >= want, lo, mid)
    cache[key] = extra(0.5 * (lo + hi))
    return cache[key]


def _fit(fc):
    """Measured, not fitted (method ``none``): the quality the recompression test finds; the
    gray noise before JPEG (:func:`noise_before_jpeg`); the baseline replicas are rendered
    with that noise through JPEG at the quality once (``_RENDERED``)."""
    q = int(fc.rec.jpeg["quality"])
    if fc.baseline is not None:
        extra = noise_before_jpeg(fc, q)
        _RENDERED.render(fc, Compression(quality=q), {"quality": q}, extra=() if extra is None else (extra,))
    return FitPlan(np.array([float(q)]), lambda v: {"quality": int(round(float(v[0])))}, method="none",
                   note="")


def _words(p):
    return f"JPEG compression at quality {int(p['quality'])} (measured by recompressing the frames)"


EFFECT = Compression
#: measured (the quality, from the frames' pixels) and simulated (the baseline through JPEG):
#: held out by time blocks (nothing is fitted; the held-out blocks test the rendered model);
#: static: JPEG's 8 x 8 grid biases every circle by its own phase (the spatial statistics move);
#: the rendered replicas' pixel statistics are the model's (JPEG correlates the plate's noise
#: along lines and quantizes it: hcorr, line coherence, the noise itself)
GAP = GapModel(kind="centroid", stats=("dif_std", "std_x", "std_y"), split="time", fit=_fit, proxy=_RENDERED.proxy,
               screen=_screen, words=_words, static=True, area_proxy=_RENDERED.area_proxy,
               pixel_proxy=_RENDERED.pixel_proxy)
