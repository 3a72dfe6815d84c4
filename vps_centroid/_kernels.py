"""Compiled kernels (numba) for the per-window work of extraction and tracking.

Written by hand because no library does these loops in one pass: each kernel replaces a few
dozen numpy calls on small windows (whose cost was Python call overhead, not arithmetic) with
one call. Every kernel does the **same arithmetic** as the numpy code it replaces, in an
order that cannot change the result: the sums are of whole numbers (pixel values, pixel
indices, their products, 0/1 masks), exact in float64 whatever the order (all far below
2**53), and the few float operations on them (a ring mean, a ratio) are the same IEEE
operations in the same order (numba compiles without fast-math, so LLVM neither reorders
nor fuses them). So a kernel's results equal the numpy path's to the last bit, which the
tests hold (``test/core/test_kernels.py``).

Compiled with ``cache=True`` (the machine code is kept beside this file, or in numba's
per-user cache or ``NUMBA_CACHE_DIR`` when the install is read-only; with no writable place
at all the kernels compile in memory each run) and ``nogil=True`` (a thread can run one while
another decodes). :func:`warm_up` compiles (or loads) every kernel for the image types
used; :class:`vps_centroid.track.FeatureTracker` calls it on construction, so the first
frame does not pay for it.
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np

__all__ = ["cut_strip", "cut_windows", "measure_level", "outlines", "own_levels", "warm_up"]


def _jit(fn):
    """``numba.njit(cache=True, nogil=True)``, without the cache when no directory for it is
    writable (numba then refuses ``cache=True`` at decoration with a RuntimeError)."""
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:
        return numba.njit(nogil=True)(fn)


@_jit
def cut_windows(gray, x0, y0, hh, ww, tv, bright, core):
    """The tracker's stacked, thresholded windows: (k (hh + 1), ww) uint8 0/255.

    Window ``n`` is ``gray[y0[n]:y0[n] + hh, x0[n]:x0[n] + ww]`` (inside the image), cut at the
    integer level ``tv`` (bright: ``v >= tv``; dark: ``v <= tv``), followed by one blank row.
    In each window the pixels of the other windows' cores (``core`` (k, 4) x0, y0, x1, y1
    exclusive, image coordinates) outside its own core are blanked: each neighbour's own
    window sees them.
    """
    k = x0.shape[0]
    step = hh + 1
    out = np.zeros((k * step, ww), np.uint8)
    for n in range(k):
        ya, xa = y0[n], x0[n]
        base = n * step
        for i in range(hh):
            row = gray[ya + i]
            dst = out[base + i]
            if bright:
                for j in range(ww):
                    dst[j] = np.uint8(255) * np.uint8(row[xa + j] >= tv)
            else:
                for j in range(ww):
                    dst[j] = np.uint8(255) * np.uint8(row[xa + j] <= tv)
        # own core in window coordinates
        ox0, oy0 = core[n, 0] - xa, core[n, 1] - ya
        ox1, oy1 = core[n, 2] - xa, core[n, 3] - ya
        for m in range(k):
            if m == n:
                continue
            a0 = max(core[m, 0] - xa, 0)
            a1 = min(core[m, 2] - xa, ww)
            b0 = max(core[m, 1] - ya, 0)
            b1 = min(core[m, 3] - ya, hh)
            if a1 <= a0 or b1 <= b0:
                continue
            for i in range(b0, b1):
                inside_y = oy0 <= i < oy1
                for j in range(a0, a1):
                    if not (inside_y and ox0 <= j < ox1):
                        out[base + i, j] = 0
    return out


@_jit
def outlines(pts, lens):
    """Per outline of ``cv2.findContours`` (points end to end, ``pts`` (P, 2) int32, ``lens``
    (M,) points per outline): bounding box (x, y, w, h) int64, polygon area and closed length,
    as ``cv2.boundingRect``, ``cv2.contourArea`` and ``cv2.arcLength(c, True)`` give them: the
    box and the area's cross products are whole numbers (exact), and each step of an
    unapproximated outline is 1 or sqrt(2), which OpenCV takes as a float32 square root and
    sums in float64 (sums of such values are exact in any order)."""
    m = lens.shape[0]
    rects = np.empty((m, 4), np.int64)
    areas = np.empty(m)
    lengths = np.empty(m)
    a = 0
    for n in range(m):
        b = a + lens[n]
        xl = xh = np.int64(pts[a, 0])
        yl = yh = np.int64(pts[a, 1])
        cross = np.int64(0)
        length = 0.0
        xp, yp = np.int64(pts[b - 1, 0]), np.int64(pts[b - 1, 1])
        for p in range(a, b):
            x, y = np.int64(pts[p, 0]), np.int64(pts[p, 1])
            xl, xh = min(xl, x), max(xh, x)
            yl, yh = min(yl, y), max(yh, y)
            cross += xp * y - yp * x
            d2 = (x - xp) * (x - xp) + (y - yp) * (y - yp)
            length += np.float64(np.sqrt(np.float32(d2)))
            xp, yp = x, y
        rects[n, 0], rects[n, 1], rects[n, 2], rects[n, 3] = xl, yl, xh - xl + 1, yh - yl + 1
        areas[n] = 0.5 * abs(np.float64(cross))
        lengths[n] = length
        a = b
    return rects, areas, lengths


@_jit
def measure_level(gray, rects, keep, m, weighted, t, bright, fg_level, fill):
    """``extract._measure``'s windows and estimator for blobs cut at one level, when no other
    blob's box reaches into a window: per kept blob its window corner, centroid, area, mean
    gray level over the blob and most extreme gray level.

    Parameters
    ----------
    gray : (H, W) uint8 or uint16, C-contiguous
    rects : (N, 4) int64, (x, y, w, h) px of every candidate blob
    keep : (k,) int64, the blobs to measure (indices into ``rects``)
    m : int, window margin (px; 0 for ``binary``)
    weighted : bool, the ``weighted`` estimator (background the window's ring mean), else
        ``binary``
    t : float, the threshold
    bright : bool, polarity
    fg_level : float, the image's circle level (the weighted area is the blob's sum over the contrast)
    fill : int, ``_measure``'s fill level (counts in the extreme level of a window smaller
        than the largest)

    Returns
    -------
    ok : bool
        False when some other blob's box reaches into a window (the caller then takes the
        numpy path, which masks it out).
    corner : (k, 2) int64, (x0, y0) of each window
    xy : (k, 2) float64, centroid in window coordinates (NaN where it failed)
    area, mean, peak : (k,) float64
    """
    h_img, w_img = gray.shape
    k = keep.shape[0]
    nr = rects.shape[0]
    corner = np.empty((k, 2), np.int64)
    xy = np.full((k, 2), np.nan)
    area = np.zeros(k)
    mean = np.zeros(k)
    peak = np.zeros(k)
    sign = 1.0 if bright else -1.0
    x0 = np.empty(k, np.int64)
    y0 = np.empty(k, np.int64)
    x1 = np.empty(k, np.int64)
    y1 = np.empty(k, np.int64)
    hh = 0
    ww = 0
    for n in range(k):
        rx, ry, rw, rh = rects[keep[n], 0], rects[keep[n], 1], rects[keep[n], 2], rects[keep[n], 3]
        mk = m
        if m > 2 and nr > 1:
            # the gap to the nearest other blob's box under twice the margin: margin 2 px
            gmin = np.inf
            for j in range(nr):
                if j == keep[n]:
                    continue
                gx = max(rects[j, 0] - (rx + rw), rx - (rects[j, 0] + rects[j, 2]))
                gy = max(rects[j, 1] - (ry + rh), ry - (rects[j, 1] + rects[j, 3]))
                gmin = min(gmin, np.float64(max(gx, gy)))
            if gmin < 2 * m:
                mk = 2
        x0[n] = max(rx - mk, 0)
        y0[n] = max(ry - mk, 0)
        x1[n] = min(rx + rw + mk, w_img)
        y1[n] = min(ry + rh + mk, h_img)
        if weighted and (y1[n] - y0[n] < 3 or x1[n] - x0[n] < 3):
            return False, corner, xy, area, mean, peak          # a ring that is not a ring: numpy's
        hh = max(hh, y1[n] - y0[n])
        ww = max(ww, x1[n] - x0[n])
        for j in range(nr):
            if j != keep[n] and (rects[j, 0] < x1[n] and rects[j, 0] + rects[j, 2] > x0[n]
                                 and rects[j, 1] < y1[n] and rects[j, 1] + rects[j, 3] > y0[n]):
                return False, corner, xy, area, mean, peak
    # integer pixels: v >= t <=> v >= ceil(t) (bright), v <= t <=> -v >= -floor(t) (dark): one
    # comparison of whole numbers, and every sum below a sum of whole numbers (exact in int64)
    flip = 1 if bright else -1
    tc = min(max(t, -1.0), 65536.0)
    tw = flip * (math.ceil(tc) if bright else math.floor(tc))
    for n in range(k):
        xa, ya, xb, yb = x0[n], y0[n], x1[n], y1[n]
        corner[n, 0], corner[n, 1] = xa, ya
        hgt, wid = yb - ya, xb - xa
        s = 0             # sum of the pixels (weighted) or of the blob's pixels (binary)
        sx = 0
        sy = 0
        n_in = 0
        s_in = 0
        pk = flip * np.int64(gray[ya, xa])
        for i in range(hgt):
            row = gray[ya + i]
            rs = 0
            rx = 0
            rn = 0
            rin = 0
            for j in range(xa, xb):
                v = np.int64(row[j])
                w = flip * v
                pk = max(pk, w)
                inb = np.int64(w >= tw)
                rn += inb
                rin += v * inb
                if weighted:
                    rs += v
                    rx += v * (j - xa)
                else:
                    rs += inb
                    rx += inb * (j - xa)
            s += rs
            sx += rx
            sy += rs * i
            n_in += rn
            s_in += rin
        ring = 0
        if weighted:
            for j in range(xa, xb):
                ring += np.int64(gray[ya, j]) + np.int64(gray[yb - 1, j])
            for i in range(ya + 1, yb - 1):
                ring += np.int64(gray[i, xa]) + np.int64(gray[i, xb - 1])
        pk = flip * pk
        p = np.float64(pk)
        if hgt < hh or wid < ww:
            p = max(p, np.float64(fill)) if bright else min(p, np.float64(fill))
        peak[n] = p
        mean[n] = np.float64(s_in) / max(np.float64(n_in), 1.0)
        if weighted:
            cnt = 2 * wid + 2 * (hgt - 2)
            bg = np.float64(ring) / np.float64(cnt)
            npx = np.float64(hgt * wid)
            sxs = np.float64(hgt * (wid * (wid - 1) // 2))      # sum over the window of x
            sys_ = np.float64(wid * (hgt * (hgt - 1) // 2))     # sum over the window of y
            m00 = sign * (np.float64(s) - bg * npx)
            m10 = sign * (np.float64(sx) - bg * sxs)
            m01 = sign * (np.float64(sy) - bg * sys_)
            area[n] = m00 / (sign * (fg_level - bg))
            if m00 > 0:
                xy[n, 0] = m10 / m00
                xy[n, 1] = m01 / m00
        else:
            area[n] = np.float64(s)
            if s > 0:
                xy[n, 0] = np.float64(sx) / np.float64(s)
                xy[n, 1] = np.float64(sy) / np.float64(s)
    return True, corner, xy, area, mean, peak


@_jit
def cut_strip(gray, ya, yb, tv, bright, boxes):
    """Rows ``ya:yb`` of ``gray`` cut at the integer level ``tv`` (bright: ``v >= tv``, dark:
    ``v <= tv``) as uint8 0/255, with each box of ``boxes`` ((n, 4) x, y, w, h, image
    coordinates) grown by a pixel blanked (the tracker's sweep: tracked blobs are not new)."""
    w_img = gray.shape[1]
    out = np.zeros((yb - ya, w_img), np.uint8)
    for i in range(ya, yb):
        row = gray[i]
        dst = out[i - ya]
        if bright:
            for j in range(w_img):
                dst[j] = np.uint8(255) * np.uint8(row[j] >= tv)
        else:
            for j in range(w_img):
                dst[j] = np.uint8(255) * np.uint8(row[j] <= tv)
    for n in range(boxes.shape[0]):
        bx, by, bw, bh = boxes[n, 0], boxes[n, 1], boxes[n, 2], boxes[n, 3]
        for i in range(max(by - 1, ya), min(by + bh + 1, yb)):
            for j in range(max(bx - 1, 0), min(bx + bw + 1, w_img)):
                out[i - ya, j] = 0
    return out


@_jit
def _box_counts(mask, r):
    """(H, W) int64: how many pixels of ``mask`` lie in the (2r + 1) square around each pixel
    (clipped to the mask), from the mask's 2-D running sum; and how many pixels that clipped
    square has. ``cv2.dilate`` by the square is ``count > 0``, ``cv2.erode`` (default borders:
    outside the mask neither grows nor erodes anything) is ``count == size``."""
    hs, ws = mask.shape
    run = np.zeros((hs + 1, ws + 1), np.int64)
    for i in range(hs):
        acc = 0
        for j in range(ws):
            acc += mask[i, j]
            run[i + 1, j + 1] = run[i, j + 1] + acc
    count = np.empty((hs, ws), np.int64)
    size = np.empty((hs, ws), np.int64)
    for i in range(hs):
        a0, a1 = max(i - r, 0), min(i + r + 1, hs)
        for j in range(ws):
            b0, b1 = max(j - r, 0), min(j + r + 1, ws)
            count[i, j] = run[a1, b1] - run[a0, b1] - run[a1, b0] + run[a0, b0]
            size[i, j] = (a1 - a0) * (b1 - b0)
    return count, size


@_jit
def _median(values, n):
    """``np.median(values[:n])`` of whole numbers in [0, 65535]: the middle one, or the mean of
    the middle two, found by counting (exact: the same number numpy's sort gives); NaN when
    ``n`` is 0."""
    if n == 0:
        return np.nan
    top = 0
    for p in range(n):
        top = max(top, np.int64(values[p]))
    hist = np.zeros(top + 1, np.int64)
    for p in range(n):
        hist[np.int64(values[p])] += 1
    lo_rank, hi_rank = (n - 1) // 2, n // 2          # 0-based ranks of the middle one(s)
    lo = hi = -1
    seen = 0
    for v in range(top + 1):
        seen += hist[v]
        if lo < 0 and seen > lo_rank:
            lo = v
        if seen > hi_rank:
            hi = v
            break
    return (np.float64(lo) + np.float64(hi)) / 2.0


@_jit
def own_levels(gray, box, pad, tv, bright):
    """The medians ``extract._recut`` compares with the image's levels, for the blob in ``box``
    (x, y, w, h; the pixels past the integer level ``tv`` in it): (plate, circle, True), or
    (nan, nan, False) when the plate ring has fewer than 8 pixels.

    The circle's pixels are the blob eroded by 3 x 3 (the blob itself when that leaves fewer
    than 3); the plate's are those of the box grown by ``pad`` farther than 2 px (5 x 5) from
    the blob and farther than 1 px (3 x 3) from any other pixel past the level: ``cv2.erode``
    and ``cv2.dilate`` with their default borders, as counts over squares (``_box_counts``)."""
    h, w = gray.shape
    x, y, bw, bh = box[0], box[1], box[2], box[3]
    x0, y0, x1, y1 = max(x - pad, 0), max(y - pad, 0), min(x + bw + pad, w), min(y + bh + pad, h)
    hs, ws = y1 - y0, x1 - x0
    own = np.zeros((hs, ws), np.int64)
    other = np.zeros((hs, ws), np.int64)
    for i in range(hs):
        for j in range(ws):
            v = gray[y0 + i, x0 + j]
            p = (v >= tv) if bright else (v <= tv)
            mine = p and (y <= y0 + i < y + bh) and (x <= x0 + j < x + bw)
            own[i, j] = mine
            other[i, j] = p and not mine
    c1, s1 = _box_counts(own, 1)
    c2, _ = _box_counts(own, 2)
    o1, _ = _box_counts(other, 1)
    plate = np.empty(hs * ws, gray.dtype)
    circle = np.empty(hs * ws, gray.dtype)
    blob = np.empty(hs * ws, gray.dtype)
    n_plate = n_circle = n_blob = 0
    for i in range(hs):
        for j in range(ws):
            v = gray[y0 + i, x0 + j]
            if c2[i, j] == 0 and o1[i, j] == 0:
                plate[n_plate] = v
                n_plate += 1
            if own[i, j]:
                blob[n_blob] = v
                n_blob += 1
                if c1[i, j] == s1[i, j]:
                    circle[n_circle] = v
                    n_circle += 1
    if n_plate < 8:
        return np.nan, np.nan, False
    if n_circle < 3:
        return _median(plate, n_plate), _median(blob, n_blob), True
    return _median(plate, n_plate), _median(circle, n_circle), True


def warm_up() -> float:
    """Compile (or load from the cache) every kernel for uint8 and uint16 images; returns the
    seconds it took (a few seconds the first time on a machine, about 0.1 s from the cache)."""
    t0 = time.perf_counter()
    for dtype in (np.uint8, np.uint16):
        g = np.zeros((16, 16), dtype)
        g[5:9, 5:9] = 200
        i64 = np.array([1], np.int64)
        cut_windows(g, i64, i64, 12, 12, 100, True, np.array([[4, 4, 10, 10]], np.int64))
        rects = np.array([[5, 5, 4, 4]], np.int64)
        measure_level(g, rects, np.array([0], np.int64), 3, True, 100.0, True, 200.0, 0)
        cut_strip(g, 2, 10, 100, True, rects)
        own_levels(g, rects[0], 6, 100, True)
    outlines(np.zeros((4, 2), np.int32), np.array([4], np.int64))
    return time.perf_counter() - t0
