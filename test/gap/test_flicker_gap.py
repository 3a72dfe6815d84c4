"""Illumination flicker in recordings of the second generator (a lamp at 100 Hz integrated
over each exposure, its own model): the §3.2.1 noise measurement removes each frame's gain
(a flicker is not noise, and without it the measurement is unchanged to its own
uncertainty); the frame levels read the flicker's depth, beat (its alias) and phase; and the
gap diagnosis names it, fitted and held out, at a depth and beat it is not told."""
import importlib
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, diagnose_recording, generate, heldout_fall  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_centroid.sim.effects import gap_model  # noqa: E402
from vps_centroid.sim.effects.illumination_flicker import frame_gain_sine  # noqa: E402
from vps_centroid.target import load_target  # noqa: E402

gm = importlib.import_module("vps_analysis.gap.measure")      # the module (the package exports the function)

#: the generator's noise: 0.7 gray at the plate (40), falling by 0.001 per gray (0.53 at 210),
#: plus rounding (1/12 gray^2)
PLATE_VAR = 0.7 ** 2 + 1 / 12
CIRCLE_VAR = (0.7 - 0.001 * 170) ** 2 + 1 / 12


def _recording(tmp_path, effects, seed, frames=64, fps=15.0):
    p = tmp_path / f"f{seed}.mcap"
    truth = generate(Spec(effects=effects, frames=frames, fps=fps, seed=seed, width=320, height=240,
                          radius_px=8.0), p)
    bag = open_bag(p)
    fr = [(f.stamp_ns * 1e-9, f.image) for f in bag.images()]
    return fr, bag.camera_info(), truth


#: the two short recordings both measurement tests read: a 100 Hz lamp at 10 % modulation and
#: 2 ms exposure (frame gain depth 9.4 %, beat 5 Hz at 15 frames/s), and steady light
FLICKER = {"illumination_flicker": {"modulation": 0.1, "exposure_s": 0.002}}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Generated once for the module (each test measures them its own way)."""
    d = tmp_path_factory.mktemp("flicker")
    return {"flicker": _recording(d, FLICKER, 5), "steady": _recording(d, {}, 6)}


def _measured(fr):
    return gm.measure(((t - fr[0][0], im) for t, im in fr), load_target())


def _rel_se(nm, n_pix):
    """Relative standard error of a mean per-pixel variance over n_pix independent pixels:
    each pixel's variance over F frames has relative variance 2 / (F - 1)."""
    return math.sqrt(2.0 / (nm.n_frames - 1) / n_pix)


def test_noise_measurement_removes_the_frame_gain_and_is_unchanged_without_one(recordings, monkeypatch):
    fr, _, truth = recordings["flicker"]
    new = _measured(fr).noise
    monkeypatch.setattr(gm, "frame_gains", lambda p, c: np.ones(p.shape[0]))      # the plain §3.2.1 method
    old = _measured(fr).noise
    # the flicker's gain (depth 9.4 %) is 14 gray rms in the circles: the plain method counts it
    assert old.var_circle > 100 * CIRCLE_VAR
    # removed, the noise is the generator's (its circle pixels are few: ~2,600 of r < 0.6 x 8 px;
    # the plate's 20,000 sampled); 6 standard errors of the mean variance, and the slope's spread
    assert new.gain_std == pytest.approx(truth["catalogue_equivalent"]["illumination_flicker"]["depth"] / math.sqrt(2),
                                         rel=0.1)
    assert abs(new.var_plate / PLATE_VAR - 1) < 0.03
    assert abs(new.var_circle / CIRCLE_VAR - 1) < 0.05
    # steady light: with and without the gain removed, the same to far within its own uncertainty
    fr, _, _ = recordings["steady"]
    monkeypatch.undo()
    new = _measured(fr).noise
    monkeypatch.setattr(gm, "frame_gains", lambda p, c: np.ones(p.shape[0]))
    old = _measured(fr).noise
    # the removed gain carries the mean noise of the region's N pixels: it moves the mean
    # per-pixel variance by O(1 / N) (by -(2 x/c - ...) / N, x/c = 1.24 in the circles: 2.4e-4
    # of 2,600 pixels), below its own standard error sqrt(2 / (F - 1) / N) (3.5e-3 here)
    for a, b, n_pix in ((new.var_plate, old.var_plate, 20000), (new.var_circle, old.var_circle, 2000)):
        assert abs(a / b - 1) < 4.0 / n_pix < _rel_se(new, n_pix), (a, b)
    assert new.gain_std < 1e-3


def test_flicker_read_from_the_frame_levels_and_quiet_on_steady_light(recordings):
    fr, _, truth = recordings["flicker"]
    rec = _measured(fr)
    want = truth["catalogue_equivalent"]["illumination_flicker"]       # depth 0.0935, beat 5 Hz at 15 fps
    m = frame_gain_sine(rec.t_s, rec.pix["plate_level"], rec.pix["circle_level"], rec.fps)
    # the levels are means over thousands of pixels (noise 0.7 gray / sqrt(n)): the gain's sine
    # is read to far better than 1 %; the beat only as its alias in [0, fps / 2]
    assert abs(m["depth"] / want["depth"] - 1) < 0.02, m
    assert abs(m["alias_hz"] - want["beat_hz"]) < 0.01 * want["beat_hz"], m
    g = gap_model("illumination_flicker")
    assert g.screen({}, SimpleNamespace(rec=rec, fps=rec.fps)) == (True, "")
    fr, _, _ = recordings["steady"]
    rec = _measured(fr)
    ok, why = g.screen({}, SimpleNamespace(rec=rec, fps=rec.fps))
    assert not ok and why.startswith("not fitted: no sign")
    m = frame_gain_sine(rec.t_s, rec.pix["plate_level"], rec.pix["circle_level"], rec.fps)
    assert m["depth"] < 1e-3 and math.isfinite(m["z"])


def test_flicker_from_the_second_generator_is_named_fitted_and_held_out(tmp_path):
    # 13 frames/s under 100 Hz light: the beat is |100 - 8 x 13| = 4 Hz; depth 0.08 sinc(0.3) = 0.0687
    rec = tmp_path / "fl.mcap"
    # 140 frames (10.8 s, 43 beats): depth +0.05 %, beat exact, fall 99.6 % (200 frames: -0.2 %, 98.8 %)
    truth = generate(Spec(effects={"illumination_flicker": {"modulation": 0.08, "exposure_s": 0.003}}, frames=140,
                          fps=13.0, seed=44, width=320, height=240, radius_px=8.0), rec)
    want = truth["catalogue_equivalent"]["illumination_flicker"]
    d = diagnose_recording(rec)
    assert d.diagnosis[0] == "illumination_flicker", d.verdict_text
    fit = next(e for e in d.effects if e.name == "illumination_flicker").params
    assert abs(fit["depth"] / want["depth"] - 1) < 0.2, fit
    assert abs(fit["beat_hz"] / want["beat_hz"] - 1) < 0.2, fit
    assert heldout_fall(d) >= 0.8, d.heldout
