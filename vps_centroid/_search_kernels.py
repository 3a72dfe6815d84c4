"""Compiled kernels (numba) for the full search's per-window work (``extract`` on a photo).

Written by hand because no library does these loops in one pass. :func:`last_writer`,
:func:`recut_mosaic`, :func:`recut_levels` and :func:`recut_paint` are
``_recut``'s mosaic of windows, per-window medians and painting, around its morphology (OpenCV) (exact: whole
numbers and comparisons only; gathering the pixels of each mask, ``np.maximum.at`` and a
(window, level) histogram were most of its time).
:func:`measure_plane`
replaces ``_measure_stack``'s numpy arithmetic for the ``weighted`` estimator with the
``plane`` background (printed dark circles under room light: the real photos), some forty
numpy calls on the stack of windows whose cost was call overhead and temporaries, not
arithmetic. Kept apart from :mod:`vps_centroid._kernels` so that editing one does not
recompile the other (numba's cache is per source file).

Same arithmetic as the numpy path: every sum of whole numbers (pixel values, indices, 0/1
masks, their products: the ring's plane system, the blob's moments, ring and blob sums) is
exact in float64 in any order, and the float operations on them are the same IEEE
operations in the same order (numba compiles without fast-math). So the moment ellipse and
the plane's system are the numpy path's to the bit; the 3 x 3 solve (Gaussian elimination
with partial pivoting, as LAPACK's ``gesv``) and the weighted sums of float values are
summed in another order, so the centroids agree to a few units of float64's last place
(``test/core/test_search_kernels.py``: < 1e-9 px on every blob of the real photos).

:func:`contour_stats` is ``cv2.boundingRect``, ``cv2.contourArea`` and ``cv2.arcLength``
(closed) of every outline at once, in OpenCV's own arithmetic (float32 point differences and
square roots summed in float64; the area's products of whole numbers, exact): the same
numbers, without a few hundred calls per image (``_candidates``).

:func:`gray_from_colour` is :func:`vps_centroid.image.to_gray`'s luma of an 8-bit colour
image (the real photos are BGR files) in one pass: the same float32 operations in the same
order, so the same gray image for every one of the 2^24 colours (tested), without to_gray's
three image-sized float32 planes (3.7 MB of fresh pages at 640 x 480: 2 ms per photo here).

Compiled with ``cache=True, nogil=True`` (no cache when nothing is writable).
"""
from __future__ import annotations

import math
import threading

import numba
import numpy as np

__all__ = ["StampedLast", "contour_stats", "gray_from_colour", "last_writer", "measure_plane", "recut_levels",
           "recut_mosaic", "recut_paint", "stack_windows",
           "stamped_maps", "tile_levels_batch", "box_gaps", "box_hits"]


def _jit(fn):
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:
        return numba.njit(nogil=True)(fn)


@_jit
def _solve3(a, b):
    """x of a x = b for a 3 x 3 system (Gaussian elimination, partial pivoting; a, b copied)."""
    m = a.copy()
    v = b.copy()
    for c in range(3):
        p = c
        for r in range(c + 1, 3):
            if abs(m[r, c]) > abs(m[p, c]):
                p = r
        if p != c:
            for j in range(3):
                m[c, j], m[p, j] = m[p, j], m[c, j]
            v[c], v[p] = v[p], v[c]
        for r in range(c + 1, 3):
            f = m[r, c] / m[c, c]
            for j in range(c, 3):
                m[r, j] -= f * m[c, j]
            v[r] -= f * v[c]
    x = np.empty(3)
    for c in range(2, -1, -1):
        s = v[c]
        for j in range(c + 1, 3):
            s -= m[c, j] * x[j]
        x[c] = s / m[c, c]
    return x


