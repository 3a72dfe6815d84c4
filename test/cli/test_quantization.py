"""Section 3.1 / Fig. 2 reproduced by our extractor on our renderer."""
import json

import numpy as np
import pytest

from vps_analysis.cli import main
from vps_analysis.quantization import PAPER_STD_R20, loglog_slope, quantization_study


@pytest.fixture(scope="module")
def sweep():
    return quantization_study(np.arange(2, 51), estimators=("binary", "weighted"))


def test_binary_std_at_r20_is_the_papers(sweep):
    sx, sy = sweep.at("binary", 20)
    assert sx == pytest.approx(PAPER_STD_R20, rel=0.05)      # ours: 0.0325
    assert sy == pytest.approx(sx, rel=1e-9)                 # x and y are symmetric: the same sums transposed


def test_binary_curve_falls_as_r_to_the_minus_half(sweep):
    slope = loglog_slope(sweep.radius_px, sweep.std_x["binary"])
    assert -0.55 < slope < -0.45                              # ours: -0.503


def test_binary_curve_is_jagged_near_r20():
    q = quantization_study([19.8, 20.0, 20.2], estimators=("binary",))
    np.testing.assert_allclose(q.std_x["binary"], [0.029, 0.0325, 0.039], atol=0.0015)


def test_weighted_is_30x_better_than_binary(sweep):
    w, _ = sweep.at("weighted", 20)
    b, _ = sweep.at("binary", 20)
    assert w <= 0.001
    assert b / w >= 30


def test_exact_render_mode_agrees_for_binary():
    q = quantization_study([20.0], estimators=("binary",), render="exact")
    assert q.at("binary", 20)[0] == pytest.approx(0.0325, abs=0.001)


def test_cli_writes_the_documented_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / "q.json", tmp_path / "fig2.png"
    assert main(["quantization", "--radii", "5:20:5", "--json", str(out), "--plot", str(png), "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert data["radius"] == [5.0, 10.0, 15.0, 20.0]
    assert set(data["estimators"]) == {"binary", "weighted", "ellipse"}
    assert len(data["estimators"]["binary"]["std_x"]) == 4
    assert png.stat().st_size > 10_000
    text = capsys.readouterr().out
    assert "0.033835" in text and "threshold at half coverage" in text


@pytest.mark.parametrize("argv, message", [
    (["quantization", "--radii", "50:2"], "--radii"),
    (["quantization", "--radii", "0.1,2"], "radii must be"),
    (["quantization", "--step", "0.3"], "step must divide"),
    (["quantization", "--estimators", "centre"], "estimator"),
])
def test_cli_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv + ["--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ERROR:") and message in err[0]
