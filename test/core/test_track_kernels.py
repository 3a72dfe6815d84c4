"""The tracker's compiled kernels (vps_centroid._track_kernels) give the OpenCV/numpy path's numbers.

Both are exact computations on whole numbers (pixel counts, integer outline points; the
levels' float32/float64 operations in numpy's order), so they must agree to the bit: the
tests compare with ``==`` / ``np.array_equal``, no tolerance.
"""
import cv2
import numpy as np
import pytest

from vps_centroid import _kernels, _track_kernels
from vps_centroid.extract import ExtractOptions, _histogram, _levels_from_histogram
from vps_centroid.track import _window_blobs, _window_blobs_cv


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_frame_levels_equal_extracts_histogram_levels(dtype):
    rng = np.random.default_rng(3)
    top = np.iinfo(dtype).max
    checked = 0
    # sizes on both sides of _histogram's subsampling steps (40,000 and 160,000 pixels)
    for h, w in ((30, 40), (200, 200), (201, 200), (400, 400), (401, 400), (480, 640)):
        for trial in range(12):
            kind = trial % 4
            if kind == 0:       # two levels and noise: the usual frame
                lo, hi = sorted(rng.integers(0, top, 2))
                img = np.where(rng.random((h, w)) < rng.uniform(0.05, 0.5), hi, lo).astype(np.float64)
                img = np.clip(np.rint(img + rng.normal(0, rng.uniform(0.5, 3) * (top / 255), img.shape)), 0, top)
            elif kind == 1:     # anything
                img = rng.integers(0, top + 1, (h, w))
            elif kind == 2:     # two gray levels only
                img = np.where(rng.random((h, w)) < 0.3, rng.integers(0, top + 1), rng.integers(0, top + 1))
            else:               # a few levels, ties between histogram peaks likely
                img = rng.choice(rng.integers(0, top + 1, 4), (h, w))
            img = img.astype(dtype)
            for polarity in ("bright", "dark"):
                want = _levels_from_histogram(*_histogram(img), polarity)
                ok, bg, fg, thr = _track_kernels.frame_levels(img, polarity == "bright")
                if want is None:
                    assert not ok
                    continue
                assert ok and (bg, fg, thr) == (want.background, want.foreground, want.threshold)
                checked += 1
    # a single gray level: no levels
    assert not _track_kernels.frame_levels(np.full((50, 50), 7, dtype), True)[0]
    assert checked > 100


def _windows_case(rng, dtype, bright):
    """k windows of random blobs (spurs, corners, holes, several blobs, blobs on the edge),
    with overlapping cores, on an image of type ``dtype``."""
    k = int(rng.integers(1, 6))
    hh, ww = int(rng.integers(5, 24)), int(rng.integers(5, 24))
    gap = int(rng.integers(-3, 6))                       # windows may overlap
    hgt, wid = hh + 12, 8 + k * (ww + max(gap, 0)) + 8 + ww
    top = np.iinfo(dtype).max
    lo, hi = (int(0.15 * top), int(0.8 * top)) if bright else (int(0.8 * top), int(0.15 * top))
    g = np.full((hgt, wid), lo, dtype)
    x0 = np.array([6 + n * (ww + gap) for n in range(k)], np.int64)
    y0 = np.full(k, 6, np.int64)
    dens = rng.uniform(0.3, 0.95)
    for n in range(k):
        blob = rng.random((hh - 2, ww - 2)) < dens
        if rng.random() < 0.6:                            # a smooth blob rather than speckle
            blob = cv2.GaussianBlur(blob.astype(np.float32), (0, 0), rng.uniform(0.7, 2.0)) > 0.5
        win = g[y0[n] + 1:y0[n] + hh - 1, x0[n] + 1:x0[n] + ww - 1]
        win[blob] = hi
        if rng.random() < 0.1:
            g[y0[n], x0[n] + 2] = hi                      # on the window's edge
    core = np.stack([x0 + 2, y0 + 2, x0 + ww - 2, y0 + hh - 2], axis=1).astype(np.int64)
    tv = (lo + hi) // 2
    return g, x0, y0, hh, ww, tv, core


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("polarity", ["bright", "dark"])
def test_window_blobs_kernel_equals_findcontours(dtype, polarity):
    """The kernel's outcome (why a circle is lost, or each blob's box, roundness and outline
    point for point) is the OpenCV path's, on random windows; blobs with holes go to OpenCV."""
    rng = np.random.default_rng(11)
    bright = polarity == "bright"
    outcomes = {"lost": 0, "hole": 0, "found": 0}
    for opts in (ExtractOptions(min_area_px=1, max_area_px=1e9, min_circularity=0.0), ExtractOptions()):
        for _ in range(700):
            g, x0, y0, hh, ww, tv, core = _windows_case(rng, dtype, bright)
            pts = np.empty((len(x0) * 8 * (hh + ww), 2), np.int32)
            got = _window_blobs(g, x0, y0, hh, ww, tv, bright, core, opts, pts)
            want = _window_blobs_cv(g, x0, y0, hh, ww, tv, bright, core, opts)
            if got is None:                               # a hole: OpenCV measures it
                binary = _kernels.cut_windows(g, x0, y0, hh, ww, tv, bright, core)
                hier = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)[1]
                assert (hier[0, :, 3] >= 0).any()
                outcomes["hole"] += 1
            elif isinstance(want, str):
                assert got == want
                outcomes["lost"] += 1
            else:
                img, holes, rects, roundish = got
                assert not (want[1] > 0).any() and not holes.any()
                assert np.array_equal(rects, want[2]) and roundish == want[3]
                assert len(img) == len(want[0]) == len(x0)
                for i in range(len(x0)):
                    assert img[i].dtype == want[0][i].dtype and np.array_equal(img[i], want[0][i])
                outcomes["found"] += 1
    # every branch was taken often
    assert min(outcomes.values()) > 50, outcomes


