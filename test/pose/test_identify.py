"""Identification: ids of projected grids survive permutation, missing circles, spurious
blobs, partial views, strong foreshortening and large roll; failures carry a reason."""
import numpy as np
import pytest

from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.identify import identify
from vps_centroid.target import Target

BOOF = Target(rows=8, cols=10, pitch_m=0.025, radius_m=0.0075, polarity="dark")
SQUARE = Target(rows=6, cols=6, pitch_m=0.025, radius_m=0.0094)
CAM = CameraModel(640, 480, 530.0, 530.0, 319.5, 239.5, (-0.27, 0.1, 0.0, 0.0, 0.0))


def project(target, pose, cam=CAM):
    return cam.project(pose.apply(target.points()))


@pytest.mark.parametrize("tilt_deg", [0, 30, 55])
def test_shuffled_full_view_gets_row_major_ids(tilt_deg):
    px = project(BOOF, Pose.facing(0.5, tilt_deg=tilt_deg, tilt_axis=(1, 1, 0)))
    perm = np.random.default_rng(1).permutation(len(px))
    res = identify(px[perm], BOOF, image_size=(640, 480))
    assert res and len(res) == 80
    assert np.array_equal(perm[res.feature_index], res.ids)
    assert np.allclose(res.image_xy, px[res.ids])


def test_sixty_degree_foreshortening_uses_grid_axes_not_diagonals():
    cam = CameraModel(1280, 960, 1064.0, 1064.0, 639.5, 479.5)
    px = project(SQUARE, Pose.facing(0.5, tilt_deg=60, tilt_axis=(1, 0.3, 0), offset_m=(0.03, 0.02)), cam)
    res = identify(px, SQUARE, image_size=(1280, 960))
    assert len(res) == 36 and np.array_equal(res.feature_index, res.ids)


@pytest.mark.parametrize("tilt_deg", [0, 25])
def test_partial_view_sixty_percent_placed_by_image_border(tilt_deg):
    px = project(BOOF, Pose.facing(0.5, tilt_deg=tilt_deg, tilt_axis=(0, 1, 0)))
    keep = px[:, 0] < 0.55 * 640            # right 40 % of the target is outside the image
    w = int(0.55 * 640)
    res = identify(px[keep], BOOF, image_size=(w, 480))
    assert 0.55 <= keep.mean() <= 0.65 and len(res) == keep.sum()
    assert res.resolved_by in ("border", "convention")
    assert np.array_equal(np.nonzero(keep)[0][res.feature_index], res.ids)


@pytest.mark.parametrize("tilt_deg", [0, 30])
def test_partial_view_without_image_size_or_previous_is_refused_not_guessed(tilt_deg):
    px = project(BOOF, Pose.facing(0.5, tilt_deg=tilt_deg, tilt_axis=(1, 1, 0)))
    keep = px[:, 0] < 0.55 * 640
    res = identify(px[keep], BOOF)
    assert not res and "ambiguous" in res.reason and len(res.ids) == 0


def test_partial_view_tracked_from_previous_frame():
    px = project(BOOF, Pose.facing(0.5))
    full = identify(px, BOOF, image_size=(640, 480))
    moved = px + [2.0, 1.0]
    keep = moved[:, 0] > 250                  # left part gone, no image size given
    res = identify(moved[keep], BOOF, previous=full)
    assert res.resolved_by == "previous"
    assert np.array_equal(np.nonzero(keep)[0][res.feature_index], res.ids)


def test_spurious_blobs_and_missing_circles():
    px = project(BOOF, Pose.facing(0.5, tilt_deg=20))
    step = px[1] - px[0]
    drop = [5, 33, 47]
    keep = np.setdiff1d(np.arange(80), drop)
    spurious = np.array([px[9] + step * 1.1 + [0, 5],          # beyond the last column
                         (px[22] + px[33]) / 2,                 # in the middle of a cell
                         [20.0, 20.0]])
    pts = np.vstack([px[keep], spurious])
    res = identify(pts, BOOF, image_size=(640, 480))
    assert len(res) == 77 and res.unmatched == 3
    assert np.array_equal(keep[res.feature_index], res.ids)


