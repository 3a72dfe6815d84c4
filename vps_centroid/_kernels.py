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

__all__ = ["circle_areas", "cut_strip", "cut_windows", "measure_level", "median_nn_distance", "nearest",
           "outlines", "own_levels", "pose_rounds", "quantization_sandwich", "refine_lm", "warm_up"]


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
    g = np.arange(4.0)
    obj = np.stack([g % 2 * 0.1, g // 2 * 0.1, 0 * g], axis=1)
    rot, t = np.eye(3), np.array([0.0, 0.0, 1.0])
    ideal = obj[:, :2] * 500.0 + 100.0
    pose_rounds(500.0, 500.0, 100.0, 100.0, rot, t, obj, ideal, 0.01, True, True, 10, 1e-7, 1e-7)
    nearest(ideal, ideal)
    median_nn_distance(ideal)
    circle_areas(500.0, 500.0, 100.0, 100.0, rot, t, obj, obj)
    quantization_sandwich(np.zeros((2, 2, 16)), 4, ideal, np.zeros((6, 8)))
    return time.perf_counter() - t0


# ---------------------------------------------------------------------------------------
# The pose round (no lens distortion): pinhole projection, the tilt bias, the Jacobian and
# Levenberg-Marquardt, for vps_centroid.pose. Written by hand: OpenCV's solvePnPRefineLM
# is the library solver, but one call per round plus the numpy tilt bias, Jacobian and
# normal matrix around it cost ~1 ms of Python call overhead per frame for 36 points.
# Unlike the extraction kernels above these are float computations in another order than
# the numpy/OpenCV code they replace, so they agree with it to the solver's stopping rule,
# not to the bit (test/core/test_pose_kernel.py).

@_jit
def _project(fx, fy, cx, cy, rot, t, obj, out):
    """Ideal pinhole pixels of the target points ``obj`` (N, 3) at (rot, t) into ``out`` (N, 2)."""
    for k in range(obj.shape[0]):
        px, py, pz = obj[k, 0], obj[k, 1], obj[k, 2]
        x = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + t[0]
        y = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + t[1]
        z = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + t[2]
        out[k, 0] = fx * x / z + cx
        out[k, 1] = fy * y / z + cy


@_jit
def _tilt(fx, fy, rot, t, obj, radius, out):
    """:func:`vps_centroid.tilt.tilt_bias_px` into ``out`` (N, 2): with ``H = K [r1 r2 tc]``
    (tc = R c + t) the conic's centre is ``H (d * H[2, :])``, d = (1, 1, -1 / r^2) (the dual
    conic applied to the line at infinity), i.e. the projection of ``X0 = r1 r1z + r2 r2z -
    tc tcz / r^2``, less the projection of tc (cx, cy cancel)."""
    ir2 = 1.0 / (radius * radius)
    for k in range(obj.shape[0]):
        px, py, pz = obj[k, 0], obj[k, 1], obj[k, 2]
        x = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + t[0]
        y = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + t[1]
        z = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + t[2]
        a, b, s = rot[2, 0], rot[2, 1], -z * ir2
        x0 = rot[0, 0] * a + rot[0, 1] * b + x * s
        y0 = rot[1, 0] * a + rot[1, 1] * b + y * s
        z0 = rot[2, 0] * a + rot[2, 1] * b + z * s
        out[k, 0] = fx * (x0 / z0 - x / z)
        out[k, 1] = fy * (y0 / z0 - y / z)


@_jit
def _jacobian(fx, fy, rot, t, obj, jac):
    """:func:`vps_centroid.pose.pose_jacobian` into ``jac`` (N, 2, 6): d(ideal px)/d(dt, dtheta),
    ``R' = exp([dtheta]x) R``, ``t' = t + dt``; d(R X)/d(dtheta) = -[R X]x."""
    for k in range(obj.shape[0]):
        px, py, pz = obj[k, 0], obj[k, 1], obj[k, 2]
        rx = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz
        ry = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz
        rz = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz
        x, y, z = rx + t[0], ry + t[1], rz + t[2]
        a, c = fx / z, -fx * x / (z * z)          # row 0: (a, 0, c)
        b, e = fy / z, -fy * y / (z * z)          # row 1: (0, b, e)
        jac[k, 0, 0], jac[k, 0, 1], jac[k, 0, 2] = a, 0.0, c
        jac[k, 1, 0], jac[k, 1, 1], jac[k, 1, 2] = 0.0, b, e
        # dproj @ -[r]x, -[r]x = [[0, rz, -ry], [-rz, 0, rx], [ry, -rx, 0]]
        jac[k, 0, 3] = c * ry
        jac[k, 0, 4] = a * rz - c * rx
        jac[k, 0, 5] = -a * ry
        jac[k, 1, 3] = -b * rz + e * ry
        jac[k, 1, 4] = -e * rx
        jac[k, 1, 5] = b * rx


@_jit
def _normal(jac, res, nm, g):
    """``nm = A^T A`` (6, 6) and ``g = A^T res`` (6,) for A = jac (N, 2, 6) as (2N, 6)."""
    for i in range(6):
        g[i] = 0.0
        for j in range(6):
            nm[i, j] = 0.0
    for k in range(jac.shape[0]):
        for a in range(2):
            r = res[k, a]
            for i in range(6):
                ji = jac[k, a, i]
                g[i] += ji * r
                for j in range(i, 6):
                    nm[i, j] += ji * jac[k, a, j]
    for i in range(6):
        for j in range(i):
            nm[i, j] = nm[j, i]


@_jit
def _cholesky(nm, lam, low):
    """Cholesky factor of ``nm + lam diag(nm)`` into ``low``; False when not positive definite."""
    for i in range(6):
        for j in range(i + 1):
            s = nm[i, j] + (lam * nm[i, i] if i == j else 0.0)
            for m in range(j):
                s -= low[i, m] * low[j, m]
            if i == j:
                if not s > 0.0:
                    return False
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
        for j in range(i + 1, 6):
            low[i, j] = 0.0
    return True


@_jit
def _solve(low, b, x):
    """x = (L L^T)^-1 b."""
    for i in range(6):
        s = b[i]
        for m in range(i):
            s -= low[i, m] * x[m]
        x[i] = s / low[i, i]
    for i in range(5, -1, -1):
        s = x[i]
        for m in range(i + 1, 6):
            s -= low[m, i] * x[m]
        x[i] = s / low[i, i]


@_jit
def _rotate(rot, w, out):
    """``out = exp([w]x) rot`` (Rodrigues' formula)."""
    th = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if th < 1e-300:
        for i in range(3):
            for j in range(3):
                out[i, j] = rot[i, j]
        return
    kx, ky, kz = w[0] / th, w[1] / th, w[2] / th
    s, c = math.sin(th), math.cos(th)
    v = 1.0 - c
    e = np.empty((3, 3))
    e[0, 0], e[0, 1], e[0, 2] = c + kx * kx * v, kx * ky * v - kz * s, kx * kz * v + ky * s
    e[1, 0], e[1, 1], e[1, 2] = ky * kx * v + kz * s, c + ky * ky * v, ky * kz * v - kx * s
    e[2, 0], e[2, 1], e[2, 2] = kz * kx * v - ky * s, kz * ky * v + kx * s, c + kz * kz * v
    for i in range(3):
        for j in range(3):
            out[i, j] = e[i, 0] * rot[0, j] + e[i, 1] * rot[1, j] + e[i, 2] * rot[2, j]


@_jit
def _cost(fx, fy, cx, cy, rot, t, obj, target, proj, res):
    """Sum of squared residuals ``target - projection`` (res, proj (N, 2) filled)."""
    _project(fx, fy, cx, cy, rot, t, obj, proj)
    s = 0.0
    for k in range(obj.shape[0]):
        for a in range(2):
            r = target[k, a] - proj[k, a]
            res[k, a] = r
            s += r * r
    return s


@_jit
def refine_lm(fx, fy, cx, cy, rot, t, obj, target, max_steps):
    """Levenberg-Marquardt on the reprojection error of ``target`` (N, 2 ideal px) from (rot,
    t), in the Jacobian's parameters (dt, dtheta): the minimum ``solvePnPRefineLM`` finds, in
    place. Gauss-Newton steps (lambda = 0) while they lower the cost; a step that raises it is
    retried with damping lambda diag(A^T A). Stops when a step moves the pose by less than
    1e-13 (m and rad: the float64 floor of a pose ~1 m away) or after ``max_steps``.
    Returns the number of steps taken, -1 when no step could be taken (singular)."""
    n = obj.shape[0]
    proj = np.empty((n, 2))
    res = np.empty((n, 2))
    jac = np.empty((n, 2, 6))
    nm = np.empty((6, 6))
    g = np.empty(6)
    low = np.empty((6, 6))
    d = np.empty(6)
    r2 = np.empty((3, 3))
    t2 = np.empty(3)
    cost = _cost(fx, fy, cx, cy, rot, t, obj, target, proj, res)
    lam = 0.0
    steps = 0
    while steps < max_steps:
        _jacobian(fx, fy, rot, t, obj, jac)
        _normal(jac, res, nm, g)
        done = False
        while True:
            if not _cholesky(nm, lam, low):
                if lam == 0.0:
                    lam = 1e-9
                    continue
                return -1
            _solve(low, g, d)
            t2[0], t2[1], t2[2] = t[0] + d[0], t[1] + d[1], t[2] + d[2]
            _rotate(rot, d[3:], r2)
            small = (math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) < 1e-13
                     and math.sqrt(d[3] * d[3] + d[4] * d[4] + d[5] * d[5]) < 1e-13)
            c2 = _cost(fx, fy, cx, cy, r2, t2, obj, target, proj, res)
            if c2 <= cost:
                cost = c2                  # res now holds this pose's residuals
                for i in range(3):
                    t[i] = t2[i]
                    for j in range(3):
                        rot[i, j] = r2[i, j]
                lam = 0.0 if lam <= 1e-9 else 0.1 * lam
                done = small
                break
            if small:                      # a step at the float floor that does not lower the cost
                done = True
                break
            lam = 1e-9 if lam == 0.0 else 10.0 * lam
            if lam > 1e9:
                done = True
                break
        steps += 1
        if done:
            break
    return steps


@_jit
def _angle(a, b):
    s = 0.0
    for i in range(3):
        for j in range(3):
            s += a[i, j] * b[i, j]
    return math.acos(min(max((s - 1.0) / 2.0, -1.0), 1.0))


@_jit
def pose_rounds(fx, fy, cx, cy, rot, t, obj, ideal, radius, tilt, refine_first, max_iterations,
                tol_m, tol_rad):
    """:func:`vps_centroid.pose._rounds` without distortion, in one call: the rounds of
    refinement (``refine_lm``) on ``ideal - tilt bias`` and of the bias recomputed at the new
    pose, with ``_rounds``' stopping rule (a pose change under the tolerance, or a predicted
    next step under half of it). ``rot`` (3, 3), ``t`` (3,) the start, updated in place.

    Returns (status, rounds, converged, corrected (N, 2), b_t (N, 2), residuals (N, 2), rms,
    jac (N, 2, 6) and (A^T A)^-1 (6, 6) at the final pose). status: 0 ok, 1 non-finite,
    2 singular normal matrix, 3 diverged (non-finite pose), 4 behind the camera."""
    n = obj.shape[0]
    b_t = np.zeros((n, 2))
    corrected = ideal.copy()
    c2 = np.empty((n, 2))
    bt2 = np.empty((n, 2))
    jac = np.empty((n, 2, 6))
    nm = np.empty((6, 6))
    g = np.empty(6)
    low = np.empty((6, 6))
    step = np.empty(6)
    ninv = np.full((6, 6), np.nan)
    res = np.empty((n, 2))
    r_old = np.empty((3, 3))
    it = 1
    converged = not tilt
    if refine_first:
        refine_lm(fx, fy, cx, cy, rot, t, obj, ideal, 50)
        if not (np.all(np.isfinite(rot)) and np.all(np.isfinite(t))):
            return 3, it, False, corrected, b_t, res, np.nan, jac, ninv
    if not converged and it < max_iterations and t[2] > 0:
        _tilt(fx, fy, rot, t, obj, radius, b_t)
        for k in range(n):
            corrected[k, 0] = ideal[k, 0] - b_t[k, 0]
            corrected[k, 1] = ideal[k, 1] - b_t[k, 1]
    while not converged and it < max_iterations:
        if t[2] <= 0:
            break
        r_old[:] = rot
        t0, t1, t2 = t[0], t[1], t[2]
        refine_lm(fx, fy, cx, cy, rot, t, obj, corrected, 50)
        if not (np.all(np.isfinite(rot)) and np.all(np.isfinite(t)) and np.all(np.isfinite(corrected))):
            return 1, it, False, corrected, b_t, res, np.nan, jac, ninv
        dr = _angle(rot, r_old)
        dt = math.sqrt((t[0] - t0) ** 2 + (t[1] - t1) ** 2 + (t[2] - t2) ** 2)
        it += 1
        converged = dr < tol_rad and dt < tol_m
        if converged or it >= max_iterations or t[2] <= 0:
            break
        _tilt(fx, fy, rot, t, obj, radius, bt2)
        for k in range(n):
            c2[k, 0] = ideal[k, 0] - bt2[k, 0]
            c2[k, 1] = ideal[k, 1] - bt2[k, 1]
        if not np.all(np.isfinite(c2)):
            return 1, it, False, corrected, b_t, res, np.nan, jac, ninv
        # the next refinement's step to first order: (A^T A)^-1 A^T (c2 - corrected)
        _jacobian(fx, fy, rot, t, obj, jac)
        for k in range(n):
            res[k, 0] = c2[k, 0] - corrected[k, 0]
            res[k, 1] = c2[k, 1] - corrected[k, 1]
        _normal(jac, res, nm, g)
        if not _cholesky(nm, 0.0, low):
            return 2, it, False, corrected, b_t, res, np.nan, jac, ninv
        _solve(low, g, step)
        corrected[:] = c2
        b_t[:] = bt2
        converged = (math.sqrt(step[3] ** 2 + step[4] ** 2 + step[5] ** 2) < 0.5 * tol_rad
                     and math.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2) < 0.5 * tol_m)
    if not (np.all(np.isfinite(rot)) and np.all(np.isfinite(t))):
        return 3, it, False, corrected, b_t, res, np.nan, jac, ninv
    if t[2] <= 0:
        return 4, it, False, corrected, b_t, res, np.nan, jac, ninv
    proj = np.empty((n, 2))
    chi2 = _cost(fx, fy, cx, cy, rot, t, obj, corrected, proj, res)
    _jacobian(fx, fy, rot, t, obj, jac)
    _normal(jac, res, nm, g)
    if _cholesky(nm, 0.0, low):
        e = np.zeros(6)
        col = np.empty(6)
        for j in range(6):
            e[:] = 0.0
            e[j] = 1.0
            _solve(low, e, col)
            for i in range(6):
                ninv[i, j] = col[i]
        for i in range(6):                 # exactly symmetric, as np.linalg.inv of A^T A nearly is
            for j in range(i):
                v = 0.5 * (ninv[i, j] + ninv[j, i])
                ninv[i, j] = v
                ninv[j, i] = v
    return 0, it, converged, corrected, b_t, res, math.sqrt(chi2 / n), jac, ninv


