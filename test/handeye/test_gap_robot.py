"""`gap` on a simulated robot's wrist-camera recording (issue 16: "gap still works on such
recordings"): the target moves from station to station, so the moving-target diagnosis runs,
with its baseline rendered as finely as the recording (vps_analysis/gap/moving.py,
BASELINE_SUPERSAMPLE). Before that, a clean recording came back "unexplained"."""
import json
import math
import sys
from pathlib import Path

import pytest

from vps_analysis.cli import main as cli
from vps_analysis.robot_recording import write_robot_recording
from vps_centroid.sim.effects import GrayNoise, LensDistortion
from vps_centroid.sim.robot import program_motion
from vps_centroid.target import load_target

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
from bench_verify import CAMERA  # noqa: E402

pytestmark = pytest.mark.slow


def _gap(tmp_path, name, effects):
    program = program_motion("calibration", joint_offset_rad=[0, 0, math.radians(0.05), 0, 0, 0],
                             repeat_sigma_m=2e-6, seed=0)
    rec = tmp_path / f"{name}.mcap"
    write_robot_recording(rec, program, CAMERA, load_target(), frames_per_station=2,
                          effects=[GrayNoise(sigma_gray=1.0), *effects], seed=0)
    assert cli(["gap", str(rec), "--replicas", "3", "--json", str(rec.with_suffix(".json"))]) == 0
    return json.loads(rec.with_suffix(".json").read_text())


def test_gap_on_a_clean_robot_recording_finds_no_gap(tmp_path):
    out = _gap(tmp_path, "clean", [])
    assert out["verdict"] == "no gap", out


def test_gap_on_a_robot_recording_names_an_unmodelled_lens(tmp_path):
    out = _gap(tmp_path, "lens", [LensDistortion(k1=0.05)])
    assert out["verdict"] == "explained" and [e["name"] for e in out["effects"]] == ["lens_distortion"], out
    (lens,) = out["effects"]
    # measured: k1 0.0502, held-out gap 1.1e5 -> 0.06 (floor 0.44)
    assert lens["params"]["k1"] == pytest.approx(0.05, rel=0.05)
    assert lens["heldout_gap_after"] < out["floor"] < lens["heldout_gap_before"]
