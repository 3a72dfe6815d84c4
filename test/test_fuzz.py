"""Seeded, bounded fuzz campaigns (bench/bench_fuzz.py, small): every outcome classified;
a traceback, a hang, a leak or a silently different result fails the test."""
import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location("bench_fuzz", Path(__file__).resolve().parents[1] / "bench" /
                                               "bench_fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)


def _no_failures(counts: dict):
    assert not any(counts.get(f, 0) for f in fuzz.FAILURES), counts


def test_target_files(tmp_path):
    res = fuzz.targets_campaign(80, seed=3, workdir=tmp_path)
    _no_failures(res["counts"])
    assert res["counts"].get("clean", 0) > 40


def test_image_files(tmp_path):
    res = fuzz.images_campaign(28, seed=3, workdir=tmp_path)
    _no_failures(res["counts"])


def test_recordings_through_pose_repeatability_report_gap(tmp_path):
    res = fuzz.recordings_campaign(14, heavy=2, seed=3, workdir=tmp_path, frames=8, log=lambda s: None)
    for cmd, counts in res["counts"].items():
        assert not any(counts.get(f, 0) for f in fuzz.FAILURES), (cmd, counts, res["examples"])


def test_a_one_pixel_checkerboard_is_not_called_uniform():
    """The levels come from a subsample (every 4th pixel of every 4th row at 640 x 480),
    which reads only one level of a 1-px checkerboard: the reason says so, and a truly
    uniform image is still called uniform."""
    import numpy as np

    from vps_centroid.extract import extract

    y, x = np.mgrid[:480, :640]
    board = (((x + y) % 2) * 255).astype(np.uint8)
    reason = extract(board).reason
    assert "uniform" not in reason and "0-255" in reason and "checkerboard" in reason
    assert extract(np.full((480, 640), 7, np.uint8)).reason == "image is uniform (every pixel 7)"


def test_an_error_line_after_a_progress_bar_is_a_clean_error():
    # tqdm's last redraw left without its \r: the bar and the ERROR share a line (seen in the
    # gap campaign: 11 of 50 "tracebacks" were this)
    err = "\rmeasure recording: 4frame [00:10,  2.52s/frame]ERROR: bad.mcap: damaged chunk 2 of 4\n\r   \r"
    assert fuzz._classify_cli(2, err, None) == "clean"
    assert fuzz._classify_cli(2, "Traceback (most recent call last):\n  x\nValueError: y\n", None) == "traceback"