@_jit
def measure_plane(stack, valid, hgt, wid, x0, y0, t_k, bg_k, fg_k, bright, grow, fill):
    """``_measure_stack``'s ``weighted`` estimator with the ``plane`` background, per window.

    ``stack`` (k, hh, ww) uint8/uint16 windows, ``valid`` (k, hh, ww) bool (the window's own
    (hgt, wid) minus other blobs), window corners ``x0, y0``, each blob's threshold ``t_k``
    and levels ``bg_k, fg_k`` (used where the ring is empty), ``grow`` = the margin (px) by
    which the blob's moment ellipse is grown, ``fill`` the level outside ``valid``.

    Returns xy (k, 2) image px (NaN where the weight is not positive), area (k,), mean gray
    level over the blob (k,), most extreme gray level (k,).
    """
    k, hh, ww = stack.shape
    xy = np.full((k, 2), np.nan)
    area = np.empty(k)
    mean_int = np.empty(k)
    peak = np.empty(k)
    sign = 1.0 if bright else -1.0
    a = np.empty((3, 3))
    b = np.empty(3)
    for n in range(k):
        hn, wn, t = hgt[n], wid[n], t_k[n]
        # ring (outer rows/columns of the window's own box, valid pixels): mean and plane system
        cnt = 0.0
        rsum = 0.0
        s_x = s_y = s_xx = s_yy = s_xy = 0.0
        b0 = b1 = b2 = 0.0
        # blob moments (past the threshold, valid) and its sums
        m00 = m10 = m01 = m20 = m02 = m11 = 0.0
        bsum = 0.0
        ext = -1.0
        any_invalid = False
        for i in range(hh):
            for j in range(ww):
                ok = valid[n, i, j]
                v = stack[n, i, j]
                if not ok:
                    any_invalid = True
                    continue
                fv = float(v)
                if ext < 0.0 or (fv > ext if bright else fv < ext):
                    ext = fv
                if i == 0 or j == 0 or i == hn - 1 or j == wn - 1:
                    if i < hn and j < wn:
                        fi, fj = float(i), float(j)
                        cnt += 1.0
                        rsum += fv
                        s_x += fj
                        s_y += fi
                        s_xx += fj * fj
                        s_yy += fi * fi
                        s_xy += fj * fi
                        b0 += fv
                        b1 += fv * fj
                        b2 += fv * fi
                if fv >= t if bright else fv <= t:
                    fi, fj = float(i), float(j)
                    m00 += 1.0
                    m10 += fj
                    m01 += fi
                    m20 += fj * fj
                    m02 += fi * fi
                    m11 += fj * fi
                    bsum += fv
        if any_invalid:
            fl = float(fill)
            if ext < 0.0 or (fl > ext if bright else fl < ext):
                ext = fl
        peak[n] = ext
        mean_int[n] = bsum / max(m00, 1.0)
        bg = rsum / max(cnt, 1.0) if cnt > 0 else bg_k[n]
        # the ring's plane c0 + c1 x + c2 y (least squares; the numpy path adds 1e-9 I)
        a[0, 0], a[0, 1], a[0, 2] = cnt, s_x, s_y
        a[1, 0], a[1, 1], a[1, 2] = s_x, s_xx, s_xy
        a[2, 0], a[2, 1], a[2, 2] = s_y, s_xy, s_yy
        for d in range(3):
            a[d, d] += 1e-9
        b[0], b[1], b[2] = b0, b1, b2
        c = _solve3(a, b)
        # the blob's moment ellipse grown by ``grow`` (as _moment_ellipse_mask)
        mm = max(m00, 1.0)
        cx, cy = m10 / mm, m01 / mm
        sxx = m20 / mm - cx * cx + 1 / 12
        syy = m02 / mm - cy * cy + 1 / 12
        sxy = m11 / mm - cx * cy
        tr, det = sxx + syy, max(sxx * syy - sxy * sxy, 1e-12)
        disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
        l1, l2 = tr / 2 + disc, max(tr / 2 - disc, 1e-6)
        theta = 0.5 * math.atan2(2 * sxy, sxx - syy)
        ea = 2 * math.sqrt(l1) + grow
        eb = 2 * math.sqrt(l2) + grow
        co, si = math.cos(theta), math.sin(theta)
        # background-subtracted (dark: flat-fielded) weights over the ellipse
        w00 = w10 = w01 = 0.0
        for i in range(hh):
            dy = float(i) - cy
            for j in range(ww):
                if not valid[n, i, j]:
                    continue
                dx = float(j) - cx
                u = dx * co + dy * si
                vv = -dx * si + dy * co
                if (u / ea) ** 2 + (vv / eb) ** 2 > 1.0:
                    continue
                pl = c[0] + c[1] * float(j) + c[2] * float(i)
                e = float(stack[n, i, j]) - pl
                if not bright:
                    e = e / max(pl, 1.0) * bg
                w00 += e
                w10 += e * float(j)
                w01 += e * float(i)
        q00 = sign * w00
        if q00 > 0:
            xy[n, 0] = sign * w10 / q00 + x0[n]
            xy[n, 1] = sign * w01 / q00 + y0[n]
        area[n] = q00 / (sign * (fg_k[n] - bg))
    return xy, area, mean_int, peak


