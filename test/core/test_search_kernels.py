"""The full search's compiled kernels (vps_centroid._search_kernels) against the numpy path
they replace (``extract._SEARCH_KERNELS = False``, the code as it was), on every real photo
in data/ and on renders: the same blobs, the same identification, the centroids equal to
float64's rounding.

Tolerance: the kernels sum whole numbers exactly, as numpy does; only the ``plane``
background's 3 x 3 solve and the weighted sums of its float values are summed in another
order. Each is a sum of <= 1,000 terms of size <= 255, each rounded to 2^-53 relative, so the
moments differ by < 1e3 * 255 * 2^-53 * (a few) ~ 1e-10 of the weight, and a centroid (a ratio
of moments times a window coordinate <= 50 px) by far less than 1e-9 px.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import vps_centroid.extract  # noqa: F401  (the module, not the function the package exports)
from vps_centroid import _search_kernels
from vps_centroid.extract import _candidates, extract
from vps_centroid.identify import identify
from vps_centroid.sim.render import render_discs
from vps_centroid.target import load_target

EX = __import__("sys").modules["vps_centroid.extract"]
REPO = Path(__file__).resolve().parents[2]
SETS = {
    "robot_cal_tools": (sorted((REPO / "data/robot_cal_tools/test_set_10x10/images").glob("*.png")),
                        cv2.IMREAD_COLOR, "target_robot_cal_tools_10x10.yaml", 99),
    "boofcv_hexagonal": (sorted((REPO / "data/boofcv/circle_hexagonal_calib").glob("*.jpg")), cv2.IMREAD_GRAYSCALE,
                         "target_boofcv_hexagonal.yaml", 336),
    "boofcv_regular": (sorted((REPO / "data/boofcv/circle_regular_calib").glob("*.jpg")), cv2.IMREAD_GRAYSCALE,
                       "target_boofcv_10x8.yaml", 80),
}


def both_paths(monkeypatch, fn):
    monkeypatch.setattr(EX, "_SEARCH_KERNELS", False)
    old = fn()
    monkeypatch.setattr(EX, "_SEARCH_KERNELS", True)
    return old, fn()


def assert_same_features(old, new):
    assert len(new) == len(old) and new.reason == old.reason
    assert np.array_equal(new.bbox, old.bbox)
    assert np.array_equal(new.hollow, old.hollow) and np.array_equal(new.local_levels, old.local_levels)
    assert np.array_equal(new.mean_intensity, old.mean_intensity)
    assert new.rejected == old.rejected
    np.testing.assert_allclose(new.xy, old.xy, rtol=0, atol=1e-9)
    np.testing.assert_allclose(new.area, old.area, rtol=1e-12, atol=0)


@pytest.mark.parametrize("name", sorted(SETS))
def test_every_real_photo_gives_the_numpy_paths_features_and_ids(monkeypatch, name):
    paths, flag, target_file, n_ids = SETS[name]
    assert paths, f"no photos for {name} in data/"
    target = load_target(REPO / "config" / target_file)
    calls = {}

    def spy(name, kernel):
        def counted(*a):
            calls[name] = calls.get(name, 0) + 1
            return kernel(*a)
        return counted

    for fn in ("measure_plane", "recut_mosaic", "recut_levels", "recut_paint", "contour_stats"):
        monkeypatch.setattr(_search_kernels, fn, spy(fn, getattr(_search_kernels, fn)))
    for p in paths:
        im = cv2.imread(str(p), flag)
        old, new = both_paths(monkeypatch, lambda im=im: extract(im, polarity="dark"))
        assert_same_features(old, new)
        a = identify(old, target, image_size=(im.shape[1], im.shape[0]))
        b = identify(new, target, image_size=(im.shape[1], im.shape[0]))
        assert len(b) == n_ids and np.array_equal(a.ids, b.ids) and np.array_equal(a.feature_index, b.feature_index)
    # the compiled path was the one taken (robot_cal_tools' photos re-cut their blobs at their own
    # levels: a white card on a dark carpet)
    assert calls["measure_plane"] == len(paths) and calls["contour_stats"] >= len(paths)
    if name == "robot_cal_tools":
        assert calls["recut_mosaic"] == calls["recut_levels"] == calls["recut_paint"] == len(paths)


@pytest.mark.parametrize("estimator", ["binary", "ellipse"])
def test_other_estimators_on_a_real_photo(monkeypatch, estimator):
    im = cv2.imread(str(SETS["robot_cal_tools"][0][5]))
    old, new = both_paths(monkeypatch, lambda: extract(im, polarity="dark", estimator=estimator))
    assert len(new) >= 100
    assert_same_features(old, new)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("polarity", ["dark", "bright"])
def test_vignetted_render_both_paths(monkeypatch, dtype, polarity):
    # uneven light (blobs cut at their own levels), both polarities, 16 bit: the plane kernel's
    # bright branch and the sorted medians
    centres = [(40 + 55 * i + 3.3 * (j % 2), 40 + 52 * j + 0.7 * i) for i in range(10) for j in range(8)]
    img = render_discs((480, 640), centres, 9.0, background=0.2, foreground=0.9, dtype=np.float64)
    yy, xx = np.mgrid[:480, :640]
    img = img * (1.0 - 0.5 * ((xx - 100) ** 2 + (yy - 80) ** 2) / 640.0 ** 2)
    top = np.iinfo(dtype).max
    gray = np.round(np.clip(img if polarity == "bright" else 1.0 - img, 0, 1) * top).astype(dtype)
    old, new = both_paths(monkeypatch, lambda: extract(gray, polarity=polarity, background="plane"))
    assert len(new) == 80 and new.local_levels.any()
    assert_same_features(old, new)


def test_contour_stats_are_opencvs_numbers():
    im = cv2.imread(str(SETS["robot_cal_tools"][0][3]), cv2.IMREAD_GRAYSCALE)
    n = 0
    for t in (60, 120, 200):
        for kind in (cv2.THRESH_BINARY, cv2.THRESH_BINARY_INV):
            cs, _ = cv2.findContours(cv2.threshold(im, t, 255, kind)[1], cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
            lengths = np.array([len(c) for c in cs], np.int64)
            rects, area, perim = _search_kernels.contour_stats(np.concatenate(cs).reshape(-1, 2),
                                                               np.cumsum(lengths) - lengths, lengths)
            assert np.array_equal(rects, [cv2.boundingRect(c) for c in cs])
            assert np.array_equal(area, [cv2.contourArea(c) for c in cs])
            assert np.array_equal(perim, [cv2.arcLength(c, True) for c in cs])
            n += len(cs)
    assert n > 1000


def test_candidates_both_paths(monkeypatch):
    im = cv2.imread(str(SETS["robot_cal_tools"][0][0]), cv2.IMREAD_GRAYSCALE)
    cs, _ = cv2.findContours(cv2.threshold(im, 120, 255, cv2.THRESH_BINARY_INV)[1], cv2.RETR_CCOMP,
                             cv2.CHAIN_APPROX_NONE)
    opts = EX.ExtractOptions()

    def run():
        rejected = {"area": 0, "border": 0, "shape": 0}
        keep, rects, roundish = _candidates(list(cs), 640, 480, opts, rejected)
        return keep, rects, roundish, rejected

    (k0, r0, o0, j0), (k1, r1, o1, j1) = both_paths(monkeypatch, run)
    assert len(k1) >= 100 and list(k1) == list(k0) and np.array_equal(r1, r0) and o1 == o0 and j1 == j0


def test_last_writer_is_the_last_write_of_this_generation():
    flat = np.array([5, 3, 5, 9, 3, 5], np.int64)
    last, _, gen = _search_kernels.stamped_maps(12)
    _search_kernels.last_writer(flat, last, gen)
    view = _search_kernels.StampedLast(last, gen)
    assert view[np.arange(12)].tolist() == [0, 0, 0, 5, 0, 6, 0, 0, 0, 4, 0, 0]      # 1 + index of the last write
    # the next generation sees none of it, without the map being cleared
    last2, _, gen2 = _search_kernels.stamped_maps(12)
    assert last2 is last and gen2 == gen + 1
    _search_kernels.last_writer(np.array([9], np.int64), last2, gen2)
    assert _search_kernels.StampedLast(last2, gen2)[np.arange(12)].tolist() == [0] * 9 + [1, 0, 0]


def test_gray_from_colour_is_to_grays_luma_for_every_colour():
    from vps_centroid.image import _gray_from_colour, to_gray

    c = np.arange(2 ** 24, dtype=np.uint32)
    im = np.stack([c & 255, (c >> 8) & 255, c >> 16], axis=1).astype(np.uint8).reshape(4096, 4096, 3)
    assert np.array_equal(_search_kernels.gray_from_colour(im, *EX._BGR_WEIGHTS), _gray_from_colour(im, "bgr8"))
    photo = cv2.imread(str(SETS["robot_cal_tools"][0][2]))
    a, b = extract(photo, polarity="dark"), extract(to_gray(photo), polarity="dark")
    assert len(a) == 100 and np.array_equal(a.xy, b.xy)


def test_tile_levels_both_paths(monkeypatch):
    rng = np.random.default_rng(0)
    for _ in range(50):
        hists = rng.integers(0, 50, (48, 256)).astype(np.float64) * (rng.random((48, 256)) < rng.random())
        hists[rng.integers(48)] = 0                                  # one level or none in some tiles
        hists[rng.integers(48)] = np.eye(256)[rng.integers(256)] * 9
        for width in (1.0, 16.0):
            for polarity in ("bright", "dark"):
                old, new = both_paths(monkeypatch, lambda h=hists, w=width, p=polarity: EX._levels_batch(h, w, p))
                assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(old, new))
                assert np.isnan(new[2]).sum() >= 2


def test_hole_areas_both_paths(monkeypatch):
    im = cv2.imread(str(SETS["robot_cal_tools"][0][0]), cv2.IMREAD_GRAYSCALE)
    binary = cv2.threshold(im, 120, 255, cv2.THRESH_BINARY_INV)[1]
    (c0, h0), (c1, h1) = both_paths(monkeypatch, lambda: EX._outer_contours(binary))
    assert len(c1) == len(c0) and np.array_equal(h1, h0) and (h1 > 0).sum() >= 2


def test_box_gaps_and_hits_are_the_numpy_rules():
    rng = np.random.default_rng(3)
    rects = np.concatenate([rng.integers(0, 600, (300, 2)), rng.integers(1, 40, (300, 2))], axis=1).astype(np.int64)
    keep = np.sort(rng.choice(300, 120, replace=False)).astype(np.int64)
    rk = rects[keep]
    gx = np.maximum(rects[None, :, 0] - (rk[:, 0] + rk[:, 2])[:, None], rk[:, 0, None] - (rects[None, :, 0] + rects[None, :, 2]))
    gy = np.maximum(rects[None, :, 1] - (rk[:, 1] + rk[:, 3])[:, None], rk[:, 1, None] - (rects[None, :, 1] + rects[None, :, 3]))
    gap = np.maximum(gx, gy).astype(np.float64)
    gap[np.arange(len(keep)), keep] = np.inf
    got = _search_kernels.box_gaps(rects, keep)
    assert np.array_equal(got, gap.min(axis=1)) and (got < 6).sum() > 10 and (got >= 6).sum() > 10
    x0, y0 = rk[:, 0] - 3, rk[:, 1] - 3
    x1, y1 = rk[:, 0] + rk[:, 2] + 3, rk[:, 1] + rk[:, 3] + 3
    hits = ((rects[None, :, 0] < x1[:, None]) & (rects[None, :, 0] + rects[None, :, 2] > x0[:, None])
            & (rects[None, :, 1] < y1[:, None]) & (rects[None, :, 1] + rects[None, :, 3] > y0[:, None]))
    hits[np.arange(len(keep)), keep] = False
    assert np.array_equal(_search_kernels.box_hits(rects, keep, x0, y0, x1, y1), hits) and hits.sum() > 100


def _grid_axes_reference(lat):
    """identify._grid_axes as it was: every candidate's span over every point."""
    idm = __import__("sys").modules["vps_centroid.identify"]
    c = np.asarray(lat, np.float64) @ idm._UNIMODULAR_T
    span = c.max(axis=1) - c.min(axis=1) + 1
    best = np.lexsort((np.arange(len(c)), idm._UNIMODULAR_WEIGHT, span[:, 0] * span[:, 1]))[0]
    return c[best].astype(np.int64)