def test_window_blobs_overflow_and_out_of_range_level_take_the_opencv_path():
    rng = np.random.default_rng(5)
    opts = ExtractOptions(min_area_px=1, max_area_px=1e9, min_circularity=0.0)
    for _ in range(50):
        g, x0, y0, hh, ww, tv, core = _windows_case(rng, np.uint8, True)
        want = _window_blobs_cv(g, x0, y0, hh, ww, tv, True, core, opts)
        if not isinstance(want, str) and not (want[1] > 0).any():
            break
    assert _window_blobs(g, x0, y0, hh, ww, tv, True, core, opts, np.empty((3, 2), np.int32)) is None
    assert _window_blobs(g, x0, y0, hh, ww, 256, True, core, opts, np.empty((999, 2), np.int32)) is None
    assert _window_blobs(g, x0, y0, hh, ww, -1, False, core, opts, np.empty((999, 2), np.int32)) is None


def test_window_placement_and_following_equal_the_numpy_expressions():
    """place_windows / follow against the numpy code they replace, on centres at whole and
    half pixels (np.rint's halves to even) and random ones."""
    rng = np.random.default_rng(2)
    for trial in range(300):
        k = int(rng.integers(1, 40))
        pred = rng.uniform(0, 300, (k, 2))
        if trial % 3 == 0:
            pred = np.round(pred * 2) / 2                    # halves
        hh, ww = (int(v) for v in rng.integers(5, 60, 2))
        half = rng.uniform(2, 20, 2)
        if trial % 4 == 0:
            half = np.round(half * 2) / 2
        x0, y0, core, inside = _track_kernels.place_windows(pred, hh, ww, float(half[0]), float(half[1]), 320, 310)
        assert np.array_equal(x0, np.rint(pred[:, 0] - 0.5 * (ww - 1)).astype(np.int64))
        assert np.array_equal(y0, np.rint(pred[:, 1] - 0.5 * (hh - 1)).astype(np.int64))
        want = np.concatenate([np.floor(pred - half), np.ceil(pred + half) + 1], axis=1).astype(np.int64)
        assert np.array_equal(core, want)
        out = (x0 < 1).any() or (y0 < 1).any() or (x0 + ww > 319).any() or (y0 + hh > 309).any()
        assert inside == (not out)
        bbox = np.concatenate([rng.integers(0, 300, (k, 2)), rng.integers(1, 40, (k, 2))], axis=1)
        centre = rng.uniform(0, 300, (k, 2))
        new_c, vel = _track_kernels.follow(bbox, x0, y0, hh, ww, centre)
        nc = bbox[:, :2] + 0.5 * (bbox[:, 2:] - 1)
        j = np.argmin(np.abs(nc[:, None, 0] - (x0[None, :] + 0.5 * (ww - 1)))
                      + np.abs(nc[:, None, 1] - (y0[None, :] + 0.5 * (hh - 1))), axis=1)
        assert np.array_equal(new_c, nc) and np.array_equal(vel, nc - centre[j])


def test_the_per_frame_median_equals_numpys():
    from vps_centroid.consistency import _median_finite

    rng = np.random.default_rng(4)
    for n in range(1, 90):
        for _ in range(40):
            v = rng.normal(size=n) * 10 ** rng.uniform(-6, 6)
            if n > 3 and rng.random() < 0.3:
                v[: n // 2] = v[-1]                             # ties
            assert _median_finite(v) == float(np.median(v))