# ---------------------------------------------------------------------------------------
# Per-frame checks of the tracked pose (identify.reidentify, consistency.check_pose): the
# numpy code built (K, N, 2) difference arrays and reduced them; these loops do the same
# IEEE operations per pair (dx * dx + dy * dy, first minimum kept as np.argmin does, numpy's
# median of the sorted values), so their results are numpy's to the bit.

@_jit
def nearest(a, b):
    """For each row of ``a`` (K, 2) the index of the nearest row of ``b`` (N, 2) (the first
    of equals, as ``np.argmin``) and the squared distance: (j (K,) int64, d2 (K,))."""
    k, n = a.shape[0], b.shape[0]
    j = np.empty(k, np.int64)
    d2 = np.empty(k)
    for i in range(k):
        best = np.inf
        arg = 0
        for m in range(n):
            dx = a[i, 0] - b[m, 0]
            dy = a[i, 1] - b[m, 1]
            d = dx * dx + dy * dy
            if d < best:
                best = d
                arg = m
        j[i] = arg
        d2[i] = best
    return j, d2


@_jit
def median_nn_distance(p):
    """``np.median`` of each point's distance to its nearest other point, ``p`` (N >= 2, 2)."""
    n = p.shape[0]
    nn = np.empty(n)
    for i in range(n):
        best = np.inf
        for m in range(n):
            if m == i:
                continue
            dx = p[i, 0] - p[m, 0]
            dy = p[i, 1] - p[m, 1]
            d = dx * dx + dy * dy
            if d < best:
                best = d
        nn[i] = math.sqrt(best)
    nn.sort()
    h = n // 2
    if n % 2:
        return nn[h]
    return (nn[h - 1] + nn[h]) / 2.0


