"""The full search's vectorised steps equal the per-blob (per-contour, per-tile) forms they
replaced, bit for bit: the re-cut of each candidate at its own levels, the tiles'
histograms and the colour-to-luma conversion.

The references below are the earlier one-by-one implementations, kept here only as the
definition the vectorised code must reproduce (the speed work of issue 14 must not move a
single centroid)."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from vps_centroid.extract import (
    ExtractOptions,
    _candidates,
    _cut,
    _histogram,
    _levels_from_histogram,
    _outer_contours,
    _recut,
    _tile_levels,
    _tile_threshold,
)
from vps_centroid.image import _gray_from_colour
from vps_centroid.sim.render import render_discs

REPO = Path(__file__).resolve().parents[2]
RCT = REPO / "data" / "robot_cal_tools" / "test_set_10x10" / "images"


def recut_reference(gray, binary, contours, keep, rects, bright, tmap, levels):
    """The re-cut one candidate at a time, painting image-sized maps (the earlier code)."""
    h, w = gray.shape
    out = binary.copy()
    tpix = np.full((h, w), float(tmap)) if np.ndim(tmap) == 0 else tmap.astype(np.float64)
    same = 0.1 * abs(levels.foreground - levels.background)
    bgpix = np.full((h, w), np.nan)
    fgpix = np.full((h, w), np.nan)
    pad = 6
    k3, k5, k7 = (np.ones((n, n), np.uint8) for n in (3, 5, 7))
    for n in keep:
        x, y, bw, bh = (int(v) for v in rects[n])
        x0, y0, x1, y1 = max(x - pad, 0), max(y - pad, 0), min(x + bw + pad, w), min(y + bh + pad, h)
        sub = gray[y0:y1, x0:x1]
        own = np.zeros(sub.shape, np.uint8)
        cv2.drawContours(own, [contours[n]], -1, 1, thickness=-1, offset=(-x0, -y0))
        inner = cv2.erode(own, k3)
        if inner.sum() < 3:
            inner = own
        others = cv2.dilate(((binary[y0:y1, x0:x1] > 0) & (own == 0)).view(np.uint8), k3)
        ring = (cv2.dilate(own, k5) == 0) & (others == 0)
        if ring.sum() < 8:
            continue
        bg = float(np.median(sub[ring]))
        fg = float(np.median(sub[inner > 0]))
        t = 0.5 * (bg + fg)
        local = abs(bg - levels.background) > same or abs(fg - levels.foreground) > same
        if not local:
            t = levels.threshold
        region = (cv2.dilate(own, k7) > 0) & (others == 0)
        cut = (sub >= t) if bright else (sub <= t)
        out[y0:y1, x0:x1][region] = np.where(cut[region], 255, 0)
        tpix[y0:y1, x0:x1][region] = t
        if local:
            bgpix[y0:y1, x0:x1][region] = bg
            fgpix[y0:y1, x0:x1][region] = fg
    return out, tpix, bgpix, fgpix


def vignetted_grid(dtype=np.uint8, close=False):
    """Discs on a plate darkened towards the corners (levels differ by tile), some cut by
    the image border, and (``close``) neighbours 3 px apart whose re-cut windows overlap."""
    rng = np.random.default_rng(5)
    pitch = 27.0 if close else 48.0
    r, c = np.divmod(np.arange(12 * 14), 14)
    centres = np.stack([-6 + c * pitch, -4 + r * pitch], axis=1) + rng.uniform(-0.5, 0.5, (len(r), 2))
    scale = 257 if dtype == np.uint16 else 1
    img = render_discs((300, 340), centres, 11.0, foreground=40 * scale, background=225 * scale, dtype=dtype)
    h, w = img.shape
    yy, xx = np.mgrid[:h, :w]
    vig = 1 - 0.6 * ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    return np.clip(np.rint(img * vig), 0, 255 * scale).astype(dtype)


def recut_inputs(gray, polarity, reject_border=True):
    opts = ExtractOptions(polarity=polarity, reject_border=reject_border)
    levels = _levels_from_histogram(*_histogram(gray), polarity)
    tmap = _tile_threshold(gray, polarity, levels, opts.min_contrast * (1 if gray.dtype == np.uint8 else 257))
    binary = _cut(gray, tmap, polarity == "bright")
    contours, _ = _outer_contours(binary)
    h, w = gray.shape
    keep, rects, _ = _candidates(contours, w, h, opts, None)
    return gray, binary, contours, keep, rects, polarity == "bright", tmap, levels


def assert_recut_equal(args):
    gray, binary, contours, keep, rects = args[:5]
    out, t_view, bg_view, fg_view = _recut(*args)
    ref_out, ref_t, ref_bg, ref_fg = recut_reference(*args)
    assert np.array_equal(out, ref_out)
    # the maps are read where _measure reads them (each contour's first point of the re-cut
    # image), and here at every pixel of the image too
    h, w = gray.shape
    ys, xs = np.divmod(np.arange(h * w), w)
    for view, ref in ((t_view, ref_t), (bg_view, ref_bg), (fg_view, ref_fg)):
        assert np.array_equal(view[ys, xs], ref.ravel(), equal_nan=True)
    return len(keep)


@pytest.mark.parametrize("name", ["0", "5", "14"])
def test_recut_equals_the_per_blob_recut_on_real_photos(name):
    gray = cv2.imread(str(RCT / f"{name}.png"), cv2.IMREAD_GRAYSCALE)
    assert assert_recut_equal(recut_inputs(gray, "dark")) >= 100          # the 99 dots and the marker at least


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("close", [False, True])
@pytest.mark.parametrize("reject_border", [True, False])
def test_recut_equals_the_per_blob_recut_on_vignetted_renders(dtype, close, reject_border):
    gray = vignetted_grid(dtype, close)
    args = recut_inputs(gray, "dark", reject_border)
    assert assert_recut_equal(args) > 30
    bg = assert_recut_equal(recut_inputs(255 * (1 + 256 * (dtype == np.uint16)) - gray, "bright", reject_border))
    assert bg > 30


def test_recut_with_nothing_to_recut():
    gray = vignetted_grid()
    args = list(recut_inputs(gray, "dark"))
    args[3] = []
    assert_recut_equal(tuple(args))


@pytest.mark.parametrize("shape", [(480, 640), (301, 437)])
def test_tile_histograms_equal_one_histogram_per_tile(shape):
    rng = np.random.default_rng(3)
    gray = rng.integers(0, 256, shape).astype(np.uint8)
    ys, xs, bg, fg, thr = _tile_levels(gray, "bright")
    ny, nx = len(ys) - 1, len(xs) - 1
    for i in range(ny):
        for j in range(nx):
            hist = cv2.calcHist([gray[ys[i]:ys[i + 1], xs[j]:xs[j + 1]]], [0], None, [256], [0, 256]).ravel()
            lv = _levels_from_histogram(hist, 1.0, "bright")
            assert (bg[i, j], fg[i, j], thr[i, j]) == (lv.background, lv.foreground, lv.threshold)


@pytest.mark.parametrize("encoding", ["bgr8", "rgb8"])
def test_colour_to_luma_equals_the_interleaved_float32_formula(encoding):
    rng = np.random.default_rng(4)
    colours = rng.integers(0, 256, (1024, 1024, 3)).astype(np.uint8)
    edge = np.array(np.meshgrid(*[[0, 1, 127, 128, 254, 255]] * 3)).reshape(3, -1).T.astype(np.uint8)
    colours[0, : len(edge)] = edge
    weights = (0.299, 0.587, 0.114) if encoding == "rgb8" else (0.114, 0.587, 0.299)
    f = colours.astype(np.float32)
    ref = np.clip(np.rint(f[..., 0] * weights[0] + f[..., 1] * weights[1] + f[..., 2] * weights[2]),
                  0, 255).astype(np.uint8)
    assert np.array_equal(_gray_from_colour(colours, encoding), ref)
