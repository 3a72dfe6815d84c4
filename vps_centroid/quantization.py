"""The estimators' spatial quantization error (seed paper section 3.1, Fig. 2), in the core.

One function computes a circle's centroid error over a grid of sub-pixel placements
(:func:`quantization_errors`); the Fig. 2 study of :mod:`vps_analysis.quantization` and
the covariance floor of :mod:`vps_centroid.pose` both use it. :func:`sigma_q_px` is the
std of that error at one radius for one estimator and image contrast, cached: it is the
``sigma_q`` of the paper's error budget, eq. (3), ``sigma_t^2 = sigma_j^2 + sigma_q^2``,
the part of the error that averaging frames of a still target does not remove.

With ``contrast_levels`` the rendered windows are rounded to whole gray levels as a
camera delivers them (background 0, circle ``contrast_levels``): for ``weighted`` and
``ellipse`` that rounding, not the pixel grid, is most of the error at 8 bits.
"""
from __future__ import annotations

import math
import os
import queue
import threading
import time
from functools import lru_cache

import numpy as np

from .errors import ParameterError
from .extract import ESTIMATORS, estimate_windows
from .sim.render import RENDER_MODES, disc_coverage_stack

__all__ = ["quantization_floor", "quantization_errors", "sigma_q_px", "subpixel_offsets", "quantization_covariance", "prefetch",
           "wait_prefetch",
           "warm_up"]


def subpixel_offsets(step: float) -> np.ndarray:
    """Offsets -0.5..0.5 px in ``step`` (which must divide 1 px evenly)."""
    if not (0 < step <= 0.5):
        raise ParameterError(f"step must be in (0, 0.5] px, got {step!r}")
    n = int(round(1.0 / step))
    if not math.isclose(n * step, 1.0, rel_tol=1e-9, abs_tol=1e-9):
        raise ParameterError(f"step must divide 1 px evenly (e.g. 0.05), got {step!r}")
    return np.linspace(-0.5, 0.5, n + 1)


def quantization_errors(radius_px: float, estimators=ESTIMATORS, *, step: float = 0.05, render="pathre16",
                        contrast_levels: float | None = None, half_offset: bool = False) -> dict:
    """{estimator: (P, 2) centroid error (px)} of a circle of ``radius_px`` moved over the
    (P = n x n) sub-pixel grid of ``step``.

    ``half_offset``: the grid shifted by half a step, -0.5 + step/2 .. 0.5 - step/2 (one period,
    no duplicated edge): it misses the symmetric placements (offset 0 or 1/2 px, where one axis's
    error vanishes), which a regular grid holds at 2 of every 1/step rows and columns.

    ``render``: a mode of :data:`vps_centroid.sim.render.RENDER_MODES`, or a dict
    estimator -> mode. ``contrast_levels``: None for the paper's convention (circle 255
    on 0, no rounding, binary threshold at half coverage 127.5), else the image's circle
    minus plate levels, with rounding to whole levels and the threshold midway.

    References
    ----------
    Seed paper section 3.1, Fig. 2.
    """
    r = float(radius_px)
    if not (math.isfinite(r) and r >= 0.5):
        raise ParameterError(f"radius must be >= 0.5 px, got {radius_px!r}")
    modes = {e: (render if isinstance(render, str) else render.get(e, "pathre16")) for e in estimators}
    for e, m in modes.items():
        if e not in ESTIMATORS:
            raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {e!r}")
        if m not in RENDER_MODES:
            raise ParameterError(f"render mode must be one of {RENDER_MODES}, got {m!r}")
    off = subpixel_offsets(step)
    if half_offset:
        off = off[:-1] + 0.5 * step
    dx, dy = np.meshgrid(off, off)
    size = 2 * int(math.ceil(r)) + 5
    c0 = (size - 1) / 2.0
    centres = np.stack([c0 + dx.ravel(), c0 + dy.ravel()], axis=1)
    fg = 255.0 if contrast_levels is None else float(contrast_levels)
    cache, out = {}, {}
    for e in estimators:
        mode = modes[e]
        if mode not in cache:
            stack = disc_coverage_stack(centres, r, (size, size), mode=mode) * fg
            cache[mode] = stack if contrast_levels is None else np.rint(stack)
        thr = 127.5 if contrast_levels is None else 0.5 * fg
        xy, _ = estimate_windows(cache[mode], estimator=e, threshold=thr, background=0.0, foreground=fg)
        out[e] = xy - centres
    return out