@_jit
def last_writer(flat, last, gen):
    """For each pixel written, ``gen << 32 | (1 + the index into flat)`` of its last write,
    into the stamped map ``last`` (see :func:`stamped_maps`; ``np.maximum.at`` of the write
    indices)."""
    top = gen << 32
    for i in range(flat.shape[0]):
        last[flat[i]] = top | (i + 1)


class StampedLast:
    """A map written by :func:`last_writer` or :func:`recut_paint` in generation ``gen``, read
    like the plain array of 1 + last-write indices (0: not written in this generation)."""

    def __init__(self, arr: np.ndarray, gen: int):
        self.arr, self.gen = arr, gen

    def __getitem__(self, idx):
        v = self.arr[idx]
        return np.where((v >> 32) == self.gen, v & 0xFFFFFFFF, 0)


_THREAD = threading.local()


def stamped_maps(size: int):
    """This thread's two (size,) int64 last-write maps and a new generation to write them in.

    Kept from call to call (8 bytes a pixel each: 4.9 MB together at 640 x 480), because a
    fresh image-sized array costs a page fault per page touched, which measured 0.9-1.2 ms
    per photo here, 10x the painting itself; a value is read only if its generation is the
    current one, so nothing is ever cleared. Valid until this thread's next call."""
    maps = getattr(_THREAD, "maps", None)
    if maps is None or maps[0].shape[0] != size or maps[2] >= 2 ** 31 - 1:
        maps = [np.zeros(size, np.int64), np.zeros(size, np.int64), 0]
        _THREAD.maps = maps
    maps[2] += 1
    return maps[0], maps[1], maps[2]


@_jit
def recut_mosaic(gray, binary, y0, x0, hh, ww, oy, gap, mh, mw):
    """``_recut``'s mosaic: window ``n`` (``gray[y0[n]:y0[n] + hh[n], x0[n]:x0[n] + ww[n]]``)
    laid at mosaic row ``oy[n]``, column ``gap``: the gray levels and the cut (zeros
    elsewhere), and ``outside`` (uint8 1 outside every window, 0 inside)."""
    m_gray = np.zeros((mh, mw), gray.dtype)
    m_bin = np.zeros((mh, mw), np.uint8)
    outside = np.ones((mh, mw), np.uint8)
    for n in range(oy.shape[0]):
        for i in range(hh[n]):
            r, ys = oy[n] + i, y0[n] + i
            for j in range(ww[n]):
                m_gray[r, gap + j] = gray[ys, x0[n] + j]
                m_bin[r, gap + j] = binary[ys, x0[n] + j]
                outside[r, gap + j] = 0
    return m_gray, m_bin, outside


@_jit
def _median_of(buf, m, levels, hist):
    """The median of ``buf[:m]`` (mean of ranks (m - 1) // 2 and m // 2); ``levels`` > 0: the
    values are below it (8-bit: counted in ``hist``), else sorted."""
    lo_r, hi_r = (m - 1) // 2, m // 2
    if levels > 0:
        hist[:] = 0
        for i in range(m):
            hist[buf[i]] += 1
        lo = hi = -1
        cum = 0
        for v in range(levels):
            cum += hist[v]
            if lo < 0 and cum > lo_r:
                lo = v
            if cum > hi_r:
                hi = v
                break
        return (float(lo) + float(hi)) / 2.0
    s = np.sort(buf[:m])
    return (float(s[lo_r]) + float(s[hi_r])) / 2.0


@_jit
def recut_levels(m_gray, own, eroded, others, grown5, outside, oy, hh, levels):
    """``_recut``'s medians on its mosaic, per window (rows ``oy[n]:oy[n] + hh[n]``): of its
    ring (``grown5`` = its own fill dilated 5 x 5 is 0, no other blob near: ``others`` = the
    other blobs dilated 3 x 3 is 0, inside the window) = background, and of its inner pixels
    (own and ``eroded``), or all its own when fewer than 3 are inner = circle level; and the
    ring's pixel count. ``levels`` 256 for 8-bit mosaics, else 0."""
    k = oy.shape[0]
    mw = m_gray.shape[1]
    bg = np.full(k, np.nan)
    fg = np.full(k, np.nan)
    ring_n = np.zeros(k, np.int64)
    buf_r = np.empty(int(hh.max()) * mw if k else 0, m_gray.dtype)
    buf_f = np.empty_like(buf_r)
    hist = np.zeros(max(levels, 1), np.int64)
    for n in range(k):
        nr = 0
        ni = 0
        for r in range(oy[n], oy[n] + hh[n]):
            for c in range(mw):
                if grown5[r, c] == 0 and others[r, c] == 0 and outside[r, c] == 0:
                    buf_r[nr] = m_gray[r, c]
                    nr += 1
                if own[r, c] and eroded[r, c]:
                    buf_f[ni] = m_gray[r, c]
                    ni += 1
        if ni < 3:
            ni = 0
            for r in range(oy[n], oy[n] + hh[n]):
                for c in range(mw):
                    if own[r, c]:
                        buf_f[ni] = m_gray[r, c]
                        ni += 1
        ring_n[n] = nr
        if nr:
            bg[n] = _median_of(buf_r, nr, levels, hist)
        if ni:
            fg[n] = _median_of(buf_f, ni, levels, hist)
    return bg, fg, ring_n


