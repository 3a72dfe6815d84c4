"""Extraction against renderer truth, on real photos, and on bad input."""
import cv2
import numpy as np
import pytest

from vps_centroid.errors import InvalidImageError, ParameterError
from vps_centroid.extract import ExtractOptions, extract
from vps_centroid.image import image_from_buffer, to_gray
from vps_centroid.sim.render import render_discs


def matched(found, truth):
    """found (N, 2) reordered to the nearest truth points (each truth point once)."""
    d = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2)
    assert len(found) == len(truth)
    idx = d.argmin(axis=0)
    assert len(set(idx.tolist())) == len(truth)
    return found[idx]


def grid_centres(rng, n=6, pitch=60.0, origin=(70.0, 50.0)):
    r, c = np.divmod(np.arange(n * n), n)
    base = np.stack([origin[0] + c * pitch, origin[1] + r * pitch], axis=1)
    return base + rng.uniform(-0.5, 0.5, base.shape)


@pytest.mark.parametrize("dtype, fg, bg", [(np.uint8, 220, 30), (np.uint16, 56000, 7000)])
def test_weighted_centroids_match_truth_on_noiseless_renders(dtype, fg, bg):
    rng = np.random.default_rng(1)
    truth = grid_centres(rng)
    img = render_discs((400, 420), truth, 15.0, foreground=fg, background=bg, dtype=dtype)
    f = extract(img, estimator="weighted")
    assert len(f) == 36
    err = np.abs(matched(f.xy, truth) - truth)
    # 8-bit rounding of edge pixels is the only error left
    assert err.max() < (0.004 if dtype == np.uint8 else 0.0005)


def test_binary_error_is_the_quantization_error():
    rng = np.random.default_rng(2)
    truth = grid_centres(rng)
    img = render_discs((400, 420), truth, 15.0, foreground=255, background=0)
    f = extract(img, estimator="binary")
    assert len(f) == 36
    err = matched(f.xy, truth) - truth
    assert 0.01 < np.std(err[:, 0]) < 0.08       # Fig. 2 at R = 15: about 0.038 px
    assert np.abs(err).max() < 0.15
    # binary area is the thresholded pixel count, close to pi r^2
    np.testing.assert_allclose(f.area, np.pi * 225, rtol=0.03)


@pytest.mark.parametrize("estimator", ["binary", "weighted", "ellipse"])
@pytest.mark.parametrize("shift", [(0.25, 0.0), (0.0, -0.4), (1.3, 2.7)])
def test_shifting_a_disc_shifts_its_centroid_by_the_same_amount(estimator, shift):
    base = (40.0, 38.0)
    moved = (base[0] + shift[0], base[1] + shift[1])
    a = extract(render_discs((80, 80), [base], 12.0, dtype=np.float64).astype(np.uint16) * 200,
                estimator=estimator)
    b = extract(render_discs((80, 80), [moved], 12.0, dtype=np.float64).astype(np.uint16) * 200,
                estimator=estimator)
    tol = {"binary": 0.12, "weighted": 0.003, "ellipse": 0.03}[estimator]
    np.testing.assert_allclose(b.xy[0] - a.xy[0], shift, atol=tol)


def test_weighted_is_unbiased_under_gray_noise():
    rng = np.random.default_rng(3)
    truth = np.array([[50.3, 49.6]])
    clean = render_discs((100, 100), truth, 15.0, foreground=200, background=40, dtype=np.float64)
    errs = []
    for _ in range(60):
        noisy = np.clip(np.rint(clean + rng.normal(0, 2.0, clean.shape)), 0, 255).astype(np.uint8)
        errs.append(extract(noisy).xy[0] - truth[0])
    errs = np.array(errs)
    assert np.abs(errs.mean(axis=0)).max() < 0.01
    assert 0.001 < errs.std(axis=0).max() < 0.05


def test_dark_circles_on_a_light_plate():
    truth = np.array([[40.2, 41.7], [100.6, 40.1]])
    img = render_discs((90, 150), truth, 10.0, foreground=20, background=230)
    assert len(extract(img)) == 0 or extract(img).reason is None
    f = extract(img, polarity="dark")
    assert len(f) == 2 and f.polarity == "dark"
    np.testing.assert_allclose(matched(f.xy, truth), truth, atol=0.01)
    g = extract(img, polarity="auto")
    assert g.polarity == "dark" and len(g) == 2