#: the floor's placements: the 0.05 px grid shifted by half a step. On the unshifted grid 10 % of
#: the points are symmetric placements with one axis's error exactly 0: for ``weighted`` at
#: r = 15 px, 190 levels, sigma_q came out 0.000339 px where a 0.01 px grid (and random
#: placements) give 0.000374-0.000376, and the averaged pose's floor 1.21x short. Shifted: 0.000396
#: (5 % over, the safe side), binary and ellipse within 0.3 % of the 0.01 px grid, same cost.
FLOOR_GRID = {"step": 0.05, "half_offset": True}


@lru_cache(maxsize=512)
def _sigma_q(estimator: str, radius_q: float, contrast_q: int | None) -> float:
    err = quantization_errors(radius_q, (estimator,), render="exact", contrast_levels=contrast_q,
                              **FLOOR_GRID)[estimator]
    return float(np.sqrt(0.5 * (np.nanvar(err[:, 0]) + np.nanvar(err[:, 1]))))


def sigma_q_px(estimator: str, radius_px: float, contrast_levels: float | None = None) -> float:
    """Std (px, per axis) of ``estimator``'s quantization error for a circle of
    ``radius_px`` at random sub-pixel placement, area-sampled (``exact``), with gray
    levels rounded at ``contrast_levels`` (None: unrounded, 255 on 0).

    Cached on the radius rounded to 0.25 px and the contrast to a whole level.
    """
    return _sigma_q(*_table_key(estimator, radius_px, contrast_levels))


def _table_key(estimator: str, radius_px: float, contrast_levels) -> tuple:
    """(estimator, radius rounded to 0.25 px, contrast rounded to a whole level or None): the
    cache key of the quantization tables, after checking the arguments."""
    if estimator not in ESTIMATORS:
        raise ParameterError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    r = float(radius_px)
    if not (math.isfinite(r) and 0.5 <= r <= 500):
        raise ParameterError(f"radius must be in [0.5, 500] px, got {radius_px!r}")
    c = None if contrast_levels is None else max(1, int(round(abs(float(contrast_levels)))))
    return estimator, round(r * 4) / 4, c


@lru_cache(maxsize=256)
def _error_maps(estimator: str, radius_q: float, contrast_q: int | None) -> np.ndarray:
    """(2, n, n) x and y error over one period of sub-pixel placement (:data:`FLOOR_GRID`)."""
    err = quantization_errors(radius_q, (estimator,), render="exact", contrast_levels=contrast_q,
                              **FLOOR_GRID)[estimator]
    n = int(round(math.sqrt(len(err))))
    maps = err.reshape(n, n, 2)                         # one period: no duplicated edge
    maps = np.nan_to_num(maps - np.nanmean(maps, axis=(0, 1)))
    return np.moveaxis(maps, 2, 0)                      # [axis, row (y offset), col (x offset)]


@lru_cache(maxsize=256)
def _autocorrelation(estimator: str, radius_q: float, contrast_q: int | None) -> np.ndarray:
    """(2, 2, n, n) R_ab[dy, dx] = mean over placements of e_a(p) e_b(p + d)."""
    m = _error_maps(estimator, radius_q, contrast_q)
    f = np.fft.fft2(m)
    n = m.shape[1] * m.shape[2]
    out = np.real(np.fft.ifft2(np.conj(f)[:, None] * f[None, :])) / n
    _done.add((estimator, radius_q, contrast_q))
    return out


def quantization_covariance(estimator: str, radius_px: float, xy_px, contrast_levels: float | None = None
                            ) -> np.ndarray:
    """(2K, 2K) covariance (px^2; order x0, y0, x1, y1, ...) of the quantization errors of
    K circles at image positions ``xy_px`` (K, 2), over an unknown placement of the whole
    pattern: circle k's error is e(p + u_k) with e the estimator's error over sub-pixel
    placement and u_k its position, so two circles whose positions differ by nearly whole
    pixels err alike (a grid whose pitch is close to a whole number of pixels behaves
    almost as one circle). ``R_ab(u_l - u_k)``, the periodic autocorrelation of e at the
    circles' relative sub-pixel offsets (0.05 px resolution). Its diagonal is sigma_q^2.
    """
    ac = _autocorrelation(*_table_key(estimator, radius_px, contrast_levels))
    n = ac.shape[-1]
    xy = np.asarray(xy_px, np.float64).reshape(-1, 2)
    d = xy[None, :, :] - xy[:, None, :]                  # (K, K, 2): u_l - u_k
    ix = np.rint(d[..., 0] * n).astype(np.int64) % n
    iy = np.rint(d[..., 1] * n).astype(np.int64) % n
    k = len(xy)
    out = ac.reshape(2, 2, n * n)[:, :, (iy * n + ix).ravel()].reshape(2, 2, k, k)    # [a, b, k, l]
    return out.transpose(2, 0, 3, 1).reshape(2 * k, 2 * k)


