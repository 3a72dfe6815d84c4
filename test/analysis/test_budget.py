import json

import cv2
import numpy as np
import pytest

from vps_analysis.budget import (
    PhaseMap,
    dithered_std,
    eq3,
    move_budget,
    moves_from_positions,
    paper_budget,
    plateaus,
    pose_budget,
    quantization_phase_map,
    table1_stats,
)
from vps_analysis.cli import main
from vps_centroid.geometry import Pose
from vps_centroid.sim.scene import camera_for_radius
from vps_centroid.target import load_target


def test_section_3_3_arithmetic_is_reproduced():
    pb = paper_budget()
    assert pb.predicted_px == pytest.approx(0.03528, abs=5e-6)
    assert pb.measured_px == pytest.approx(0.0406407, abs=1e-5)
    assert pb.difference_px == pytest.approx(0.0053607, abs=1e-5)
    # the difference is within the standard error of a 9-point mean (about 0.006)
    assert pb.se_px == pytest.approx(0.0058, abs=3e-4)
    assert not pb.significant and pb.p_value > 0.3
    assert eq3(0.03, 0.04) == pytest.approx(0.05)


def test_table1_columns_differ():
    assert table1_stats().column_anova_p < 0.01


@pytest.fixture(scope="module")
def map_r20():
    return quantization_phase_map(20.0, "binary")


def test_phase_map_matches_fig2_at_r20(map_r20):
    assert map_r20.sigma_q_x == pytest.approx(0.033835, rel=0.03)


def test_move_quantization_is_about_1_65_sigma_q(map_r20):
    mb = move_budget(map_r20, step_px=0.64, sigma_j_px=0.01, sigma_j1_px=0.0187)
    assert mb.ratio == pytest.approx(1.65, abs=0.05)
    assert mb.sigma_q_move_px == pytest.approx(0.056, abs=0.002)
    assert mb.predicted_move_px == pytest.approx(np.hypot(mb.sigma_q_move_px, np.sqrt(2) * 0.01))
    assert mb.overstatement > 1.0 and mb.sigma_q_dithered_px < mb.sigma_q_px


def test_dithering_is_gaussian_smoothing_of_the_error_map():
    n = 50
    ph = np.arange(n) / n
    e = np.tile(0.01 * np.sin(2 * np.pi * 3 * ph), (n, 1))  # 3 cycles per pixel in x
    pm = PhaseMap(20.0, "binary", 1 / n, e, e.T)
    for s in (0.0, 0.02, 0.05):
        expect = 0.01 / np.sqrt(2) * np.exp(-2 * (np.pi * 3 * s) ** 2)
        assert dithered_std(pm, s) == pytest.approx(expect, rel=1e-9)


def test_pose_budget_matches_monte_carlo():
    tgt = load_target(None)
    cam = camera_for_radius(20.0, tgt, distance_m=0.5)
    pose = Pose.facing(0.5)
    sig, tol = 0.05, 0.006 * 0.0254
    pb = pose_budget(sig, target=tgt, camera=cam, pose=pose, tolerance_m=tol)
    rng = np.random.default_rng(0)
    pts = tgt.points()
    K = cam.K
    ts = []
    for _ in range(400):
        img = cam.project(pose.apply(pts)) + rng.normal(0, sig, (len(pts), 2))
        obj = pts.copy()
        obj[:, :2] += rng.uniform(-tol, tol, (len(pts), 2))
        ok, rv, tv = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        ts.append(tv.ravel())
    mc = np.std(ts, axis=0)
    assert np.allclose(pb.position_std_m, mc, rtol=0.15)
    assert pb.position_std_tolerance_only_m[2] > pb.position_std_centroid_only_m[2]


def test_plateaus_and_table1_style_moves():
    rng = np.random.default_rng(2)
    steps = np.repeat(np.arange(10) * 0.64, 60)
    x = steps[:, None] + rng.normal(0, 0.01, (600, 4)) + np.array([0, 0.01, 0.02, 0.03])
    pl = plateaus(x.mean(axis=1), min_jump_px=0.16)
    assert len(pl) == 10 and pl[0] == (2, 58)
    pos = np.array([x[a:b].mean(axis=0) for a, b in pl])
    mv = moves_from_positions(pos)
    assert np.allclose(mv["mean_move_px"], 0.64, atol=0.01)
    assert mv["mean_std_px"] == pytest.approx(np.sqrt(2) * 0.01 / np.sqrt(56), rel=0.4)


def test_budget_command_json(tmp_path):
    out = tmp_path / "b.json"
    assert main(["budget", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["paper"]["predicted_px"] == pytest.approx(0.03528, abs=1e-5)
    assert d["moves"]["ratio"] == pytest.approx(1.65, abs=0.05)
    assert d["pose"]["n_features"] == 36


def test_budget_stage_recording_moves_table1_style(tmp_path):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from analysis_samples import write_discs

    rng = np.random.default_rng(4)
    steps = np.repeat(np.arange(6) * 0.64, 10)
    shifts = np.c_[steps + rng.normal(0, 0.01, steps.size), rng.normal(0, 0.01, steps.size)]
    p = tmp_path / "stage.mcap"
    write_discs(p, shifts, images=True)
    out = tmp_path / "b.json"
    assert main(["budget", "--stage", str(p), "--estimator-recording", "binary", "--average", "6",
                 "--json", str(out)]) == 0
    st = json.loads(out.read_text())["measured"]["stage"]
    assert st["positions"] == 6
    assert np.mean(st["mean_move_px"]) == pytest.approx(0.64, abs=0.03)
    assert 0 < st["mean_std_px"] < 0.2


def test_budget_measures_sigma_j_from_a_stationary_recording(tmp_path):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from analysis_samples import write_discs

    p = tmp_path / "still.mcap"
    write_discs(p, np.random.default_rng(8).normal(0, 0.02, (500, 2)), centroids=True, images=False)
    out = tmp_path / "b.json"
    assert main(["budget", "--recording", str(p), "--average", "50", "--json", str(out)]) == 0
    st = json.loads(out.read_text())["measured"]["stationary"]
    assert st["sigma_1_px"] == pytest.approx(0.02, rel=0.1)
    assert st["sigma_j_px"] == pytest.approx(0.02 / np.sqrt(50), rel=0.35)


def test_budget_uses_the_recordings_measured_radius_and_says_units(tmp_path, capsys):
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from analysis_samples import RADIUS, write_discs

    p = tmp_path / "still.mcap"
    write_discs(p, np.random.default_rng(8).normal(0, 0.02, (120, 2)), centroids=True, images=False)
    out = tmp_path / "b.json"
    assert main(["budget", "--recording", str(p), "--average", "10", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["radius_px"] == pytest.approx(RADIUS) and "measured" in d["radius_source"]
    text = capsys.readouterr().out
    assert f"This recording (R = {RADIUS:.1f} px: measured" in text
    assert "R = 20 px: section 3.3's, the radius of Table 1's circles" in text    # Table 1 stays at 20 px
    assert "±0.006 in = ±0.152 mm" in text and "in uniform" not in text
    assert "sqrt((0.01 px)^2 + (0.033835 px)^2)" in text
    # the pose budget uses the recording's radius: smaller circles, larger sigma_q
    ref = tmp_path / "r.json"
    assert main(["budget", "--json", str(ref)]) == 0
    r = json.loads(ref.read_text())
    assert r["radius_px"] == 20.0 and "no recording" in r["radius_source"]
    assert d["pose"]["sigma_px"] > r["pose"]["sigma_px"]
