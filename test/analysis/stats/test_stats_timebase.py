import numpy as np
import pytest

from vps_analysis.stats import regularize, timebase_from_stamps
from vps_centroid.errors import RecordingError

P = int(1e9 / 15)


def test_gaps_are_detected_and_kept_as_missing_slots():
    st = np.arange(100) * P
    st = np.delete(st, [40, 41, 42, 70])
    tb = timebase_from_stamps(st + 5 * 10**9)
    assert tb.n_slots == 100 and tb.n_dropped == 4
    assert [g.missing_frames for g in tb.gaps] == [3, 1]
    assert tb.gaps[0].start_s == pytest.approx(39 / 15)
    reg = regularize(np.arange(96.0), tb)
    assert np.isnan(reg[40:43]).all() and reg[43] == 40 and np.isfinite(reg).sum() == 96
    assert any("dropped" in w for w in tb.warnings)


def test_non_monotonic_stamps_are_sorted_and_reported():
    st = np.arange(20) * P
    st[[5, 6]] = st[[6, 5]]
    tb = timebase_from_stamps(st)
    assert tb.n_nonmonotonic == 1 and tb.n_dropped == 0
    reg = regularize(np.arange(20.0), tb)
    assert reg[5] == 6 and reg[6] == 5
    assert "backwards" in tb.warnings[0]


def test_duplicates_dropped_and_single_frame_ok():
    st = np.array([0, P, P, 2 * P])
    tb = timebase_from_stamps(st)
    assert tb.n_frames == 3 and tb.n_duplicates == 1
    one = timebase_from_stamps([123])
    assert one.n_slots == 1 and "single frame" in one.warnings[0]


def test_no_time_base_raises_clearly():
    with pytest.raises(RecordingError, match="no frames"):
        timebase_from_stamps([])
    with pytest.raises(RecordingError, match="same stamp"):
        timebase_from_stamps([7, 7, 7])