@_jit
def circle_areas(fx, fy, cx, cy, rot, t, centres, ring):
    """:func:`vps_centroid.consistency.projected_circle_areas_px` without distortion: each
    circle's boundary (``centres`` (K, 3) + ``ring`` (n, 3)) projected through the pinhole, its
    polygon area (px^2); all NaN when a point is not in front of the camera."""
    k, n = centres.shape[0], ring.shape[0]
    out = np.empty(k)
    xs = np.empty(n)
    ys = np.empty(n)
    for c in range(k):
        for m in range(n):
            px = centres[c, 0] + ring[m, 0]
            py = centres[c, 1] + ring[m, 1]
            pz = centres[c, 2] + ring[m, 2]
            x = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + t[0]
            y = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + t[1]
            z = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + t[2]
            if not z > 0:
                out[:] = np.nan
                return out
            xs[m] = x / z * fx + cx
            ys[m] = y / z * fy + cy
        s = 0.0
        for m in range(n):
            m1 = m + 1 if m + 1 < n else 0
            s += xs[m] * ys[m1] - xs[m1] * ys[m]
        out[c] = 0.5 * abs(s)
    return out


@_jit
def quantization_sandwich(ac, n, xy, g):
    """``g Q g^T`` (6, 6) for the quantization covariance Q (2K, 2K) of
    :func:`vps_centroid.quantization.quantization_covariance` (table ``ac`` (2, 2, n * n),
    circles ``xy`` (K, 2)) and ``g`` (6, 2K), without building Q: ``Q[2k + a, 2l + b] =
    ac[a, b, iy n + ix]`` with ``ix = rint((x_l - x_k) n) mod n`` (likewise iy)."""
    k = xy.shape[0]
    m = g.shape[0]
    tmp = np.zeros((2 * k, m))           # Q g^T
    for p in range(k):
        for q in range(k):
            ix = np.int64(np.rint((xy[q, 0] - xy[p, 0]) * n)) % n
            iy = np.int64(np.rint((xy[q, 1] - xy[p, 1]) * n)) % n
            idx = iy * n + ix
            for a in range(2):
                for b in range(2):
                    v = ac[a, b, idx]
                    for j in range(m):
                        tmp[2 * p + a, j] += v * g[j, 2 * q + b]
    out = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for r in range(2 * k):
                s += g[i, r] * tmp[r, j]
            out[i, j] = s
    return out