@pytest.mark.parametrize("estimator", ["binary", "weighted", "ellipse"])
def test_dark_circles_on_a_white_card_lying_on_a_dark_floor(estimator):
    # the card is a hole in the floor's blob: its circles are components inside that hole,
    # and the floor blob (whose box covers every window) must not mask the card's plate
    truth = np.array([[50.3, 40.6], [110.8, 40.2], [50.1, 90.7], [110.4, 90.9]])
    card = render_discs((130, 160), truth, 9.0, foreground=20, background=230)
    img = np.full((170, 220), 60, np.uint8)
    img[20:150, 30:190] = card
    f = extract(img, polarity="dark", estimator=estimator)
    assert len(f) == 4
    tol = {"binary": 0.15, "weighted": 0.01, "ellipse": 0.03}[estimator]     # binary: quantization (Fig. 2)
    np.testing.assert_allclose(matched(f.xy, truth + [30, 20]), truth + [30, 20], atol=tol)


def test_filters_reject_squares_streaks_and_border_blobs():
    img = render_discs((120, 200), [(40.0, 60.0), (100.0, 60.0), (197.0, 60.0)], 12.0)
    img[20:45, 140:165] = 255            # a square
    img[90:94, 20:120] = 255             # a streak
    img[5:7, 5:7] = 255                  # a speck below the area limit
    f = extract(img)
    assert len(f) == 2                   # the disc cut by the right border is dropped too
    np.testing.assert_allclose(matched(f.xy, np.array([[40.0, 60.0], [100.0, 60.0]])),
                               [[40.0, 60.0], [100.0, 60.0]], atol=0.01)
    assert f.rejected["border"] == 1 and f.rejected["shape"] >= 1 and f.rejected["area"] >= 1


def test_neighbouring_blob_inside_the_window_is_masked_out():
    img = render_discs((80, 80), [(30.0, 40.0)], 10.0)
    img[38:42, 42:44] = 255              # a small blob 2 px from the disc's box: inside the window
    f = extract(img, min_area_px=30)
    assert len(f) == 1
    np.testing.assert_allclose(f.xy[0], [30.0, 40.0], atol=0.003)


@pytest.mark.parametrize("ratio", [1.0, 0.7, 0.5, 0.4])
def test_tilted_circles_pass_the_shape_filter(ratio):
    yy, xx = np.mgrid[:120, :160]
    img = np.zeros((120, 160), np.uint8)
    for cx, a in ((45, 25), (120, 12)):
        img[((xx - cx) / a) ** 2 + ((yy - 60) / (a * ratio)) ** 2 <= 1] = 200
    assert len(extract(img)) == 2


def test_colour_images_are_converted():
    gray = render_discs((60, 60), [(30.4, 29.2)], 10.0, foreground=200, background=20)
    rgb = np.dstack([gray, gray, gray])
    a = extract(rgb)
    b = extract(to_gray(rgb, encoding="rgb8"))
    np.testing.assert_allclose(a.xy, b.xy)
    np.testing.assert_allclose(a.xy[0], [30.4, 29.2], atol=0.005)


@pytest.mark.parametrize("bad, message", [
    (np.zeros((0, 10), np.uint8), "empty"),
    (np.zeros((4, 4, 4, 2), np.uint8), "2-D"),
    (np.zeros((10, 10, 4), np.uint8), r"\(H, W, 3\)"),
    (np.zeros((10, 10), np.int32), "dtype int32"),
    (np.zeros((10, 10), np.float64), "dtype float64"),
    (np.full((10, 10), np.nan), "NaN"),
    (None, "None"),
    ("not an image", "not a numeric|dtype"),
])
def test_bad_arrays_are_refused_with_the_reason(bad, message):
    with pytest.raises(InvalidImageError, match=message):
        extract(bad)


@pytest.mark.parametrize("value", [0, 255])
def test_uniform_images_give_an_empty_result_with_a_reason(value):
    f = extract(np.full((48, 64), value, np.uint8))
    assert len(f) == 0 and "uniform" in f.reason


def test_low_contrast_image_gives_an_empty_result():
    rng = np.random.default_rng(0)
    f = extract(rng.integers(100, 104, (48, 64)).astype(np.uint8))
    assert len(f) == 0 and "contrast" in f.reason