def _fill_ratio_reference(lat):
    """identify._fill_ratio as it was: every grid point tested against every hull edge."""
    lo, hi = lat.min(axis=0), lat.max(axis=0)
    if np.any(hi - lo < 1):
        return 0.0
    hull = cv2.convexHull(lat.astype(np.int32).reshape(-1, 1, 2), clockwise=False).reshape(-1, 2)
    if len(hull) < 3:
        return 0.0
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1).astype(np.float64)
    e0 = hull.astype(np.float64)
    e1 = np.roll(e0, -1, axis=0)
    cr = ((e1[:, 0] - e0[:, 0])[None] * (grid[:, 1:2] - e0[:, 1][None])
          - (e1[:, 1] - e0[:, 1])[None] * (grid[:, 0:1] - e0[:, 0][None]))
    inside = int(max(np.sum(np.all(cr >= -1e-9, axis=1)), np.sum(np.all(cr <= 1e-9, axis=1))))
    return len(lat) / max(inside, 1)


def test_grid_axes_and_fill_ratio_equal_the_full_scans():
    idm = __import__("sys").modules["vps_centroid.identify"]
    rng = np.random.default_rng(5)
    fills = []
    for t in range(1500):
        n = int(rng.integers(1, 120))
        lat = rng.integers(-10, 14, (n, 2))
        if t % 5 == 0:
            lat = np.stack([np.arange(n), 3 * np.arange(n) - 2], 1)        # collinear
        if t % 3 == 0:                                                       # a sheared grid with holes
            r, c = np.divmod(np.arange(int(rng.integers(3, 110))), int(rng.integers(2, 12)))
            lat = np.stack([c, r], 1) @ idm._UNIMODULAR[int(rng.integers(len(idm._UNIMODULAR)))].T
            lat = lat[rng.random(len(lat)) < 0.9] if len(lat) > 10 else lat
        assert np.array_equal(idm._grid_axes(lat), _grid_axes_reference(lat))
        fills.append(idm._fill_ratio(lat))
        assert fills[-1] == _fill_ratio_reference(lat)
    assert min(fills) == 0.0 and max(fills) == 1.0
