"""The tracker (vps_centroid.track) gives extract's result on every frame it tracks.

Tracked frames run extract's own measurement code on the same pixels with the same
threshold and windows, so the centroids are bit-identical (no tolerance is needed: the
arithmetic is the same sequence of operations on the same numbers).
"""
import numpy as np
import pytest

from vps_centroid.extract import ESTIMATORS, ExtractOptions, extract
from vps_centroid.identify import identify, reidentify
from vps_centroid.sim.render import render_discs
from vps_centroid.target import Target
from vps_centroid.track import FeatureTracker, TrackOptions

SHAPE = (480, 640)
GRID = np.array([[150.0 + 48 * c, 100.0 + 48 * r] for r in range(6) for c in range(6)])
RADIUS = 13.0


def _frames(kind: str, n: int = 24, polarity: str = "bright", seed: int = 0):
    """(images, visible masks) of a 6 x 6 grid: still, moving (0.8 px/frame and a slow roll)
    or partly hidden (an occluder over column 2 on frames 8-11)."""
    rng = np.random.default_rng(seed)
    fg, bg = (210.0, 40.0) if polarity == "bright" else (40.0, 200.0)
    out = []
    for i in range(n):
        xy = GRID.copy()
        if kind == "moving":
            a = np.radians(0.3 * i)
            c = GRID.mean(axis=0)
            rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            xy = (GRID - c) @ rot.T + c + [0.8 * i, 0.45 * i]
        img = render_discs(SHAPE, xy, RADIUS, foreground=fg, background=bg, dtype=np.float64)
        if kind == "hidden" and 8 <= i < 12:
            img[:, 228:266] = bg                       # a card over the third column
        img = np.clip(np.rint(img + rng.normal(0, 2.0, img.shape)), 0, 255).astype(np.uint8)
        out.append(img)
    return out


def _same(a, b):
    assert len(a) == len(b)
    assert np.array_equal(a.xy, b.xy) and np.array_equal(a.area, b.area)
    assert np.array_equal(a.bbox, b.bbox)


@pytest.mark.parametrize("spread", [True, False])
@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize("kind", ["still", "moving", "hidden"])
def test_tracked_frames_equal_full_extraction(estimator, kind, spread):
    opts = ExtractOptions(estimator=estimator)
    tr = FeatureTracker(opts, TrackOptions(full_every=6, spread=spread))
    frames = _frames(kind)
    lagged = 0
    for i, img in enumerate(frames):
        got = tr.update(img)
        full = extract(img, opts)
        if len(got) != len(full):
            # the card is gone: the hidden column is back in the image but not yet searched for
            # (the next full search, at most full_every frames on, finds it); the circles
            # tracked are extract's
            assert kind == "hidden" and 12 <= i < 8 + 6 and not tr.last_full and not spread
            assert len(got) == 30 and len(full) == 36
            lagged += 1
            common = [int(np.argmin(np.hypot(*(full.xy - p).T))) for p in got.xy]
            assert np.array_equal(full.xy[common], got.xy)
            continue
        _same(got, full)
        if kind == "hidden" and i == 8:
            assert tr.last_full and tr.last_reason.startswith("lost")   # circles vanished: a full search
        if kind == "hidden" and i == 12 and spread:
            # the card is gone: this frame's strip of the safety net sees the returning column
            assert tr.last_full and tr.last_reason.startswith("new blob in view"), tr.last_reason
    assert tr.tracked_frames >= 16                     # most frames were tracked, not searched
    if spread:
        # no frame paid for a periodic full search: only the first, the lost and the new-blob frames
        assert tr.full_searches == {"still": 1, "moving": 1, "hidden": 3}[kind]
    if kind == "hidden":
        # spread: none lagged (the strip finds the column at once); periodic: frames 12, 13
        # tracked, 14's full search finds all 36
        assert lagged == (0 if spread else 2)
        assert len(tr.update(frames[-1])) == 36


def test_dark_circles_plane_background_tracked():
    opts = ExtractOptions(estimator="weighted", polarity="dark")          # background 'auto' -> plane
    tr = FeatureTracker(opts, TrackOptions(full_every=100))
    for img in _frames("moving", 12, "dark", seed=3):
        _same(tr.update(img), extract(img, opts))
    assert tr.tracked_frames == 11


def test_a_circle_moving_beyond_its_window_forces_a_full_search():
    opts = ExtractOptions()
    tr = FeatureTracker(opts, TrackOptions(full_every=100, motion_px=2))
    a = render_discs(SHAPE, GRID, RADIUS, foreground=200, background=30)
    b = render_discs(SHAPE, GRID + [9.0, 0.0], RADIUS, foreground=200, background=30)   # a jump of 9 px
    tr.update(a)
    got = tr.update(b)
    assert tr.last_full and tr.last_reason.startswith("lost")
    _same(got, extract(b, opts))