def quantization_floor(estimator: str, radius_px: float, xy_px, g: np.ndarray, contrast_levels: float | None = None
                       ) -> tuple[np.ndarray, float]:
    """``(g Q g^T, sigma_q)`` for Q = :func:`quantization_covariance` (same arguments) and a
    linear map ``g`` (m, 2K) of the centroids (the pose's least squares), in one compiled call
    that does not build the (2K, 2K) Q; sigma_q is the rms of Q's diagonal (all equal:
    the table at zero offset)."""
    from . import _kernels

    ac = _autocorrelation(*_table_key(estimator, radius_px, contrast_levels))
    n = ac.shape[-1]
    xy = np.ascontiguousarray(xy_px, np.float64).reshape(-1, 2)
    floor = _kernels.quantization_sandwich(ac.reshape(2, 2, n * n), n, xy, np.ascontiguousarray(g, np.float64))
    return floor, math.sqrt(0.5 * (float(ac[0, 0, 0, 0]) + float(ac[1, 1, 0, 0])))


# ---- off the hot path -------------------------------------------------------------------
# A live node meets a new (radius, contrast) key whenever the target moves or the light
# changes by a gray level; each costs 30-70 ms of rendering. prefetch() computes the keys
# next to the one in use on a background thread, so that the frame which needs one finds it
# cached: the numbers are the same (the same function, the same key), only the time moves.
_queue: queue.Queue = queue.Queue()
_queued: set = set()
_lock = threading.Lock()
_worker: threading.Thread | None = None


def _work() -> None:
    try:   # Linux: a thread id is a process id to setpriority; the guesses yield to the frames
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
    except (AttributeError, OSError):
        pass
    while True:
        key = _queue.get()
        try:
            _autocorrelation(*key)
        except Exception:  # noqa: BLE001 - a background guess must never hurt; the caller computes it itself
            pass
        finally:
            with _lock:
                _queued.discard(key)


_done: set = set()      # keys whose table is cached
_last_prefetch: tuple | None = None


def _key(estimator: str, radius_px: float, contrast_levels) -> tuple:
    c = None if contrast_levels is None else max(1, int(round(abs(float(contrast_levels)))))
    return estimator, round(float(radius_px) * 4) / 4, c


def prefetch(estimator: str, radius_px: float, contrast_levels: float | None = None) -> None:
    """Compute, on a background thread at the lowest priority, the covariance tables of the
    keys next to this one (radius +-0.25 px, contrast +-1 and +-2 levels), so that :func:`quantization_covariance`
    finds them cached when the circles' size or the light changes a little."""
    global _worker
    if estimator not in ESTIMATORS or not (math.isfinite(radius_px) and 0.5 <= radius_px <= 500):
        return
    global _last_prefetch
    e, r, c = _key(estimator, radius_px, contrast_levels)
    if (e, r, c) == _last_prefetch:
        return                      # the same key as the last frame's: its neighbours are queued or done
    _last_prefetch = (e, r, c)
    keys = [(e, r + dr, None if c is None else c + dc) for dr, dc in
            ((0.0, 1), (0.0, -1), (0.25, 0), (-0.25, 0), (0.0, 2), (0.0, -2))]
    with _lock:
        if _worker is None:
            _worker = threading.Thread(target=_work, name="vps_quantization_prefetch", daemon=True)
            _worker.start()
        for key in keys:
            if key[1] >= 0.5 and (key[2] is None or key[2] >= 1) and key not in _done and key not in _queued:
                _queued.add(key)
                _queue.put(key)


def wait_prefetch(timeout_s: float) -> bool:
    """Wait until the background thread has computed every key :func:`prefetch` queued (a
    benchmark's warm-up: its tables are start-up work, and the thread competes with the
    frames' thread for the GIL while it runs); True when it has, False on the timeout."""
    end = time.monotonic() + float(timeout_s)
    while True:
        with _lock:
            if not _queued:
                return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.01)


def warm_up() -> None:
    """Nothing to compute before the first circle is seen (its radius is not known): this
    module's import (the renderer, with scipy) is the start-up cost, paid by importing it."""
