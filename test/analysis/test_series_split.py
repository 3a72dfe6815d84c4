"""The offline re-extraction split over processes (series_from_recording(workers=N)) gives
the serial table bit for bit: each span's first frame is a full search, the tracker's blobs
are extract's on every frame, and the blobs are matched to features in one place, in frame
order (so the ids and the matching agree too). That holds however the children start
(fork when this process runs one thread, spawn beside a running thread) and however the
spans fall to the processes; a failed child leaves the serial path to read the file."""
import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from analysis_samples import write_discs

import vps_analysis.series as series
from vps_analysis.bag import open_bag
from vps_analysis.series import _split_spans, _start_method, series_from_recording
from vps_centroid.target import Target

TARGET = Target(6, 6, 0.025, 0.0055, "bright")


def _same(a, b):
    assert np.array_equal(a.ids, b.ids) and np.array_equal(a.stamps_ns, b.stamps_ns)
    for k in ("x", "y", "area"):
        assert np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True), k
    assert a.frames_without_features == b.frames_without_features and a.warnings == b.warnings


@pytest.fixture(autouse=True)
def _small_spans(monkeypatch):
    monkeypatch.setattr(series, "MIN_SPAN_CHUNKS", 2)              # many spans in a small file


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """48 frames of a random walk (tracked and re-anchored) with three frames without the
    target, a frame or two a chunk (so a dozen spans or more for 2 processes)."""
    rng = np.random.default_rng(4)
    shifts = np.cumsum(rng.normal(0, 0.4, (48, 2)), axis=0)
    shifts[8:11] = 400.0
    p = tmp_path_factory.mktemp("split") / "walk.mcap"
    write_discs(p, shifts, noise=1.0, chunk_size=1 << 16)
    return p


_FORKED = """
import json, sys, threading
import numpy as np
import vps_analysis.series as series
from vps_analysis.series import _start_method, series_from_recording
from vps_centroid.target import Target
series.MIN_SPAN_CHUNKS = 2
target = Target(6, 6, 0.025, 0.0055, "bright")
path, estimator = sys.argv[1], sys.argv[2]
method = _start_method()               # before any tracking: one thread
split = series_from_recording(path, estimator=estimator, target=target, progress=False, workers=2)
serial = series_from_recording(path, estimator=estimator, target=target, progress=False)
same = all(np.array_equal(getattr(split, k), getattr(serial, k), equal_nan=True) for k in ("x", "y", "area"))
same = same and np.array_equal(split.ids, serial.ids) and np.array_equal(split.stamps_ns, serial.stamps_ns)
same = same and split.warnings == serial.warnings
print(json.dumps({"method": method, "same": bool(same), "anchors": [serial.anchors, split.anchors],
                  "threads_after": threading.active_count()}))
"""


@pytest.mark.parametrize("estimator", ["binary", "weighted"])
def test_split_table_equals_serial_with_fork(walk, estimator):
    """In a fresh process (one thread, as a command line starts): the children are forked."""
    spans = _split_spans(open_bag(walk), 2)
    assert spans is not None and len(spans) >= 4
    out = subprocess.run([sys.executable, "-c", _FORKED, str(walk), estimator], capture_output=True, text=True,
                         check=True, timeout=600)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["method"] == "fork"
    assert r["same"]
    assert r["anchors"][1] > r["anchors"][0]      # each span's first frame is a full search: the split ran


def test_split_table_equals_serial_here(walk):
    """In this process (fork or spawn, whichever the threads that earlier tests left allow),
    with the target's ids and the blank frames."""
    serial = series_from_recording(walk, estimator="binary", target=TARGET, progress=False)
    split = series_from_recording(walk, estimator="binary", target=TARGET, progress=False, workers=2)
    assert serial.x.shape == (48, 36) and np.isnan(serial.x[8:11]).all()
    assert np.isfinite(serial.x[:8]).all() and np.isfinite(serial.x[11:]).all()
    assert sorted(serial.ids.tolist()) == list(range(36))
    _same(serial, split)
    assert split.anchors > serial.anchors


def test_split_beside_a_running_thread_uses_spawn_and_gives_the_serial_table(walk):
    stop = threading.Event()
    th = threading.Thread(target=stop.wait, daemon=True)
    th.start()
    try:
        assert _start_method() == "spawn"
        split = series_from_recording(walk, estimator="binary", target=TARGET, progress=False, workers=3)
    finally:
        stop.set()
        th.join()
    serial = series_from_recording(walk, estimator="binary", target=TARGET, progress=False)
    _same(serial, split)
    assert split.anchors > serial.anchors


def test_a_failed_child_leaves_the_file_to_the_serial_path(walk, monkeypatch):
    monkeypatch.setattr(series, "_start_method", lambda: "fork")   # the patch below must reach the child
    parent = os.getpid()
    real = series._chunk_features

    def fails_in_children(*a, **k):
        if os.getpid() != parent:
            raise OSError("disk gone")
        return real(*a, **k)

    monkeypatch.setattr(series, "_chunk_features", fails_in_children)  # fork: the child has it too
    serial = series_from_recording(walk, estimator="binary", target=TARGET, progress=False)
    split = series_from_recording(walk, estimator="binary", target=TARGET, progress=False, workers=2)
    _same(serial, split)
    assert split.anchors == serial.anchors                         # read serially, once


def test_spans_cover_the_file_once_in_order(walk):
    bag = open_bag(walk)
    spans = _split_spans(bag, 2)
    assert spans[0][0] is None and spans[-1][1] is None
    assert all(a[1] == b[0] for a, b in zip(spans[:-1], spans[1:]))
    logs = [[fr.log_time_ns for fr in bag.images(start_ns=a, stop_ns=b)] for a, b in spans]
    assert all(len(x) >= 2 for x in logs)                          # at least two chunks a span
    assert sum(logs, []) == [fr.log_time_ns for fr in bag.images()]


def test_spans_have_at_least_min_span_chunks(walk, monkeypatch):
    monkeypatch.setattr(series, "MIN_SPAN_CHUNKS", 10)
    assert len(_split_spans(open_bag(walk), 2)) == 4               # 48 chunks // 10, at least 2 (workers)
    monkeypatch.setattr(series, "MIN_SPAN_CHUNKS", 64)
    assert len(_split_spans(open_bag(walk), 2)) == 2


def test_unsplittable_recordings_are_read_serially(tmp_path):
    p = tmp_path / "one_chunk.mcap"
    write_discs(p, np.zeros((3, 2)), chunk_size=1 << 24)           # one chunk: nothing to split
    assert _split_spans(open_bag(p), 2) is None
    serial = series_from_recording(p, estimator="binary", progress=False)
    _same(serial, series_from_recording(p, estimator="binary", progress=False, workers=2))