def test_uneven_light_is_never_tracked():
    # a dark floor over the left third: extract cuts those circles at their own levels
    img = render_discs(SHAPE, GRID, RADIUS, foreground=220, background=120, dtype=np.float64)
    img[:, :250] *= 0.35
    img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    tr = FeatureTracker(ExtractOptions())
    f = tr.update(img)
    assert f.local_levels.any()
    _same(tr.update(img), extract(img))
    assert tr.tracked_frames == 0


def test_light_changing_while_tracked_is_seen_by_the_sweep():
    # tracking holds; then a shadow falls over the left third: extract would now cut those
    # circles at their own levels. The spread safety net checks full_every frames' worth of
    # the circles' levels; within full_every frames a full search runs and tracking stops
    frames = _frames("still", 20)
    for i in range(6, 20):
        shaded = frames[i].astype(np.float64)
        shaded[:, :250] *= 0.7
        frames[i] = np.clip(np.rint(shaded), 0, 255).astype(np.uint8)
    tr = FeatureTracker(ExtractOptions(), TrackOptions(full_every=6))
    seen = None
    for i, img in enumerate(frames):
        got = tr.update(img)
        if i >= 6 and tr.last_full and seen is None:
            seen = i
            assert tr.last_reason.startswith("light changed"), tr.last_reason
        if seen is not None:
            full = extract(img)
            assert full.local_levels.any()
            _same(got, full)
    assert seen is not None and seen < 6 + 6
    assert tr.full_searches == 1 + (20 - seen)       # from then on every frame is searched (not trackable)


@pytest.mark.parametrize("spread", [True, False])
def test_full_every_one_searches_every_frame(spread):
    tr = FeatureTracker(ExtractOptions(), TrackOptions(full_every=1, spread=spread))
    for img in _frames("moving", 4):
        _same(tr.update(img), extract(img))
        assert tr.last_full
    assert tr.full_searches == 4 and tr.tracked_frames == 0


def test_options_are_validated():
    with pytest.raises(Exception, match="full_every"):
        TrackOptions(full_every=0)
    with pytest.raises(Exception, match="spread"):
        TrackOptions(spread="yes")


def test_reidentify_keeps_the_labelling_identify_gives():
    target = Target(6, 6, 0.025, 0.0055, "bright")
    prev = None
    carried = 0
    for img in _frames("moving", 16):
        f = extract(img)
        full = identify(f, target, image_size=SHAPE[::-1], previous=prev)
        fast = reidentify(f, prev) if prev is not None else None
        if fast is not None:
            carried += 1
            assert np.array_equal(fast.ids, full.ids) and np.array_equal(fast.feature_index, full.feature_index)
            assert fast.spacing_px == pytest.approx(full.spacing_px, rel=1e-12)
        prev = full
    assert carried == 15
    # a blob gone: the labelling is not carried over
    f = extract(_frames("hidden", 9)[8])
    assert reidentify(f, prev) is None


def test_tracking_gives_the_poses_of_a_full_search_every_frame():
    """Tracked features + carried labelling + PnP warm start against full extract + identify
    + cold PnP on every frame: the same ids, and poses equal to within the pose loop's own
    stopping rule (PoseOptions.tolerance_m / tolerance_rad: the tilt-correction iteration
    stops when a step moves the pose less than that, so two starts may end that far apart)."""
    from vps_centroid.pose import PoseOptions, PoseTracker
    from vps_centroid.sim import Scene, Simulator
    from vps_centroid.sim.presets import preset_effects

    scene = Scene.stationary(radius_px=15.0)
    frames = [f.image for f in Simulator(scene, preset_effects("camera_sync"), seed=2).run(20)]
    po = PoseOptions()
    ft = FeatureTracker(ExtractOptions(), TrackOptions(full_every=30))
    fast = PoseTracker(scene.target, scene.camera, po, reidentify_every=30)
    slow = PoseTracker(scene.target, scene.camera, po, reidentify_every=1)
    for img in frames:
        a = fast.process(ft.update(img)).estimate
        b = slow.process(extract(img)).estimate
        assert a and b and np.array_equal(a.ids, b.ids)
        assert np.linalg.norm(a.pose.translation_m - b.pose.translation_m) <= 2 * po.tolerance_m
        assert a.pose.angle_to(b.pose) <= 2 * po.tolerance_rad
    assert ft.tracked_frames == 19


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_mono16_frames_tracked_equal_full_extraction(estimator):
    rng = np.random.default_rng(4)
    opts = ExtractOptions(estimator=estimator)
    tr = FeatureTracker(opts, TrackOptions(full_every=100))
    for i in range(8):
        img = render_discs(SHAPE, GRID + [0.5 * i, 0.3 * i], RADIUS, foreground=50000, background=8000,
                           dtype=np.float64)
        img = np.clip(np.rint(img + rng.normal(0, 300, img.shape)), 0, 65535).astype(np.uint16)
        got, full = tr.update(img), extract(img, opts)
        assert len(full) == 36
        _same(got, full)
    assert tr.tracked_frames == 7
