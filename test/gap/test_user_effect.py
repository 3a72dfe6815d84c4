"""A user adds an effect of their own from a file outside the package (the README's worked
example, ``test/gap/data/square_hop.py``), simulates with it and the gap diagnosis fits it."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from vps_analysis.gap.baseline import make_baseline
from vps_analysis.gap.diagnose import diagnose
from vps_analysis.gap.measure import measure
from vps_centroid.errors import ParameterError
from vps_centroid.sim import Scene, Simulator
from vps_centroid.sim import effects as fx

DATA = Path(__file__).parent / "data" / "square_hop.py"


@pytest.fixture
def square_hop(tmp_path):
    p = tmp_path / "my_effects" / "square_hop.py"
    p.parent.mkdir()
    shutil.copy(DATA, p)
    cls = fx.load_effect_file(p)
    yield cls
    fx.unregister("square_hop")


def test_a_user_effect_is_in_the_catalogue_with_its_checks(square_hop):
    assert fx.EFFECTS["square_hop"] is square_hop and fx.gap_model("square_hop").kind == "centroid"
    assert fx.parse_effect("square_hop:amplitude_y_px=0.05,period_s=3") == (
        "square_hop", {"amplitude_y_px": 0.05, "period_s": 3.0})
    with pytest.raises(ParameterError, match="square_hop.period_s must be > 0"):
        fx.make_effect("square_hop", period_s=0.0)
    with pytest.raises(ParameterError, match="already in the catalogue"):
        fx.register(type("Other", (square_hop,), {}))
    sh = fx.make_effect("square_hop", amplitude_y_px=0.05, period_s=2.0).frame_shifts(
        np.arange(60) / 15.0, np.random.default_rng(1))
    assert set(np.round(sh[:, 1], 9)) == {0.05, -0.05} and not sh[:, 0].any()


def test_bad_effect_files_are_one_error(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        fx.load_effect_file(tmp_path / "nope.py")
    (tmp_path / "broken.py").write_text("EFFECT = 1 / 0\n")
    with pytest.raises(ParameterError, match="ZeroDivisionError"):
        fx.load_effect_file(tmp_path / "broken.py")
    (tmp_path / "empty.py").write_text("x = 1\n")
    with pytest.raises(ParameterError, match="defines no EFFECT"):
        fx.load_effect_file(tmp_path / "empty.py")


def test_the_diagnosis_fits_a_user_effect(square_hop):
    truth = {"amplitude_y_px": 0.03, "period_s": 2.5}
    sc = Scene.stationary(radius_px=8.0, width=320, height=240, offset_px=(0.21, -0.37))
    chain = [fx.make_effect("gray_noise", sigma_gray=0.8), fx.make_effect("square_hop", **truth)]
    frames = ((f.stamp_s, f.image) for f in Simulator(sc, chain, seed=21).run(200))     # 13 s: two 6.7 s blocks of 2.7 periods
    rec = measure(frames, sc.target)
    d = diagnose(rec, make_baseline(rec, sc.camera, sc.target), sc.camera, sc.target, replicas=3, seed=77)
    assert d.diagnosis and d.diagnosis[0] == "square_hop", (d.diagnosis, d.verdict_text)
    p = next(e for e in d.effects if e.name == "square_hop").params
    assert abs(p["period_s"] / 2.5 - 1) < 0.05
    assert abs(p["amplitude_y_px"] / 0.03 - 1) < 0.2
    h = d.heldout
    assert (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"]) >= 0.8
