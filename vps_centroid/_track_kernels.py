"""Compiled kernels (numba) for the tracker's tracked frames (:mod:`vps_centroid.track`).

Kept apart from :mod:`vps_centroid._kernels` because numba's cache is per source file: a
change here recompiles these few kernels only, not the extraction and pose kernels there.

Written by hand because no library does these in one pass over small windows:

* :func:`frame_levels` is ``extract._levels_from_histogram(*extract._histogram(gray))``: the
  subsampled histogram (``cv2.calcHist``'s counts, exact integers) and Otsu's split with
  numpy's own float32/float64 arithmetic, operation for operation (numba compiles without
  fast-math, so nothing is reordered or fused): the same levels to the last bit.
* :func:`window_blobs` is the tracker's ``cv2.findContours`` on the thresholded windows: in
  each window, the 8-connected blobs (flood fill), the one blob's outer outline traced by the
  border following of ``cv2.findContours`` (Suzuki & Abe 1985, as OpenCV implements it: the
  same start pixel, the same search order, the same stopping rule, so the same points in the
  same order), its box, polygon area and closed length as ``cv2.boundingRect``,
  ``cv2.contourArea`` and ``cv2.arcLength`` give them (``_kernels.outlines``' arithmetic),
  and ``extract._candidates``' area and shape rules. The blobs are found as runs of pixels
  in each row joined to the touching runs of the row above (union-find); a blob's holes are
  the cycles of that graph (joins - runs + blobs), and a blob with a hole is left to the
  OpenCV path, which measures the hole's area.

The tests hold both against the OpenCV/numpy code (``test/core/test_track_kernels.py``).
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["follow", "frame_levels", "place_windows", "window_blobs", "warm_up"]

#: window_blobs' status codes
OK, NO_BLOB, COUNT, WINDOW, EDGE, FILTER, FALLBACK = 0, 1, 2, 3, 4, 5, 6


def _jit(fn):
    """``numba.njit(cache=True, nogil=True)``, without the cache when no directory for it is
    writable (as ``_kernels._jit``)."""
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:
        return numba.njit(nogil=True)(fn)


@_jit
def frame_levels(gray, bright):
    """``extract._levels_from_histogram(*extract._histogram(gray), polarity)``: (ok, background,
    foreground, threshold); ok False where that gives None (a single gray level).

    The histogram of every ``step``-th pixel of every ``step``-th row (``_histogram``'s rule),
    256 bins for uint8, 4096 of 16 levels for uint16. Then numpy's arithmetic in numpy's
    types: ``p = hist / hist.sum()`` in float32 (the counts are whole numbers under 2**24,
    exact), ``w0 = cumsum(p)`` in float32, ``mu = cumsum(p * arange)`` in float64, the
    denominator ``w0 (1 - w0)`` in float32, the between-class variance in float64 stored as
    float32, and first-of-equal maxima as ``np.argmax``.
    """
    h, w = gray.shape
    size = h * w
    step = 4 if size > 160_000 else 2 if size > 40_000 else 1
    u16 = gray.itemsize == 2
    nb = 4096 if u16 else 256
    shift = 4 if u16 else 0
    hist = np.zeros(nb, np.int64)
    for i in range(0, h, step):
        row = gray[i]
        for j in range(0, w, step):
            hist[np.int64(row[j]) >> shift] += 1
    nz = 0
    total = 0
    for b in range(nb):
        if hist[b] != 0:
            nz += 1
        total += hist[b]
    if nz < 2:
        return False, np.nan, np.nan, np.nan
    tot32 = np.float32(total)
    p = np.empty(nb, np.float32)
    for b in range(nb):
        p[b] = np.float32(hist[b]) / tot32
    w0 = np.empty(nb - 1, np.float32)
    mu = np.empty(nb, np.float64)
    acc32 = np.float32(0.0)
    acc64 = 0.0
    for b in range(nb):
        acc32 = np.float32(acc32 + p[b])
        acc64 = acc64 + np.float64(p[b]) * np.float64(b)
        if b < nb - 1:
            w0[b] = acc32
        mu[b] = acc64
    mu_t = mu[nb - 1]
    split = 0
    best = np.float32(-1.0)
    one = np.float32(1.0)
    for b in range(nb - 1):
        d = np.float32(w0[b] * np.float32(one - w0[b]))
        v = np.float32(0.0)
        if d > 0:
            num = mu_t * np.float64(w0[b]) - mu[b]
            v = np.float32((num * num) / np.float64(d))
        if v > best:
            best = v
            split = b
    low = 0
    for b in range(split + 1):
        if hist[b] > hist[low]:
            low = b
    high = split + 1
    for b in range(split + 1, nb):
        if hist[b] > hist[high]:
            high = b
    if u16:
        low_v = (np.float64(low) + 0.5) * 16.0 - 0.5
        high_v = (np.float64(high) + 0.5) * 16.0 - 0.5
    else:
        low_v, high_v = np.float64(low), np.float64(high)
    if bright:
        return True, low_v, high_v, 0.5 * (low_v + high_v)
    return True, high_v, low_v, 0.5 * (low_v + high_v)


# the eight steps of OpenCV's border following: 0 right, then counter-clockwise (y down)
_DX = np.array([1, 1, 0, -1, -1, -1, 0, 1], np.int64)
_DY = np.array([0, -1, -1, -1, 0, 1, 1, 1], np.int64)


@_jit
def _trace(bw, i0, j0, pts, at, xo, yo):
    """The outer border of the blob whose first pixel (raster order) is (i0, j0) in the 0/1
    window ``bw`` (the blob clear of the window's edge), traced as OpenCV's
    ``icvFetchContour`` (CHAIN_APPROX_NONE) does, its points (x + xo, y + yo) written to
    ``pts`` from row ``at``; returns the number of points, or -1 when ``pts`` is full."""
    cap = pts.shape[0]
    # the first neighbour clockwise from the left (s from 4 down): i1
    s = 4
    while True:
        s = (s - 1) & 7
        if bw[i0 + _DY[s], j0 + _DX[s]] != 0 or s == 4:
            break
    if s == 4:                                   # a single pixel
        if at >= cap:
            return -1
        pts[at, 0], pts[at, 1] = j0 + xo, i0 + yo
        return 1
    i1, j1 = i0 + _DY[s], j0 + _DX[s]
    i3, j3 = i0, j0
    n = 0
    while True:
        i4 = j4 = 0
        while s < 15:                            # counter-clockwise from the one after s
            s += 1
            i4, j4 = i3 + _DY[s & 7], j3 + _DX[s & 7]
            if bw[i4, j4] != 0:
                break
        s &= 7
        if at + n >= cap:
            return -1
        pts[at + n, 0], pts[at + n, 1] = j3 + xo, i3 + yo
        n += 1
        if i4 == i0 and j4 == j0 and i3 == i1 and j3 == j1:
            break
        i3, j3 = i4, j4
        s = (s + 4) & 7
    return n


@_jit
def window_blobs(gray, x0, y0, hh, ww, tv, bright, core, min_area, max_area, min_circ, round_circ,
                 reject_border, pts):
    """The tracker's windows, their blobs and the one blob's outline in each.

    Window ``n`` is ``gray[y0[n]:y0[n] + hh, x0[n]:x0[n] + ww]`` cut at the integer level
    ``tv`` (bright ``v >= tv``, dark ``v <= tv``), with the other windows' cores (``core``
    (k, 4) x0, y0, x1, y1 exclusive, image px) outside its own blanked: the image
    ``_kernels.cut_windows`` stacks for ``cv2.findContours``.

    Returns
    -------
    status : int
        ``OK``; ``NO_BLOB`` (no blob in any window), ``COUNT`` (not ``k`` blobs in all),
        ``WINDOW`` (a window without exactly one), ``EDGE`` (a blob on its window's edge),
        ``FILTER`` (a blob failing the area/shape rules), checked in this order as the
        OpenCV path does; ``FALLBACK`` (a blob with a hole, or ``pts`` full: the caller
        takes the OpenCV path).
    count : int, blobs in all windows
    rects : (k, 4) int64, each blob's box x, y, w, h in image px
    areas, lengths : (k,) float64, its outline's polygon area and closed length
    roundish : (k,) bool, circularity >= ``round_circ``
    lens : (k,) int64, its outline's points, written end to end into ``pts`` (P, 2) int32
        in image px, in ``cv2.findContours``' order
    """
    k = x0.shape[0]
    h_img, w_img = gray.shape
    rects = np.zeros((k, 4), np.int64)
    areas = np.zeros(k)
    lengths = np.zeros(k)
    roundish = np.zeros(k, np.bool_)
    lens = np.zeros(k, np.int64)
    counts = np.zeros(k, np.int64)
    first = np.zeros((k, 2), np.int64)
    box = np.zeros((k, 4), np.int64)            # the window's one blob: x0, y0, x1, y1 (inclusive), window px
    # the windows cut, each row padded with zeros to whole 8-byte words (at least one zero
    # byte after the row: a run ends inside it), read as words to skip empty stretches
    wp = (ww // 8 + 1) * 8
    buf = np.zeros(k * hh * (wp // 8), np.uint64)
    bws = buf.view(np.uint8).reshape((k, hh, wp))
    words = buf.reshape((k, hh, wp // 8))
    cap = hh * (ww // 2 + 1)                    # runs of pixels in a window, at most
    rs = np.empty(cap, np.int64)
    re = np.empty(cap, np.int64)
    rrow = np.empty(cap, np.int64)
    parent = np.empty(cap, np.int64)
    # the level in the image's own type (a comparison of like integers): bright v >= tv with tv
    # <= 0 holds for every pixel as v >= 0 does; dark v <= tv with tv >= the top as v <= top
    top = np.int64(np.iinfo(gray.dtype).max)
    if (bright and tv > top) or (not bright and tv < 0):
        return FALLBACK, 0, rects, areas, lengths, roundish, lens
    tq = gray[0, 0]
    tq = type(tq)(min(max(tv, 0), top))
    holes = np.zeros(k, np.int64)
    total = 0
    edge = False
    for n in range(k):
        bw = bws[n]
        ya, xa = y0[n], x0[n]
        for i in range(hh):
            row = gray[ya + i, xa:xa + ww]
            dst = bw[i]
            if bright:
                for j in range(ww):
                    dst[j] = row[j] >= tq
            else:
                for j in range(ww):
                    dst[j] = row[j] <= tq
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
                if oy0 <= i < oy1:                       # outside the own core only
                    if a0 < min(a1, ox0):
                        bw[i, a0:min(a1, ox0)] = 0
                    if max(a0, ox1) < a1:
                        bw[i, max(a0, ox1):a1] = 0
                else:
                    bw[i, a0:a1] = 0
        # the 8-connected blobs: runs of pixels in each row, joined to the runs of the row above
        # that touch them (overlap, or meet at a corner), by union-find
        nr = 0
        joins = 0
        pa = pb = 0
        for i in range(hh):
            ca = nr
            p = pa
            j = 0
            while j < ww:
                if (j & 7) == 0 and words[n, i, j >> 3] == 0:
                    j += 8
                    continue
                if bw[i, j] == 0:
                    j += 1
                    continue
                st = j
                while bw[i, j] != 0:
                    j += 1
                en = j - 1
                rs[nr], re[nr], rrow[nr], parent[nr] = st, en, i, nr
                while p < pb and re[p] < st - 1:
                    p += 1
                q = p
                while q < pb and rs[q] <= en + 1:
                    ra = q
                    while parent[ra] != ra:
                        ra = parent[ra]
                    rb = nr
                    while parent[rb] != rb:
                        rb = parent[rb]
                    if ra != rb:
                        parent[max(ra, rb)] = min(ra, rb)
                    q += 1
                    joins += 1
                nr += 1
            pa, pb = ca, nr
        c = 0
        for r in range(nr):
            ra = r
            while parent[ra] != ra:
                ra = parent[ra]
            parent[r] = ra
            if ra == r:
                c += 1
        counts[n] = c
        total += c
        holes[n] = joins - nr + c
        if c == 1:
            bx0, bx1 = rs[0], re[0]
            for r in range(1, nr):
                bx0, bx1 = min(bx0, rs[r]), max(bx1, re[r])
            by0, by1 = rrow[0], rrow[nr - 1]
            first[n, 0], first[n, 1] = by0, rs[0]
            box[n, 0], box[n, 1], box[n, 2], box[n, 3] = bx0, by0, bx1, by1
            if bx0 == 0 or by0 == 0 or bx1 >= ww - 1 or by1 >= hh - 1:
                edge = True
    if total == 0:
        return NO_BLOB, total, rects, areas, lengths, roundish, lens
    if total != k:
        return COUNT, total, rects, areas, lengths, roundish, lens
    for n in range(k):
        if counts[n] != 1:
            return WINDOW, total, rects, areas, lengths, roundish, lens
    if edge:
        return EDGE, total, rects, areas, lengths, roundish, lens
    for n in range(k):
        if holes[n] != 0:
            return FALLBACK, total, rects, areas, lengths, roundish, lens
    at = 0
    fail = False
    for n in range(k):
        bw = bws[n]
        got = _trace(bw, first[n, 0], first[n, 1], pts, at, x0[n], y0[n])
        if got < 0:
            return FALLBACK, total, rects, areas, lengths, roundish, lens
        # box, polygon area and closed length of the points (_kernels.outlines' arithmetic)
        xl = xh = np.int64(pts[at, 0])
        yl = yh = np.int64(pts[at, 1])
        cross = np.int64(0)
        length = 0.0
        xp, yp = np.int64(pts[at + got - 1, 0]), np.int64(pts[at + got - 1, 1])
        for p in range(at, at + got):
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
        lens[n] = got
        at += got
        # extract._candidates' rules (track._candidates_of's arithmetic)
        bx = rects[n, 2] * rects[n, 3]
        if not (bx >= min_area and bx * 0.5 <= max_area):
            fail = True
        if reject_border and (xl == 0 or yl == 0 or xl + rects[n, 2] >= w_img or yl + rects[n, 3] >= h_img):
            fail = True
        a_pix = areas[n] + 0.5 * length + 1.0
        circ = 4.0 * math.pi * a_pix / ((length + math.pi) * (length + math.pi))
        if a_pix < min_area or a_pix > max_area or circ < min_circ:
            fail = True
        roundish[n] = circ >= round_circ
    if fail:
        return FILTER, total, rects, areas, lengths, roundish, lens
    return OK, total, rects, areas, lengths, roundish, lens


@_jit
def _rint(x):
    """``np.rint``: the nearest whole number, halves to the even one (exact: x - floor(x) is)."""
    r = np.floor(x)
    d = x - r
    if d > 0.5 or (d == 0.5 and r % 2.0 != 0.0):
        r += 1.0
    return r


@_jit
def place_windows(pred, hh, ww, half_x, half_y, w_img, h_img):
    """The tracker's windows about the predicted centres ``pred`` (k, 2): corners x0, y0
    (``np.rint(pred - (size - 1) / 2)``), cores (k, 4) x0, y0, x1, y1 exclusive
    (``floor(pred - half)``, ``ceil(pred + half) + 1``; ``half`` the largest box's half size
    grown by motion_px), and whether every window keeps a pixel clear of the image's border."""
    k = pred.shape[0]
    x0 = np.empty(k, np.int64)
    y0 = np.empty(k, np.int64)
    core = np.empty((k, 4), np.int64)
    inside = True
    for n in range(k):
        px, py = pred[n, 0], pred[n, 1]
        x0[n] = np.int64(_rint(px - 0.5 * (ww - 1)))
        y0[n] = np.int64(_rint(py - 0.5 * (hh - 1)))
        if x0[n] < 1 or y0[n] < 1 or x0[n] + ww > w_img - 1 or y0[n] + hh > h_img - 1:
            inside = False
        core[n, 0] = np.int64(np.floor(px - half_x))
        core[n, 1] = np.int64(np.floor(py - half_y))
        core[n, 2] = np.int64(np.ceil(px + half_x) + 1.0)
        core[n, 3] = np.int64(np.ceil(py + half_y) + 1.0)
    return x0, y0, core, inside


@_jit
def follow(bbox, x0, y0, hh, ww, centre):
    """This frame's circle centres (their boxes' middles, from ``bbox`` (k, 4) x, y, w, h) and
    velocities against the centres ``centre`` of the windows (corners x0, y0) they were found
    in: each circle's window is the one whose middle is nearest in the L1 distance (the first
    of equal ones, as ``np.argmin``)."""
    k = bbox.shape[0]
    new_c = np.empty((k, 2))
    vel = np.empty((k, 2))
    for i in range(k):
        cx = bbox[i, 0] + 0.5 * (bbox[i, 2] - 1)
        cy = bbox[i, 1] + 0.5 * (bbox[i, 3] - 1)
        best = np.inf
        j = 0
        for n in range(x0.shape[0]):
            d = abs(cx - (x0[n] + 0.5 * (ww - 1))) + abs(cy - (y0[n] + 0.5 * (hh - 1)))
            if d < best:
                best = d
                j = n
        new_c[i, 0], new_c[i, 1] = cx, cy
        vel[i, 0], vel[i, 1] = cx - centre[j, 0], cy - centre[j, 1]
    return new_c, vel


def warm_up() -> None:
    """Compile (or load from the cache) the kernels for uint8 and uint16 images."""
    for dtype in (np.uint8, np.uint16):
        g = np.zeros((24, 24), dtype)
        g[8:13, 8:13] = 200
        frame_levels(g, True)
        i64 = np.array([4], np.int64)
        window_blobs(g, i64, i64, 14, 14, 100, True, np.array([[6, 6, 15, 15]], np.int64), 4.0, 1e6, 0.5,
                     0.87, True, np.empty((256, 2), np.int32))
    c = np.array([[10.0, 10.0]])
    place_windows(c, 14, 14, 3.0, 3.0, 24, 24)
    follow(np.array([[8, 8, 5, 5]], np.int64), np.array([3], np.int64), np.array([3], np.int64), 14, 14, c)