def test_spurious_blob_rejected_by_area():
    px = project(BOOF, Pose.facing(0.5))
    step = px[1] - px[0]
    pts = np.vstack([px, px[19] + step])                        # on the lattice, one column too many
    areas = np.r_[np.full(80, 300.0), 20.0]                     # ... but far too small
    res = identify(pts, BOOF, areas=areas, image_size=(640, 480))
    assert len(res) == 80 and 80 not in res.feature_index


@pytest.mark.parametrize("roll_deg", [0, 30, 170, -100])
def test_roll_resolved_by_previous_frame(roll_deg):
    base = Pose.facing(0.5)
    prev = identify(project(SQUARE, base), SQUARE, image_size=(640, 480))
    ids_prev = prev.ids.copy()
    # roll in small steps, tracking: ids follow the circles whatever the convention says
    ident = prev
    for a in np.linspace(0, roll_deg, 40)[1:]:
        pose = Pose(rotation_about((0, 0, 1), np.deg2rad(a)), base.translation_m)
        ident = identify(project(SQUARE, pose), SQUARE, image_size=(640, 480), previous=ident)
        assert len(ident) == 36
    assert np.array_equal(ident.feature_index, ids_prev)


def test_square_grid_convention_row0_at_top():
    pose = Pose(rotation_about((0, 0, 1), np.deg2rad(170)), np.array([0, 0, 0.5]))
    res = identify(project(SQUARE, pose), SQUARE, image_size=(640, 480))
    assert res.resolved_by == "convention"
    y = res.xy_of([0, 5, 30])
    assert y[0, 1] < y[2, 1] and y[0, 0] < y[1, 0]              # id 0 top-left, id 5 to its right


@pytest.mark.parametrize("pts, words", [
    (np.zeros((3, 2)), "only 3 features"),
    (np.array([[0.0, 0], [10, 0], [20, 0], [30, 0], [40, 0]]), "do not form a grid"),
])
def test_bad_input_gives_reason(pts, words):
    res = identify(pts, BOOF)
    assert not res and words in res.reason and len(res.ids) == 0


def test_random_clutter_never_gives_a_large_grid():
    rng = np.random.default_rng(0)
    sizes = [len(identify(rng.uniform(0, 600, (30, 2)), BOOF)) for _ in range(50)]
    assert max(sizes) < 12 and np.mean(sizes) < 6


def test_real_boofcv_photos_all_80_identified(boofcv_images):
    import cv2

    from vps_centroid.extract import extract
    for path in boofcv_images:
        feats = extract(cv2.imread(str(path)), polarity="dark")
        res = identify(feats, BOOF, image_size=(640, 480))
        assert len(res) == 80, path
        # row 0 at the top, column 0 at the left (the photos are roughly front-on)
        xy = res.xy_of([0, 9, 70])
        assert xy[0, 0] < xy[1, 0] and xy[0, 1] < xy[2, 1]


def test_rendered_partial_view_with_spurious_bright_blob():
    from vps_centroid.extract import extract
    from vps_centroid.sim.render import render_discs
    from vps_centroid.sim.scene import camera_for_radius, render_target
    cam = camera_for_radius(12, SQUARE)
    # a third of the target beyond the right border: column 4 cut by it, column 5 outside
    pitch_px = SQUARE.pitch_m * cam.fx / 0.5
    shift_m = (cam.width - cam.cx - 1.5 * pitch_px) * 0.5 / cam.fx
    pose = Pose.facing(0.5, tilt_deg=15, tilt_axis=(1, 0, 0), offset_m=(shift_m, 0.0))
    frame = render_target(cam, SQUARE, pose)
    img = frame.image.copy()
    blob = render_discs(img.shape, [(60.0, 60.0)], 7.0, foreground=220, background=0)
    img = np.maximum(img, blob.astype(img.dtype))              # a bright reflection, smaller than a circle
    feats = extract(img)
    res = identify(feats, SQUARE, image_size=(cam.width, cam.height))
    seen = np.nonzero(frame.visible)[0]
    assert len(seen) == 24
    assert np.array_equal(res.ids, seen)
    assert np.allclose(res.image_xy, frame.area_centroids_px[seen], atol=0.05)
    assert res.unmatched >= 1


