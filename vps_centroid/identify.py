"""Identification: which extracted blob is which circle of the target.

The blobs are put on an integer lattice by growing it breadth-first from a seed blob
whose neighbours form two antiparallel pairs (its lattice steps, Gauss-reduced). Each
next node is predicted by linear extrapolation from the two placed nodes behind it, or,
when that misses, by a homography fitted to the placed nodes within two steps of it (so
perspective is followed exactly and lens distortion nearly so); a node two steps away is
tried when the next is missing (one missing circle is bridged). Tolerances are 10-15 %
of the local step. A blob that does not sit on the lattice (a reflection, a screw head)
is never reached, or is rejected because its area does not match its neighbour's. The
growth may use any basis of the lattice (under strong foreshortening the shortest steps
are a row step and a diagonal); the grid's own axes are the unimodular change of basis
whose coordinates fill the smallest box. A lattice that fills less than ``min_fill`` of
its convex hull (a chance chain of clutter) is rejected. Up to 12 seeds are tried; the
lattice that fits the most blobs into the grid wins.

The lattice is then mapped to target (row, col) by one of the grid's proper symmetries
(rotations by 0, 90, 180, 270 degrees in the target plane; a mirror image is impossible
because the target's z axis points away from the camera) and an offset, chosen in this
order:

1. the labelling that puts the most blobs inside the ``rows x cols`` grid;
2. with a previous identification whose positions agree (mean distance below half a
   pitch): the labelling that agrees best, so ids are stable across frames;
3. otherwise the fewest *violations*: circles of the target that the labelling
   predicts inside the image (by more than one spacing from its border) but that
   were not seen. This places a partial view (the target cut by the image border);
4. the orientation convention of DESIGN.md: the target seen front-on has row 0 at the
   top of the image, so among the symmetric labellings we take the one whose column
   direction (increasing x of the target) is closest to the image's +x direction (to
   the right). For a square grid this decides between four labellings, for a
   rectangular one between two (its 180-degree twins); the convention is exact only
   when the camera's roll is within +-45 degrees (+-90 for a rectangular grid) of the
   front-on view — track with ``previous`` to keep ids through larger rolls.

If several offsets remain (a partial view that the image border does not place, and
no previous frame), identification fails with a reason rather than guessing, and lists
the labellings that fit (``alternatives``).

Other grid types (:mod:`vps_centroid.target`): for ``asymmetric`` and ``hexagonal`` grids
the sites are the checkerboard half of a (row, position column) lattice; the grown lattice
is mapped onto them by every integer map of small entries (rotations and shears, scored
at all offsets at once by template correlation) and, of the maps placing the most blobs,
those whose steps are physically shortest on the target are kept; the same rules 2-4
then choose among them.

Markers: hollow blobs (donuts) and, when the target has larger marker dots, blobs far
larger than the median are kept out of the lattice (never features). Before rules 2-4, a
labelling that puts the target's markers where marker blobs are seen wins (``resolved_by
= "marker"``); on a rectangular grid a marker site also counts against a labelling that
puts an ordinary blob on it.

Limits: random clutter can still form a chance lattice of 4-9 blobs (measured: 50 draws
of 30 uniform points: median 5, at most 9 in 300); :func:`vps_centroid.pose.estimate_pose`'s
reprojection RMS exposes such a fit. Tested to 60 deg of tilt, k1 = -0.27 and the six
real BoofCV photos (all 80 circles each), BoofCV's hexagonal photos (336 each) and
robot_cal_tools' 15 photos (99 dots and the origin marker each).

References
----------
Seed paper section 1 (the 36-circle planar target used for the pose); DESIGN.md
"Target frame".
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from .errors import ParameterError
from .target import Target

__all__ = ["Identification", "identify", "reidentify"]

_ROT = (np.array([[1, 0], [0, 1]]), np.array([[0, -1], [1, 0]]),
        np.array([[-1, 0], [0, -1]]), np.array([[0, 1], [-1, 0]]))


@dataclass(frozen=True)
class Identification:
    """Target ids of the blobs of one image.

    Attributes
    ----------
    ids : (K,) int64
        Row-major target ids (``row * cols + col``), ascending.
    image_xy : (K, 2) float64, (x, y) px
        The blobs' centroids as given (raw image pixels), in the order of ``ids``.
    feature_index : (K,) int64
        Index of each identified blob in the input array.
    reason : str or None
        Why identification failed (then ``ids`` is empty); None on success.
    resolved_by : str
        How the labelling was chosen: ``unique``, ``marker`` (the target's marker dots),
        ``previous``, ``border`` (the image border placed a partial view), ``convention``
        (front-on, row 0 at the top) or ``""`` on failure.
    spacing_px : float
        Median distance between neighbouring circles in the image (px).
    unmatched : int
        Input blobs not identified (spurious, or outside the grid).
    alternatives : tuple of (ids, feature_index)
        When a partial view is ambiguous (then ``reason`` says so): the labellings that fit
        equally, each as (K,) ids and (K,) feature indices, so that a caller with more
        knowledge (a calibration from the other views) can choose.
    markers : int
        Marker dots of the target found where the labelling puts them.
    """

    ids: np.ndarray
    image_xy: np.ndarray
    feature_index: np.ndarray
    reason: str | None = None
    resolved_by: str = ""
    spacing_px: float = float("nan")
    unmatched: int = 0
    alternatives: tuple = ()
    markers: int = 0

    def __post_init__(self):
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        xy = np.asarray(self.image_xy, dtype=np.float64).reshape(-1, 2)
        fi = np.asarray(self.feature_index, dtype=np.int64).reshape(-1)
        if not (len(ids) == len(xy) == len(fi)):
            raise ParameterError(f"ids, image_xy and feature_index differ in length: "
                                 f"{len(ids)}, {len(xy)}, {len(fi)}")
        for name, arr in (("ids", ids), ("image_xy", xy), ("feature_index", fi)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.ids)

    def __bool__(self) -> bool:
        return self.reason is None

    @classmethod
    def failed(cls, reason: str, *, spacing_px: float = float("nan"), unmatched: int = 0,
               alternatives: tuple = ()) -> "Identification":
        return cls(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0, np.int64), reason, "",
                   spacing_px, unmatched, alternatives)

    def xy_of(self, ids) -> np.ndarray:
        """(len(ids), 2) image points of the given ids (NaN for ids not identified)."""
        want = np.asarray(ids, dtype=np.int64).reshape(-1)
        out = np.full((len(want), 2), np.nan)
        pos = np.searchsorted(self.ids, want)
        pos = np.clip(pos, 0, max(len(self.ids) - 1, 0))
        if len(self.ids):
            hit = self.ids[pos] == want
            out[hit] = self.image_xy[pos[hit]]
        return out


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _seed_basis(pts: np.ndarray, tree: cKDTree, idx: int):
    """(a, b) lattice steps at blob ``idx``: the Gauss-reduced pair of the shortest
    antiparallel neighbour pairs among its 8 nearest neighbours (None at the grid's edge)."""
    k = min(9, len(pts))
    if k < 5:
        return None
    d, nb = tree.query(pts[idx], k=k)
    v = pts[nb[1:]] - pts[idx]
    lens = np.linalg.norm(v, axis=1)
    pairs = []
    for m in range(len(v)):
        for n in range(m + 1, len(v)):
            if np.linalg.norm(v[m] + v[n]) < 0.25 * min(lens[m], lens[n]) \
                    and max(lens[m], lens[n]) < 1.5 * min(lens[m], lens[n]):
                pairs.append((v[m] - v[n]) / 2.0)
    if len(pairs) < 2:
        return None
    pairs.sort(key=lambda u: float(np.linalg.norm(u)))
    a = pairs[0]
    la = np.linalg.norm(a)
    b = next((u for u in pairs[1:] if abs(_cross(a, u)) > 0.5 * la * np.linalg.norm(u)), None)
    if b is None:
        return None
    for _ in range(4):                                # Gauss reduction
        m = round(float(a @ b) / float(a @ a))
        if m == 0:
            break
        b = b - m * a
    if np.linalg.norm(b) > 3.0 * la:
        return None
    return _orient(a, b)


def _corner_basis(pts: np.ndarray, tree: cKDTree, idx: int):
    """(a, b) at a blob whose two nearest neighbours are non-collinear (small grids)."""
    if len(pts) < 3:
        return None
    d, nb = tree.query(pts[idx], k=3)
    a, b = pts[nb[1]] - pts[idx], pts[nb[2]] - pts[idx]
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    if max(la, lb) > 1.6 * min(la, lb) or abs(_cross(a, b)) < 0.5 * la * lb:
        return None
    return _orient(a, b)


def _orient(a, b):
    """Order the steps so a is the one closer to image +x (sign chosen so a_x >= 0) and
    cross(a, b) > 0 (front side of the target facing the camera, image y down)."""
    if abs(b[0]) > abs(a[0]):
        a, b = b, a
    if a[0] < 0:
        a = -a
    if _cross(a, b) < 0:
        b = -b
    return np.asarray(a, float), np.asarray(b, float)


class _Near:
    """Nearest blob to a point, when one lies within a radius: the blobs bucketed on a square
    grid of ``cell`` px (a pure-Python lookup of a few buckets; a k-d tree query of one point
    costs far more in call overhead at these sizes)."""

    def __init__(self, pts: list, cell: float):
        self.pts = pts
        self.cell = cell
        buckets: dict = {}
        for n, (x, y) in enumerate(pts):
            buckets.setdefault((math.floor(x / cell), math.floor(y / cell)), []).append(n)
        self.buckets = buckets

    def query(self, x: float, y: float, radius: float):
        """Index of the nearest blob if its distance is at most ``radius``, else -1."""
        if not radius >= 0:
            return -1
        c, pts, buckets = self.cell, self.pts, self.buckets
        i0, i1 = math.floor((x - radius) / c), math.floor((x + radius) / c)
        j0, j1 = math.floor((y - radius) / c), math.floor((y + radius) / c)
        best, best_d2 = -1, math.inf
        if (i1 - i0 + 1) * (j1 - j0 + 1) > len(buckets):
            i0, i1, j0, j1 = 0, -1, 0, -1                  # a radius of many cells: every blob
            groups = buckets.values()
        else:
            groups = ()
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                members = buckets.get((i, j))
                if members is not None:
                    for n in members:
                        px, py = pts[n]
                        d2 = (px - x) * (px - x) + (py - y) * (py - y)
                        if d2 < best_d2 or (d2 == best_d2 and n < best):
                            best, best_d2 = n, d2
        for members in groups:
            for n in members:
                px, py = pts[n]
                d2 = (px - x) * (px - x) + (py - y) * (py - y)
                if d2 < best_d2 or (d2 == best_d2 and n < best):
                    best, best_d2 = n, d2
        return best if best >= 0 and math.sqrt(best_d2) <= radius else -1


def _local_prediction(at: dict, pts: list, q: tuple, memo: dict):
    """Image position of lattice node ``q`` and the local step length there, from a
    homography fitted to the placed nodes within two steps of it (None when fewer than 6,
    or all on one line).

    The homography is the closed-form linear (DLT) least-squares fit with its last entry
    fixed at 1, in lattice coordinates relative to ``q`` and image coordinates centred and
    scaled (so the normal equations are well conditioned: lattice entries -2..2, image
    ones of order 1); ``q`` itself maps to the fit's translation. It is a prediction for a
    nearest-blob search with a tolerance of 12 % of the step, so the algebraic fit serves as
    well as a geometric refinement (``cv2.findHomography``), at a fraction of the cost.
    ``memo`` keeps the results of one growth: nodes are only ever added, so the same node
    with the same number of placed neighbours has the same neighbours, and the same fit."""
    qi, qj = q
    us, vs, xs, ys = [], [], [], []
    for a in (-2, -1, 0, 1, 2):
        for b in (-2, -1, 0, 1, 2):
            n = at.get((qi + a, qj + b))
            if n is not None:
                us.append(a)
                vs.append(b)
                px, py = pts[n]
                xs.append(px)
                ys.append(py)
    k = len(us)
    if k < 6:
        return None
    key = (q, k)
    if key in memo:
        return memo[key]
    memo[key] = res = _fit_prediction(us, vs, xs, ys)
    return res


def _fit_prediction(us: list, vs: list, xs: list, ys: list):
    """:func:`_local_prediction`'s fit: lattice offsets (us, vs) from the node, image
    points (xs, ys) of the placed neighbours."""
    k = len(us)
    mu, mv = sum(us) / k, sum(vs) / k
    suu = sum((u - mu) * (u - mu) for u in us)
    svv = sum((v - mv) * (v - mv) for v in vs)
    suv = sum((u - mu) * (v - mv) for u, v in zip(us, vs))
    if suu * svv - suv * suv < 1e-6:                  # all on one line
        return None
    mx, my = sum(xs) / k, sum(ys) / k
    s = math.sqrt((sum((x - mx) * (x - mx) for x in xs) + sum((y - my) * (y - my) for y in ys)) / k)
    if not s > 0:
        return None
    u, v = np.array([us, vs], dtype=np.float64)
    bx, by = (np.array([xs, ys]) - np.array([[mx], [my]])) / s
    a = np.zeros((2 * k, 8))
    a[:k, 0], a[:k, 1], a[:k, 2] = u, v, 1.0
    a[k:, 3], a[k:, 4], a[k:, 5] = u, v, 1.0
    a[:k, 6], a[:k, 7] = -bx * u, -bx * v
    a[k:, 6], a[k:, 7] = -by * u, -by * v
    try:
        h = np.linalg.solve(a.T @ a, a.T @ np.concatenate([bx, by])).tolist()
    except np.linalg.LinAlgError:
        return None
    h0, h1, h2, h3, h4, h5, h6, h7 = h
    # the node at lattice (0, 0): denominator 1; its +1 neighbours along each axis give the step
    e0x, e0y = h2 * s + mx, h5 * s + my
    e1x, e1y = (h0 + h2) / (h6 + 1.0) * s + mx, (h3 + h5) / (h6 + 1.0) * s + my
    e2x, e2y = (h1 + h2) / (h7 + 1.0) * s + mx, (h4 + h5) / (h7 + 1.0) * s + my
    scale = min(math.sqrt((e1x - e0x) ** 2 + (e1y - e0y) ** 2), math.sqrt((e2x - e0x) ** 2 + (e2y - e0y) ** 2))
    if not (math.isfinite(e0x) and math.isfinite(e0y) and math.isfinite(scale) and scale > 0):
        return None
    return (e0x, e0y), scale


def _grow(near: _Near, area, seed: int, a: np.ndarray, b: np.ndarray, tol: float) -> dict:
    """Breadth-first lattice growth from ``seed``. Returns {(i, j): blob index}.

    A node's position is predicted by a local homography of the placed nodes around it
    once there are six (tolerance ``0.8 tol`` of the local step: perspective is exact in
    it, lens distortion nearly so), else by linear extrapolation from the two nodes behind
    it (``tol``), else by the parent's steps (``tol``). A node two steps away is tried
    when the next one is missing (bridges one missing circle). Plain Python floats: the
    growth is a few hundred small steps, where numpy's per-call cost would dominate.

    The homography is fitted only where it can find something: when the linear prediction
    misses, a blob must lie within half a step (per step of the jump) of it. Both predict the
    same node from the same lattice; for them to differ by more, the spacing would have to
    change by half from one circle to the next, far beyond any tilt or lens the package
    handles. Most misses are at the grid's edge, looking outward (no blob there): on the
    robot_cal_tools photos 38 of 49 fits per photo are saved so, with the same lattice."""
    P = near.pts
    ar = None if area is None else [float(v) for v in area]
    coord_of = {seed: (0, 0)}
    at = {(0, 0): seed}
    step_of = {seed: ((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))}
    queue = deque([seed])
    memo: dict = {}
    while queue:
        p = queue.popleft()
        i, j = coord_of[p]
        sa, sb = step_of[p]
        ppx, ppy = P[p]
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            if (i + di, j + dj) in at:
                continue
            back = at.get((i - di, j - dj))
            if back is not None:
                stx, sty = ppx - P[back][0], ppy - P[back][1]
            else:
                stx, sty = di * sa[0] + dj * sb[0], di * sa[1] + dj * sb[1]
            step_len = math.sqrt(stx * stx + sty * sty)
            found = None
            for mult in (1, 2):
                q = (i + mult * di, j + mult * dj)
                if q in at:
                    break
                # cheapest prediction first; the local homography only when it misses
                for stage in ((0, 1) if back is not None else (1,)):
                    if stage == 0:
                        px, py, radius = ppx + mult * stx, ppy + mult * sty, 0.67 * tol * step_len
                    else:
                        if back is not None and near.query(px, py, 0.5 * mult * step_len) < 0:
                            break          # no blob within half a step per step of the jump: none to find
                        loc = _local_prediction(at, P, q, memo)
                        if loc is not None:
                            (px, py), radius = loc[0], 0.8 * tol * loc[1]
                        elif back is None:
                            px, py, radius = ppx + mult * stx, ppy + mult * sty, tol * step_len
                        else:
                            break
                    n = near.query(px, py, radius)
                    if n < 0 or n in coord_of:
                        continue
                    if ar is not None and not (0.4 < ar[n] / max(ar[p], 1e-9) < 2.5):
                        continue
                    found = (n, q, ((P[n][0] - ppx) / mult, (P[n][1] - ppy) / mult))
                    break
                if found is not None:
                    break
            if found is None:
                continue
            n, qq, st = found
            coord_of[n] = qq
            at[qq] = n
            # steps at the new blob: along this direction as measured, the other as the parent's
            step_of[n] = ((st[0] * di, st[1] * di), sb) if di else (sa, (st[0] * dj, st[1] * dj))
            queue.append(n)
    return at


_UNIMODULAR = [np.array([[a, b], [c, d]]) for a in range(-2, 3) for b in range(-2, 3)
               for c in range(-2, 3) for d in range(-2, 3) if a * d - b * c == 1]
_UNIMODULAR_T = np.array(_UNIMODULAR, dtype=np.float64).transpose(0, 2, 1)
_UNIMODULAR_WEIGHT = np.abs(_UNIMODULAR_T).sum(axis=(1, 2))


def _grid_axes(lat: np.ndarray) -> np.ndarray:
    """Re-express lattice coordinates on the grid's own axes.

    The growth may have used any basis of the lattice (under strong foreshortening the
    shortest steps are a row step and a diagonal). Every basis is an integer unimodular
    transform of the grid's; the grid's is the one whose coordinates fill the smallest
    bounding box (exactly rows x cols for a full view). Ties prefer the identity."""
    lat_f = np.asarray(lat, np.float64)
    # each coordinate is linear in the point, so its extremes are at the hull's corners: the spans
    # from those alone (the same integers), (M, H, 2) = hull @ u.T for each u (small integers: exact)
    hull = lat_f
    if len(lat_f) > 8:
        hull = cv2.convexHull(np.asarray(lat, np.int32).reshape(-1, 1, 2)).reshape(-1, 2).astype(np.float64)
    c = hull @ _UNIMODULAR_T
    span = c.max(axis=1) - c.min(axis=1) + 1
    best = np.lexsort((np.arange(len(c)), _UNIMODULAR_WEIGHT, span[:, 0] * span[:, 1]))[0]
    return (lat_f @ _UNIMODULAR_T[best]).astype(np.int64)


def _fill_ratio(lat: np.ndarray) -> float:
    """Placed lattice points over the lattice points inside their convex hull: close to 1
    for a real (possibly partial, occluded) grid, small for a chance chain of blobs."""
    lo, hi = lat.min(axis=0), lat.max(axis=0)
    if np.any(hi - lo < 1):
        return 0.0
    hull = cv2.convexHull(lat.astype(np.int32).reshape(-1, 1, 2), clockwise=False).reshape(-1, 2)
    if len(hull) < 3:
        return 0.0
    # lattice points inside or on the hull, by Pick's theorem (integer corners: exact): twice the
    # area 2A and the boundary points B give I + B = (2A + B + 2) / 2
    pts = hull.tolist()
    twice_area = boundary = 0
    for (xa, ya), (xb, yb) in zip(pts, pts[1:] + pts[:1]):
        twice_area += xa * yb - xb * ya
        boundary += math.gcd(abs(xb - xa), abs(yb - ya))
    inside = (abs(twice_area) + boundary + 2) // 2
    return len(lat) / max(inside, 1)


def _window_count(lat: np.ndarray, rows: int, cols: int) -> int:
    """Most lattice points inside one rows x cols window (either way round)."""
    best = 0
    for w, h in ((cols, rows), (rows, cols)):
        c0, r0 = lat.min(axis=0)
        c1, r1 = lat.max(axis=0)
        for oc in range(c0, max(c1 - w + 1, c0) + 1):
            inc = (lat[:, 0] >= oc) & (lat[:, 0] < oc + w)
            for orow in range(r0, max(r1 - h + 1, r0) + 1):
                best = max(best, int((inc & (lat[:, 1] >= orow) & (lat[:, 1] < orow + h)).sum()))
    return best


# the two primitive steps (1, 1) and (-1, 1) of the sites (row + col even) of the asymmetric
# and hexagonal grids, as columns in (position column, row)
_CHECKER = np.array([[1, -1], [1, 1]])


def _rect_candidates(lat: np.ndarray, rows: int, cols: int) -> list:
    """Labellings of a lattice on a rows x cols grid: its four rotations in the target plane
    and every offset, as (count inside, inside, col, row)."""
    cands = []
    for rot in _ROT:
        cr = lat @ rot.T                      # (col', row') in the rotated lattice
        cmin, rmin = cr.min(axis=0)
        cmax, rmax = cr.max(axis=0)
        for oc in range(min(cmax - (cols - 1), cmin), max(cmax - (cols - 1), cmin) + 1):
            for orow in range(min(rmax - (rows - 1), rmin), max(rmax - (rows - 1), rmin) + 1):
                c = cr[:, 0] - oc
                r = cr[:, 1] - orow
                inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
                cands.append((int(inside.sum()), inside, c, r))
    return cands


def _lattice_candidates(lat: np.ndarray, target: Target, feature_site: np.ndarray) -> list:
    """Labellings of a lattice on the sites of an asymmetric or hexagonal grid.

    Every integer map (col, row) = B U (u, v) + offset with U unimodular (entries -2..2,
    det 1: rotations and shears of the lattice; B the sites' primitive steps) is scored by
    the number of blobs that land on feature sites (all offsets at once, by template
    correlation, ``cv2.matchTemplate``). Of the maps that place the most blobs, those whose
    lattice steps are physically shortest on the target are kept (the image's shortest
    steps are the target's shortest, up to strong foreshortening): this keeps the grid's
    symmetries and drops shears, which only a partial view could fit."""
    sx, sy = target.step_m
    occ = feature_site.astype(np.float32)
    rows, pcols = occ.shape
    maps = []
    for n, u in enumerate(_UNIMODULAR):
        m = _CHECKER @ u
        steps = m.T.astype(np.float64) * [sx, sy]             # physical image of each lattice step
        if np.sqrt((steps ** 2).sum(axis=1)).max() <= 2.0 * target.neighbour_m:
            maps.append((float((steps ** 2).sum()), n, m))
    # shortest maps first: once one places every blob, a longer map can at most tie it on the
    # count and is then dropped for its length, so it need not be scored
    maps.sort(key=lambda e: e[0])
    best, out, most = 0, [], len(lat)
    for length, n, m in maps:
        if best == most and length > out[0][2] * (1 + 1e-9):
            break
        t = lat @ m.T                                        # (K, 2) (col, row), relative
        tmin = t.min(axis=0)
        t0 = t - tmin
        h_t, w_t = int(t0[:, 1].max()) + 1, int(t0[:, 0].max()) + 1
        tmpl = np.zeros((h_t, w_t), np.float32)
        tmpl[t0[:, 1], t0[:, 0]] = 1.0
        padded = cv2.copyMakeBorder(occ, h_t - 1, h_t - 1, w_t - 1, w_t - 1, cv2.BORDER_CONSTANT, value=0)
        score = cv2.matchTemplate(padded, tmpl, cv2.TM_CCORR)
        top = int(round(float(score.max())))
        if top < best or top == 0:
            continue
        if top > best:
            best, out = top, []
        for e, (i, j) in enumerate(zip(*np.nonzero(np.rint(score) == top))):
            c = t0[:, 0] + (j - (w_t - 1))
            r = t0[:, 1] + (i - (h_t - 1))
            inside = (c >= 0) & (c < pcols) & (r >= 0) & (r < rows)
            inside[inside] = feature_site[r[inside], c[inside]]
            out.append((n, e, length, (int(inside.sum()), inside, c, r)))
    if not out:
        return []
    shortest = min(length for _, _, length, _ in out)
    out.sort(key=lambda x: (x[0], x[1]))                   # in the order of _UNIMODULAR, as listed
    return [cand for _, _, length, cand in out if length <= shortest * (1 + 1e-9)]


def _marker_score(cand, img: np.ndarray, target: Target, marker_xy: np.ndarray, marker_hollow: np.ndarray,
                  spacing: float) -> int:
    """Markers of the target found (a marker blob of the right kind within 0.35 spacing)
    where the labelling ``cand`` puts them."""
    if not target.markers or not len(marker_xy):
        return 0
    _, inside, c, r = cand
    hmat = _homography(np.stack([c[inside], r[inside]], axis=1), img[inside])
    if hmat is None:
        return 0
    found = 0
    for mk in target.markers:
        pred = _apply_h(hmat, np.array([[mk.col, mk.row]], dtype=np.float64))[0]
        d = np.linalg.norm(marker_xy - pred, axis=1)
        kind = marker_hollow == mk.hollow
        if np.any((d < 0.35 * spacing) & kind):
            found += 1
    return found


def _homography(lat: np.ndarray, img: np.ndarray):
    if len(lat) < 4:
        return None
    h, _ = cv2.findHomography(lat.astype(np.float64), img.astype(np.float64), 0)
    return h


def _apply_h(h: np.ndarray, uv: np.ndarray) -> np.ndarray:
    p = np.c_[uv, np.ones(len(uv))] @ h.T
    return p[:, :2] / p[:, 2:3]


def identify(features, target: Target, *, areas=None, image_size=None, previous: Identification | None = None,
             min_features: int = 4, min_fill: float = 0.6) -> Identification:
    """Match blobs to target ids (row-major, DESIGN.md target frame).

    Parameters
    ----------
    features : Features or (N, 2) float64, (x, y) px
        Blob centroids (raw image pixels); a :class:`~vps_centroid.extract.Features`
        also supplies the areas and which blobs are hollow.
    target : Target
        Any grid type; its ``markers`` fix the labelling and are never identified as
        features.
    areas : (N,) float64, px^2, optional
        Blob areas (used to reject blobs whose size does not match their neighbours', and
        to tell a larger marker dot).
    image_size : (width, height) px, optional
        Lets a partial view be placed by the image border (see the module docstring).
    previous : Identification, optional
        The previous frame's result: keeps ids stable across frames.
    min_features : int
        Fewest identified circles accepted (4 for a planar pose).
    min_fill : float
        Fewest placed blobs, as a fraction of the lattice points inside their convex hull
        (guards against chance chains of blobs in clutter).

    Returns
    -------
    Identification
        Falsy with ``reason`` when it fails (too few blobs, no grid, ambiguous view; then
        ``alternatives`` holds the labellings that fit equally).

    References
    ----------
    DESIGN.md "Target frame" (row 0 at the top of a front-on image); seed paper section 1.
    """
    if hasattr(features, "xy"):
        pts = np.asarray(features.xy, dtype=np.float64).reshape(-1, 2)
        if areas is None:
            areas = getattr(features, "area", None)
        hollow = getattr(features, "hollow", None)
    else:
        pts = np.asarray(features, dtype=np.float64).reshape(-1, 2)
        hollow = None
    n_in = len(pts)
    hollow = np.zeros(n_in, bool) if hollow is None or len(hollow) != n_in else np.asarray(hollow, bool)
    area = None if areas is None else np.asarray(areas, dtype=np.float64).reshape(-1)
    if area is not None and (len(area) != n_in or not np.all(area > 0)):
        area = None
    if n_in < min_features:
        return Identification.failed(f"only {n_in} features found, need at least {min_features}",
                                     unmatched=n_in)
    finite = np.all(np.isfinite(pts), axis=1)
    # marker candidates: hollow blobs (never features), and blobs far larger than the median
    # when the target has larger marker dots; they are kept out of the lattice
    marker_cand = finite & hollow
    big = [m.radius_m for m in target.markers if not m.hollow and m.radius_m is not None
           and m.radius_m > 1.2 * target.radius_m]
    if big and area is not None and (finite & ~hollow).any():
        med = float(np.median(area[finite & ~hollow]))
        ratio = ((1.0 + min(big) / target.radius_m) / 2.0) ** 2
        marker_cand |= finite & ~hollow & (area > ratio * med)
    marker_idx = np.nonzero(marker_cand)[0]
    marker_xy, marker_hollow = pts[marker_idx], hollow[marker_idx]
    keep_idx = np.nonzero(finite & ~marker_cand)[0]
    p = pts[keep_idx]
    ar = None if area is None else area[keep_idx]
    if len(p) < min_features:
        return Identification.failed(f"only {len(p)} finite features, need at least {min_features}",
                                     unmatched=n_in)
    tree = cKDTree(p)
    nn_d = tree.query(p, k=2)[0][:, 1]
    spacing = float(np.median(nn_d))
    near = _Near(p.tolist(), spacing if spacing > 0 else 1.0)
    rect = target.grid == "rectangular"
    n_sites = target.count - len(target.markers)
    # seeds: blobs near the middle first
    order = np.argsort(np.linalg.norm(p - np.median(p, axis=0), axis=1))
    best, best_lat, best_fit = {}, None, -1
    tried = 0
    for basis_fn in (_seed_basis, _corner_basis):
        for s in order:
            basis = basis_fn(p, tree, int(s))
            if basis is None:
                continue
            tried += 1
            at = _grow(near, ar, int(s), basis[0], basis[1], 0.15)
            if len(at) < min_features:
                continue
            lat_raw = np.array(list(at.keys()), dtype=np.int64)
            lat_s = _grid_axes(lat_raw)
            if _fill_ratio(lat_s) < min_fill:
                continue
            if rect:
                fit = _window_count(lat_s, target.rows, target.cols)
            else:
                fit, lat_s = min(len(at), n_sites), lat_raw
            if fit > best_fit:
                best, best_lat, best_fit = at, lat_s, fit
            if best_fit >= 0.9 * len(p) or tried >= 12:
                break
        if best_fit >= min_features:
            break
    if best_fit < min_features:
        return Identification.failed(
            f"the {len(p)} features do not form a grid (largest lattice {max(best_fit, 0)} features, "
            f"need {min_features})", spacing_px=spacing, unmatched=n_in)
    lat = best_lat
    blob = np.array(list(best.values()), dtype=np.int64)
    img = p[blob]
    rows, pcols = target.rows, target.position_cols
    idmap = np.full((rows, pcols), -1, np.int64)
    rc_all = target.grid_rc()
    idmap[rc_all[:, 0], rc_all[:, 1]] = target.ids
    feature_site = idmap >= 0
    for mk in target.markers:
        feature_site[mk.row, mk.col] = False
    # candidate labellings: (count, inside, col, row) per lattice blob
    if rect:
        cands = []
        for n, inside, c, r in _rect_candidates(lat, rows, pcols):
            if target.markers:
                inside = inside.copy()
                inside[inside] = feature_site[r[inside], c[inside]]
                n = int(inside.sum())
            cands.append((n, inside, c, r))
    else:
        cands = _lattice_candidates(lat, target, feature_site)
    top = max((c[0] for c in cands), default=0)
    shape = f"{target.rows} x {target.cols}" + ("" if rect else f" {target.grid}")
    if top < min_features:
        return Identification.failed(f"only {top} features fit the {shape} grid",
                                     spacing_px=spacing, unmatched=n_in)
    cands = [c for c in cands if c[0] == top]

    def ids_of(cand):
        _, inside, c, r = cand
        return idmap[r[inside], c[inside]], blob[inside], img[inside]

    resolved = "unique" if len(cands) == 1 else ""
    chosen = cands[0] if len(cands) == 1 else None
    n_markers = 0
    if target.markers and len(marker_xy):
        scores = [_marker_score(c, img, target, marker_xy, marker_hollow, spacing) for c in cands]
        n_markers = max(scores)
        if n_markers > 0:
            narrowed = [c for c, sc in zip(cands, scores) if sc == n_markers]
            if len(narrowed) < len(cands):
                resolved = "marker"
            cands = narrowed
            if len(cands) == 1:
                chosen = cands[0]
    if chosen is None and previous is not None and len(previous):
        scores = []
        for cand in cands:
            ids, _, xy = ids_of(cand)
            prev_xy = previous.xy_of(ids)
            ok = np.all(np.isfinite(prev_xy), axis=1)
            if ok.sum() >= min_features:
                scores.append(float(np.mean(np.linalg.norm(prev_xy[ok] - xy[ok], axis=1))))
            else:
                scores.append(np.inf)
        m = int(np.argmin(scores))
        if scores[m] < 0.5 * spacing:
            chosen, resolved = cands[m], "previous"
    if chosen is None and image_size is not None:
        w, h = image_size
        margin = spacing
        viol = []
        site_rc = rc_all[feature_site[rc_all[:, 0], rc_all[:, 1]]]             # (row, col)
        for cand in cands:
            _, inside, c, r = cand
            hmat = _homography(np.stack([c[inside], r[inside]], axis=1), img[inside])
            if hmat is None:
                viol.append(np.inf)
                continue
            seen = np.zeros((rows, pcols), bool)
            seen[r[inside], c[inside]] = True
            miss = site_rc[~seen[site_rc[:, 0], site_rc[:, 1]]]
            if len(miss) == 0:
                viol.append(0)
                continue
            pr = _apply_h(hmat, miss[:, ::-1].astype(np.float64))
            inimg = ((pr[:, 0] > margin) & (pr[:, 0] < w - 1 - margin)
                     & (pr[:, 1] > margin) & (pr[:, 1] < h - 1 - margin))
            viol.append(int(inimg.sum()))
        vmin = min(viol)
        narrowed = [c for c, v in zip(cands, viol) if v == vmin]
        if len(narrowed) < len(cands):
            resolved = "border"
        cands = narrowed
        if len(cands) == 1:
            chosen = cands[0]
    if chosen is None:
        # convention: the column direction closest to image +x, measured at the centroid of the
        # seen circles (the same image point for every offset of one rotation, so offsets tie)
        centre = img.mean(axis=0)
        angles = []
        for cand in cands:
            _, inside, c, r = cand
            hmat = _homography(np.stack([c[inside], r[inside]], axis=1).astype(np.float64), img[inside])
            if hmat is None:
                angles.append(np.pi)
                continue
            try:
                hinv = np.linalg.inv(hmat)
            except np.linalg.LinAlgError:       # a degenerate (collinear) fit: no direction
                angles.append(np.pi)
                continue
            uv = _apply_h(hinv, centre[None])[0]
            e = _apply_h(hmat, np.array([uv, uv + [1.0, 0.0]]))
            d = e[1] - e[0]
            angles.append(abs(np.arctan2(d[1], d[0])))
        amin = min(angles)
        narrowed = [c for c, a in zip(cands, angles) if a <= amin + 1e-6]
        if len(narrowed) > 1:
            alts = []
            for cand in narrowed:
                ids, bl, _ = ids_of(cand)
                o = np.argsort(ids)
                alts.append((ids[o], keep_idx[bl[o]]))
            decides = ["the image border" if image_size is not None else "",
                       "a marker" if target.markers else "", "a previous frame" if previous is not None else ""]
            decides = [d for d in decides if d]
            why = (f" ({', '.join(decides)} did not tell them apart)" if decides else
                   " (identify() can use the image size, a previous frame or a marker of the target)")
            return Identification.failed(
                f"partial view is ambiguous: {len(narrowed)} placements of the {top} visible circles "
                f"on the {shape} target fit equally{why}",
                spacing_px=spacing, unmatched=n_in, alternatives=tuple(alts))
        chosen = narrowed[0]
        resolved = "convention"
    ids, bl, xy = ids_of(chosen)
    o = np.argsort(ids)
    fi = keep_idx[bl[o]]
    return Identification(ids[o], pts[fi], fi, None, resolved, spacing, n_in - len(ids), (), n_markers)


def reidentify(features, previous: Identification, *, tolerance: float = 0.25) -> Identification | None:
    """The previous frame's labelling carried over to this frame, or None when it cannot be.

    The fast path of tracking: each previously identified circle is matched to the nearest
    blob of this frame; the labelling is kept when every one is matched to its own blob within
    ``tolerance`` x the previous spacing, none of those blobs is hollow, and the number of blobs
    left over is the previous frame's (so no circle came into view or left it). Where it returns
    an identification, :func:`identify` with ``previous`` gives the same ids for the same blobs
    (the lattice is the same, and ``previous`` resolves any symmetry the same way); where the
    view changed it returns None and the caller runs :func:`identify`.
    """
    if previous is None or not previous or not len(previous):
        return None
    if hasattr(features, "xy"):
        pts = np.asarray(features.xy, dtype=np.float64).reshape(-1, 2)
        hollow = getattr(features, "hollow", None)
    else:
        pts = np.asarray(features, dtype=np.float64).reshape(-1, 2)
        hollow = None
    n_in = len(pts)
    k = len(previous)
    if n_in - k != previous.unmatched or n_in < k or not np.isfinite(previous.spacing_px):
        return None
    if not np.isfinite(pts).all():
        return None
    if n_in > 400:
        d, j = cKDTree(pts).query(previous.image_xy, k=1)
        d2 = d * d
    else:       # a target's worth of points: all pairs, compiled (cheaper than building a tree)
        from . import _kernels

        j, d2 = _kernels.nearest(np.ascontiguousarray(previous.image_xy, np.float64), np.ascontiguousarray(pts))
    if not (d2 <= (tolerance * previous.spacing_px) ** 2).all() or len(set(j.tolist())) != k:
        return None
    p = pts
    if hollow is not None and len(hollow) == n_in:
        hollow = np.asarray(hollow, bool)
        if hollow[j].any():
            return None
        if hollow.any():
            p = pts[~hollow]
    if len(p) < 2:
        spacing = previous.spacing_px
    elif len(p) > 400:
        spacing = float(np.median(cKDTree(p).query(p, k=2)[0][:, 1]))
    else:       # the median distance to each point's nearest neighbour
        from . import _kernels

        spacing = float(_kernels.median_nn_distance(np.ascontiguousarray(p)))
    return Identification(previous.ids, pts[j], j, None, previous.resolved_by, spacing, n_in - k, (),
                          previous.markers)
