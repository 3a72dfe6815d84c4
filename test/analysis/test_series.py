import numpy as np
import pytest
from analysis_samples import CENTRES, PERIOD_NS, image, write_discs

from vps_analysis.series import series_from_images, series_from_recording
from vps_centroid.errors import RecordingError
from vps_centroid.extract import extract
from vps_centroid.target import Target


class _F:
    def __init__(self, t, img):
        self.stamp_ns, self.image = t, img


def _truth_cols(fs):
    """Index of the sample's CENTRES for each series column (by the first frame)."""
    d = np.hypot(fs.x[0][:, None] - CENTRES[None, :, 0], fs.y[0][:, None] - CENTRES[None, :, 1])
    return d.argmin(axis=1)


@pytest.mark.parametrize("estimator", ["binary", "weighted", "ellipse"])
def test_tracked_extraction_equals_full_extraction(estimator):
    rng = np.random.default_rng(0)
    shifts = rng.normal(0, 0.3, (25, 2))
    frames = [_F(i * PERIOD_NS, image(s, rng=rng, noise=1.0)) for i, s in enumerate(shifts)]
    fs = series_from_images(frames, estimator=estimator)
    assert fs.anchors < 5
    ex = series_from_images(frames, estimator=estimator, exact=True)
    assert ex.anchors == 25
    # the same estimator on the same pixels: only summation order differs (eps x 1e3 px ~ 2e-13 px);
    # fitEllipse works in float32 (eps32 x 300 px = 4e-5 px, its fit conditions it better: 1e-5)
    tol = 1e-5 if estimator == "ellipse" else 1e-9
    assert np.allclose(fs.x, ex.x, atol=tol) and np.allclose(fs.y, ex.y, atol=tol)
    direct = extract(frames[7].image, estimator=estimator)
    k = np.argmin(np.hypot(*(direct.xy - [fs.x[7, 3], fs.y[7, 3]]).T))
    assert direct.xy[k, 0] == pytest.approx(fs.x[7, 3], abs=tol)


def test_series_follow_the_true_shifts():
    shifts = np.cumsum(np.full((30, 2), 0.25), axis=0)  # 7.5 px of travel: tracked, re-anchored
    fs = series_from_images([_F(i, image(s)) for i, s in enumerate(shifts)], estimator="weighted")
    cols = _truth_cols(fs)
    truth_x = CENTRES[cols, 0][None, :] + shifts[:, :1] - shifts[0, 0]
    assert np.abs(fs.x - truth_x - (fs.x[0] - truth_x[0])).max() < 0.01


def test_identification_gives_row_major_ids():
    target = Target(6, 6, 0.025, 0.0055, "bright")
    fs = series_from_images([_F(0, image((0, 0))), _F(1, image((0.1, 0)))], target=target)
    assert sorted(fs.ids.tolist()) == list(range(36))
    row0 = fs.ids < 6
    assert np.all(fs.y[0, row0] < 40)


def test_recording_images_and_centroids_topics(tmp_path):
    p = tmp_path / "r.mcap"
    shifts = np.random.default_rng(1).normal(0, 0.1, (20, 2))
    write_discs(p, shifts, centroids=True)
    c = series_from_recording(p, progress=False)  # auto: the centroids topic
    assert c.source.startswith("centroids") and c.x.shape == (20, 36)
    assert c.x[:, 5] == pytest.approx(CENTRES[5, 0] + shifts[:, 0])
    im = series_from_recording(p, estimator="weighted", progress=False)
    assert im.source.startswith("images") and im.estimator == "weighted"
    cols = _truth_cols(im)
    assert np.abs(im.x - (CENTRES[cols, 0][None] + shifts[:, :1])).max() < 0.01
    assert np.all(np.diff(im.stamps_ns) == PERIOD_NS)


def test_dropped_frames_become_missing_slots(tmp_path):
    p = tmp_path / "gap.mcap"
    st = 10**9 + np.delete(np.arange(30), [10, 11, 12]) * PERIOD_NS
    write_discs(p, np.zeros((27, 2)), stamps_ns=st, centroids=True, images=False)
    fs = series_from_recording(p, progress=False)
    tb, x, _y, _a = fs.regular()
    assert tb.n_slots == 30 and tb.n_dropped == 3
    assert np.isnan(x[10:13]).all() and np.isfinite(x[13]).all()


def test_no_expected_topic_is_a_clear_error(tmp_path):
    p = tmp_path / "c.mcap"
    write_discs(p, np.zeros((3, 2)), centroids=True, images=False)
    with pytest.raises(RecordingError, match="no sensor_msgs/msg/Image topic"):
        series_from_recording(p, source="images", progress=False)
    with pytest.raises(RecordingError, match="does not exist"):
        series_from_recording(tmp_path / "missing.mcap")


def test_truncated_recording_gives_the_frames_before_the_cut(tmp_path):
    p = tmp_path / "t.mcap"
    write_discs(p, np.zeros((60, 2)), centroids=True, images=False, chunk_size=4096)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    fs = series_from_recording(cut, progress=False)
    assert fs.truncated and 0 < fs.n_frames < 60
    assert "truncated" in fs.warnings[0]


def test_blank_frames_before_the_target_appear():
    blank = np.full((240, 320), 30, np.uint8)
    fs = series_from_images([_F(0, blank), _F(1, image((0, 0))), _F(2, image((0.2, 0)))])
    assert fs.x.shape == (3, 36) and np.isnan(fs.x[0]).all() and fs.frames_without_features == 1
    with pytest.raises(RecordingError, match="no circles"):
        series_from_images([_F(0, blank)])