def dice_like(vignette=0.65):
    """A rendered DICe-like plate: 9 x 12 bright dots on a dark plate, three hollow marker
    dots (donuts), and vignetting darkening the corners to 1 - ``vignette`` of the centre."""
    from vps_centroid.sim.render import render_discs
    from vps_centroid.target import Marker
    markers = (Marker(2, 2, None, 0.5), Marker(2, 8, None, 0.5), Marker(6, 2, None, 0.5))
    t = Target(9, 12, 4.0, 1.2, markers=markers)             # units: 10 px
    rng = np.random.default_rng(4)
    rc = t.grid_rc()
    centres = np.stack([80.0 + 40.0 * rc[:, 1], 80.0 + 40.0 * rc[:, 0]], axis=1) + rng.uniform(-0.5, 0.5, (t.count, 2))
    cov = render_discs((480, 640), centres, 12.0, foreground=1.0, background=0.0, dtype=np.float64)
    holes = render_discs((480, 640), centres[t.marker_ids], 5.0, foreground=1.0, background=0.0, dtype=np.float64)
    yy, xx = np.mgrid[:480, :640]
    v = 1.0 - vignette * ((xx - 320.0) ** 2 + (yy - 240.0) ** 2) / (320.0 ** 2 + 240.0 ** 2)
    img = np.clip(np.rint((20.0 + 210.0 * (cov - holes)) * v), 0, 255).astype(np.uint8)
    return img, t, centres


def test_dice_like_donut_markers_are_never_features_and_vignetting_loses_no_dot():
    from vps_centroid.extract import extract
    img, t, truth = dice_like()
    f = extract(img)
    assert f.hollow.sum() == 3                               # the three donuts, flagged
    ident = identify(f, t, image_size=(640, 480))
    assert ident and len(ident) == 105 and ident.markers == 3   # every solid dot, no donut
    assert not set(ident.ids.tolist()) & set(t.marker_ids.tolist())
    assert not np.any(f.hollow[ident.feature_index])
    err = np.linalg.norm(ident.image_xy - truth[ident.ids], axis=1)
    # vignetting tilts each dot's own level: its intensity centroid moves towards the image
    # centre (measured 0.18 px at most, in the corners); each id is on its own dot
    assert err.max() < 0.25
    # the whole-image midway level (about 125) would lose the darkened corner dots
    g = extract(img, threshold=125.0)
    assert len(g) < 105


def test_markers_fix_the_labelling_of_a_rolled_view():
    # a 180-degree roll of a 9 x 12 grid: without markers the convention picks row 0 at the
    # top of the image (the wrong ids); the donuts give the right ones
    from vps_centroid.extract import extract
    img, t, truth = dice_like(vignette=0.0)
    rolled = np.ascontiguousarray(img[::-1, ::-1])
    truth_r = np.array([639.0, 479.0]) - truth
    ident = identify(extract(rolled), t, image_size=(640, 480))
    assert ident and len(ident) == 105
    np.testing.assert_allclose(ident.image_xy, truth_r[ident.ids], atol=0.01)
    plain = Target(9, 12, 4.0, 1.2)
    other = identify(extract(rolled), plain, image_size=(640, 480))
    assert other.resolved_by == "convention"
    assert np.linalg.norm(other.xy_of([0])[0] - truth_r[0]) > 100