@_jit
def recut_paint(m_gray, grown7, others, outside, use, t, oy, hh, x0, y0, gap, w, bright, out, last, gen):
    """``_recut``'s painting: the region pixels of each window in ``use`` (``grown7`` = its
    own fill dilated 7 x 7 is set, no other blob near, inside the window; in window order,
    row-major), cut at the window's level ``t[n]`` and written into ``out`` (the flat image,
    uint8 0/255) where that write is the pixel's last, which it records in ``last`` as
    :func:`last_writer` does. Returns the flat image index of each write and its window."""
    k = oy.shape[0]
    mw = m_gray.shape[1]
    total = 0
    for n in range(k):
        if use[n]:
            total += hh[n] * mw
    flat = np.empty(total, np.int64)
    n_of = np.empty(total, np.int64)
    cut = np.empty(total, np.bool_)
    m = 0
    for n in range(k):
        if not use[n]:
            continue
        tn = t[n]
        for r in range(oy[n], oy[n] + hh[n]):
            base = (y0[n] + r - oy[n]) * w + x0[n] - gap
            for c in range(mw):
                if grown7[r, c] and others[r, c] == 0 and outside[r, c] == 0:
                    g = float(m_gray[r, c])
                    flat[m] = base + c
                    n_of[m] = n
                    cut[m] = g >= tn if bright else g <= tn
                    m += 1
    top = gen << 32
    for i in range(m):
        last[flat[i]] = top | (i + 1)
    for i in range(m):
        if last[flat[i]] == top | (i + 1):
            out[flat[i]] = 255 if cut[i] else 0
    return flat[:m], n_of[:m]


@_jit
def contour_stats(points, starts, lengths):
    """(K, 4) int64 bounding boxes (x, y, w, h), (K,) areas and (K,) closed perimeters of the
    outlines ``points[starts[n]:starts[n] + lengths[n]]`` ((N, 2) int32, concatenated): as
    ``cv2.boundingRect``, ``cv2.contourArea`` and ``cv2.arcLength(c, True)``."""
    k = starts.shape[0]
    rects = np.zeros((k, 4), np.int64)
    area = np.zeros(k)
    perim = np.zeros(k)
    for n in range(k):
        a, m = starts[n], lengths[n]
        if m == 0:
            continue
        x0 = x1 = points[a, 0]
        y0 = y1 = points[a, 1]
        px, py = np.float32(points[a + m - 1, 0]), np.float32(points[a + m - 1, 1])
        a00 = 0.0
        per = 0.0
        for i in range(a, a + m):
            xi, yi = points[i, 0], points[i, 1]
            x0, x1, y0, y1 = min(x0, xi), max(x1, xi), min(y0, yi), max(y1, yi)
            fx, fy = np.float32(xi), np.float32(yi)
            a00 += float(px) * float(fy) - float(py) * float(fx)
            dx, dy = fx - px, fy - py
            per += float(np.sqrt(dx * dx + dy * dy))
            px, py = fx, fy
        rects[n, 0], rects[n, 1], rects[n, 2], rects[n, 3] = x0, y0, x1 - x0 + 1, y1 - y0 + 1
        area[n] = abs(a00 * 0.5)
        perim[n] = per if m > 1 else 0.0
    return rects, area, perim


@_jit
def gray_from_colour(image, w0, w1, w2):
    """(H, W) uint8 luma of an (H, W, 3) uint8 image: rint(c0 w0 + c1 w1 + c2 w2) in float32
    (``w0, w1, w2`` float32 >= 0, summing to about 1), rounding half to even, at most 255: as
    ``vps_centroid.image._gray_from_colour``."""
    h, w, _ = image.shape
    out = np.empty((h, w), np.uint8)
    big = np.float32(8388608.0)      # 2^23: (g + 2^23) - 2^23 is g rounded half to even, for 0 <= g < 2^23
    for i in range(h):
        for j in range(w):
            g = np.float32(image[i, j, 0]) * w0
            g += np.float32(image[i, j, 1]) * w1
            g += np.float32(image[i, j, 2]) * w2
            out[i, j] = np.uint8(min((g + big) - big, np.float32(255.0)))
    return out


