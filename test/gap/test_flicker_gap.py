"""Illumination flicker in a recording of the second generator (a lamp at 100 Hz integrated
over each exposure, its own model): centroids cannot identify it (a gain on plate and circles
alike moves none), so the gap diagnosis never fits it; its screen reads the flicker from the
frame levels and says so, with what would be needed."""
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, generate  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_analysis.gap.measure import measure  # noqa: E402
from vps_centroid.sim.effects import gap_model  # noqa: E402
from vps_centroid.sim.effects.illumination_flicker import frame_gain_sine  # noqa: E402
from vps_centroid.target import load_target  # noqa: E402


def _measured(tmp_path, effects, seed):
    p = tmp_path / "f.mcap"
    truth = generate(Spec(effects=effects, frames=64, seed=seed, width=320, height=240, radius_px=8.0), p)
    fr = [(f.stamp_ns * 1e-9, f.image) for f in open_bag(p).images()]
    return measure(((t - fr[0][0], im) for t, im in fr), load_target()), truth


def test_flicker_read_from_the_frame_levels_and_not_fitted(tmp_path):
    rec, truth = _measured(tmp_path, {"illumination_flicker": {"modulation": 0.1, "exposure_s": 0.002}}, 5)
    want = truth["catalogue_equivalent"]["illumination_flicker"]       # depth 0.0935, beat 5 Hz at 15 fps
    m = frame_gain_sine(rec.t_s, rec.pix["plate_level"], rec.pix["circle_level"], rec.fps)
    # the levels are means over thousands of pixels (noise 0.7 gray / sqrt(n)): the gain's sine
    # is read to far better than 1 %; the beat only as its alias in [0, fps / 2]
    assert abs(m["depth"] / want["depth"] - 1) < 0.02, m
    assert abs(m["alias_hz"] - want["beat_hz"]) < 0.01 * want["beat_hz"], m
    g = gap_model("illumination_flicker")
    ok, why = g.screen({}, SimpleNamespace(rec=rec, fps=rec.fps))
    assert not ok
    assert why.startswith("not identifiable from centroids") and "flicker-robust noise measurement" in why
    assert f"+-{100 * m['depth']:.3g} %" in why and f"{m['alias_hz']:.3g} Hz" in why
    # the centroids do not move with the gain: the common mode is as still as noise
    cm = np.nanmean(rec.xy - np.nanmean(rec.xy, 0), 1)
    assert np.abs(cm).max() < 0.01


def test_flicker_screen_quiet_on_a_steady_light(tmp_path):
    rec, _ = _measured(tmp_path, {}, 6)
    ok, why = gap_model("illumination_flicker").screen({}, SimpleNamespace(rec=rec, fps=rec.fps))
    assert not ok and why.startswith("not fitted: no sign")
    m = frame_gain_sine(rec.t_s, rec.pix["plate_level"], rec.pix["circle_level"], rec.fps)
    assert m["depth"] < 1e-3 and math.isfinite(m["z"])
