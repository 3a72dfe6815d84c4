"""The offline re-extraction split over processes (series_from_recording(workers=2)) gives
the serial table bit for bit: each part's first frame is a full search, the tracker's blobs
are extract's on every frame, and the blobs are matched to features in one place, in frame
order (so the ids and the matching agree too)."""
import numpy as np
import pytest
from analysis_samples import write_discs

from vps_analysis.bag import open_bag
from vps_analysis.series import _split_spans, series_from_recording
from vps_centroid.target import Target


def _same(a, b):
    assert np.array_equal(a.ids, b.ids) and np.array_equal(a.stamps_ns, b.stamps_ns)
    for k in ("x", "y", "area"):
        assert np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True), k
    assert a.frames_without_features == b.frames_without_features and a.warnings == b.warnings


@pytest.mark.parametrize("estimator", ["binary", "weighted"])
def test_split_table_equals_serial(tmp_path, estimator):
    rng = np.random.default_rng(4)
    shifts = np.cumsum(rng.normal(0, 0.4, (48, 2)), axis=0)       # a random walk: tracked and re-anchored
    shifts[8:11] = 400.0                                            # three frames without the target
    p = tmp_path / "walk.mcap"
    write_discs(p, shifts, noise=1.0, chunk_size=1 << 19)
    spans = _split_spans(open_bag(p), 2)
    assert spans is not None and len(spans) == 2
    target = Target(6, 6, 0.025, 0.0055, "bright")
    serial = series_from_recording(p, estimator=estimator, target=target, progress=False)
    split = series_from_recording(p, estimator=estimator, target=target, progress=False, workers=2)
    assert serial.x.shape == (48, 36) and np.isnan(serial.x[8:11]).all()
    assert np.isfinite(serial.x[:8]).all() and np.isfinite(serial.x[11:]).all()
    assert sorted(serial.ids.tolist()) == list(range(36))
    _same(serial, split)
    assert split.anchors == serial.anchors + 1                     # the second part's first frame


def test_unsplittable_recordings_are_read_serially(tmp_path):
    p = tmp_path / "one_chunk.mcap"
    write_discs(p, np.zeros((3, 2)), chunk_size=1 << 24)           # one chunk: nothing to split
    assert _split_spans(open_bag(p), 2) is None
    serial = series_from_recording(p, estimator="binary", progress=False)
    _same(serial, series_from_recording(p, estimator="binary", progress=False, workers=2))