@_jit
def stack_windows(image, y0, x0, hgt, wid, step, cw):
    """(k step, cw) copy of the windows ``image[y0[n]:y0[n] + hgt[n], x0[n]:x0[n] + wid[n]]``,
    window ``n`` from row ``n step``, column 0; zeros elsewhere (``_other_blobs``' mosaic)."""
    k = y0.shape[0]
    out = np.zeros((k * step, cw), image.dtype)
    for n in range(k):
        for i in range(hgt[n]):
            for j in range(wid[n]):
                out[n * step + i, j] = image[y0[n] + i, x0[n] + j]
    return out


@_jit
def tile_levels_batch(hists, width, bright):
    """``extract._levels_batch``: per row of ``hists`` (T, B) float64, the modes either side of
    Otsu's split, as (background, foreground, threshold), NaN where a row has fewer than two
    levels. The same float64 operations in the same order as the numpy code (sequential
    cumulative sums, the first maximum), so the same numbers."""
    t, nb = hists.shape
    bg = np.empty(t)
    fg = np.empty(t)
    thr = np.empty(t)
    p = np.empty(nb)
    w0 = np.empty(nb)
    mu = np.empty(nb)
    for r in range(t):
        total = 0.0
        nz = 0
        for b in range(nb):
            total += hists[r, b]
            nz += hists[r, b] != 0
        if nz < 2:
            bg[r] = fg[r] = thr[r] = np.nan
            continue
        tot = max(total, 1e-300)
        cw = 0.0
        cm = 0.0
        for b in range(nb):
            p[b] = hists[r, b] / tot
            cw += p[b]
            cm += p[b] * float(b)
            w0[b] = cw
            mu[b] = cm
        split = 0
        best = -1.0
        for b in range(nb - 1):
            denom = w0[b] * (1.0 - w0[b])
            v = 0.0
            if denom > 0:
                d = mu[nb - 1] * w0[b] - mu[b]
                v = d * d / denom
            if v > best:
                best, split = v, b
        low, lv = 0, -2.0
        high, hv = split + 1, -2.0
        for b in range(nb):
            if b <= split:
                if hists[r, b] > lv:
                    low, lv = b, hists[r, b]
            elif hists[r, b] > hv:
                high, hv = b, hists[r, b]
        lo, hi = float(low), float(high)
        if width != 1:
            lo, hi = (lo + 0.5) * width - 0.5, (hi + 0.5) * width - 0.5
        bg[r], fg[r] = (lo, hi) if bright else (hi, lo)
        thr[r] = 0.5 * (lo + hi)
    return bg, fg, thr


@_jit
def box_gaps(rects, keep):
    """(k,) int64: for each kept box ``rects[keep[n]]`` the smallest gap (px, the larger of
    the x and y gaps; negative where boxes overlap) to any other box of ``rects`` (x, y, w, h),
    and 2^62 when there is none (``_measure_stack``'s nearest-neighbour margin rule)."""
    k, m = keep.shape[0], rects.shape[0]
    out = np.full(k, 2 ** 62, np.int64)
    for n in range(k):
        a = keep[n]
        ax0, ay0, ax1, ay1 = rects[a, 0], rects[a, 1], rects[a, 0] + rects[a, 2], rects[a, 1] + rects[a, 3]
        best = out[n]
        for j in range(m):
            if j == a:
                continue
            gx = max(rects[j, 0] - ax1, ax0 - (rects[j, 0] + rects[j, 2]))
            gy = max(rects[j, 1] - ay1, ay0 - (rects[j, 1] + rects[j, 3]))
            best = min(best, max(gx, gy))
        out[n] = best
    return out


@_jit
def box_hits(rects, keep, x0, y0, x1, y1):
    """(k, N) bool: box ``j`` of ``rects`` reaches into window ``n`` ([x0, x1) x [y0, y1)),
    other than the window's own blob ``keep[n]``."""
    k, m = keep.shape[0], rects.shape[0]
    out = np.zeros((k, m), np.bool_)
    for n in range(k):
        for j in range(m):
            out[n, j] = (j != keep[n] and rects[j, 0] < x1[n] and rects[j, 0] + rects[j, 2] > x0[n]
                         and rects[j, 1] < y1[n] and rects[j, 1] + rects[j, 3] > y0[n])
    return out
