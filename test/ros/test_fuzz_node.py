"""The node's input fuzz campaign of bench/bench_fuzz.py, small: garbage Image messages,
random discs and noise interleaved with valid frames, stamps that jump."""
import importlib.util
import os
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
_spec = importlib.util.spec_from_file_location("bench_fuzz", Path(__file__).resolve().parents[2] / "bench" /
                                               "bench_fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)


def test_node_input():
    os.environ.setdefault("ROS_DOMAIN_ID", "29")
    res = fuzz.node_campaign(120, seed=3, every_valid=10, log=lambda s: None)
    assert res["counts"].get("traceback", 0) == 0 and res["counts"].get("silent", 0) == 0, res
    assert res["valid_frames_different"] == 0, res
    assert res["frames_missing_stamps"] == "0", res          # wrapping and backward stamps are jumps