def test_buffer_too_short_for_its_size():
    with pytest.raises(InvalidImageError, match="too short"):
        image_from_buffer(bytes(100), width=20, height=10, encoding="mono8")
    with pytest.raises(InvalidImageError, match="unknown encoding"):
        image_from_buffer(bytes(200), width=20, height=10, encoding="yuv422")
    with pytest.raises(InvalidImageError, match="step"):
        image_from_buffer(bytes(200), width=20, height=10, encoding="mono8", step=10)
    img = image_from_buffer(np.arange(200, dtype=np.uint16).astype(">u2").tobytes(), width=10, height=10,
                            encoding="mono16", is_bigendian=True)
    assert img.dtype == np.uint16 and img[1, 2] == 12


@pytest.mark.parametrize("kwargs, message", [
    ({"estimator": "centre"}, "estimator"),
    ({"polarity": "grey"}, "polarity"),
    ({"threshold": -3}, "threshold"),
    ({"threshold": "otsu"}, "threshold"),
    ({"min_area_px": 50, "max_area_px": 10}, "area limits"),
    ({"min_circularity": 2}, "min_circularity"),
    ({"max_ellipse_deviation": -0.1}, "max_ellipse_deviation"),
])
def test_bad_options_are_refused(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        ExtractOptions(**kwargs)


def test_real_photos_exactly_80_dark_circles(boofcv_images):
    """BoofCV's photos: 10 x 8 dark circles, with a clip, screws, text and shadows."""
    for path in boofcv_images:
        img = cv2.imread(str(path))
        for estimator in ("binary", "weighted", "ellipse"):
            f = extract(img, polarity="dark", estimator=estimator)
            assert len(f) == 80, (path.name, estimator, f.rejected)
            # circles of radius 9-15 px (a few at the near edge larger): areas 250-1700 px^2
            assert 150 < np.median(f.area) < 1700


@pytest.mark.parametrize("polarity", ["bright", "dark"])
def test_plane_background_removes_the_bias_of_an_illumination_gradient(polarity):
    rng = np.random.default_rng(5)
    truth = np.array([50.3, 49.6])
    fg, bg = (200.0, 40.0) if polarity == "bright" else (40.0, 200.0)
    clean = render_discs((100, 100), [truth], 15.0, foreground=fg, background=bg, dtype=np.float64)
    xx = np.arange(100)[None, :] - 50.0
    light = 1.0 + 0.004 * xx                   # illumination rising 0.4 % per px to the right
    lit = clean * light if polarity == "dark" else clean + 0.5 * xx
    errs = {"level": [], "plane": []}
    for _ in range(30):
        img = np.clip(np.rint(lit + rng.normal(0, 1.0, lit.shape)), 0, 255).astype(np.uint8)
        for mode in errs:
            errs[mode].append(extract(img, polarity=polarity, background=mode).xy[0] - truth)
    level, plane = np.mean(errs["level"], axis=0), np.mean(errs["plane"], axis=0)
    assert abs(level[0]) > 0.1                 # a constant background is fooled by the gradient
    assert np.abs(plane).max() < 0.01


def test_real_photos_estimators_agree_with_the_plane_background(boofcv_images):
    """On the real photos (uneven room light, shadows) weighted with the flat-fielded plane
    background agrees with the threshold-based estimators to ~0.1 px."""
    img = cv2.imread(str(boofcv_images[5]))
    e = extract(img, polarity="dark", estimator="ellipse")
    w = extract(img, polarity="dark", estimator="weighted")             # auto: plane for dark
    lv = extract(img, polarity="dark", estimator="weighted", background="level")
    def rms(a, b):
        d = np.linalg.norm(a.xy[:, None] - b.xy[None], axis=2)
        return float(np.sqrt(((a.xy - b.xy[d.argmin(axis=1)]) ** 2).sum(axis=1).mean()))
    assert rms(w, e) < 0.15                    # measured 0.114
    assert rms(lv, e) > 0.5                    # measured 0.81


def test_close_neighbours_at_steep_tilt_keep_their_windows_apart():
    """r = 10 px circles at 60 deg tilt are 1.7 px apart: a 3 px window margin would take
    in the neighbour's edge; the margin shrinks to 2 px there (was 0.11 px off, now 0.004)."""
    from vps_centroid.geometry import Pose
    from vps_centroid.sim.scene import camera_for_radius, render_target
    from vps_centroid.target import load_target
    target = load_target()
    cam = camera_for_radius(10, target)
    frame = render_target(cam, target, Pose.facing(0.5, tilt_deg=60, tilt_axis=(1, 0.3, 0)))
    f = extract(frame.image)
    assert len(f) == 36
    truth = frame.area_centroids_px        # the weighted estimator measures the area centroid
    assert np.abs(matched(f.xy, truth) - truth).max() < 0.006
