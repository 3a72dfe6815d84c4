import json

import numpy as np
import pytest

from vps_analysis.cli import main
from vps_analysis.stats.area import area_trend
from vps_centroid.errors import ParameterError


def test_area_trend_slopes_are_exact_on_power_laws():
    r = np.array([28.0, 42, 56, 70, 84])
    t = area_trend(r, 0.1 * r ** -0.5, 0.02 * r ** -0.1)
    assert t.slope_x == pytest.approx(-0.5) and t.slope_y == pytest.approx(-0.1)
    assert t.slope_x_se == pytest.approx(0, abs=1e-9)
    with pytest.raises(ParameterError, match="distinct radii"):
        area_trend([20, 20], [0.1, 0.1], [0.1, 0.1])


def test_area_simulated_x_falls_with_radius(tmp_path):
    out = tmp_path / "a.json"
    assert main(["area", "--simulate", "--radii", "20,60", "--frames", "30", "--preset", "board_sync",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert len(d["rows"]) == 2
    assert d["rows"][0]["radius_px"] == pytest.approx(20, rel=0.05)
    # board_sync is whole-frame motion: the x std does not fall as r^-1/2
    assert d["trend"]["slope_x"] > -0.4


def test_area_needs_two_recordings():
    assert main(["area"]) == 2


def test_videolink_amplitude_and_cable_barely_matter(tmp_path):
    out = tmp_path / "v.json"
    assert main(["videolink", "--frames", "12", "--only", "amplitude", "--amplitude-vpp", "1.5,0.6",
                 "--radius", "12", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    rows = d["results"]["amplitude"]
    assert [r["value"] for r in rows] == [1.5, 0.6]
    assert abs(rows[0]["std_x"] - rows[1]["std_x"]) < 0.01
    assert any(f.startswith("amplitude:") for f in d["findings"])


def test_videolink_noise_on_the_sync_raises_x(tmp_path):
    out = tmp_path / "n.json"
    assert main(["videolink", "--frames", "40", "--only", "noise", "--noise-mv", "15,150",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    rows = {r["label"]: r for r in d["results"]["noise"]}
    for wf in ("square", "sawtooth_sweep"):
        lo, hi = rows[f"{wf} 15 mV"], rows[f"{wf} 150 mV"]
        assert 0.015 < lo["std_x"] < 0.025 and lo["std_y"] < 0.014          # paper: ~0.02 / 0.01
        # the sync edge shift lifts x well above the picture-only model's 0.0245 (paper ~0.05)
        assert hi["std_x"] > 0.028 and hi["std_x"] > 1.35 * lo["std_x"]
        assert hi["std_y"] > lo["std_y"]
    assert any("sync edge" in f for f in d["findings"])
