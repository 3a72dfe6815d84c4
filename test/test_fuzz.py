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
