"""Signal-stage effects (lowpass, coherent_noise) on the matrix's scenes: the causes of the
failures found in the scene x effect matrix (test/gap/matrix.py), each against ground truth."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from vps_analysis.gap.baseline import make_baseline
from vps_analysis.gap.diagnose import _u0
from vps_analysis.gap.measure import measure
from vps_analysis.gap.signal import SignalModel, _make_probe, _scene_gate, _unclipped, estimate_wave
from vps_analysis.gap.signature import Selection
from vps_analysis.gap.verdict import decide
from vps_centroid.errors import RecordingError
from vps_centroid.sim.effects import CoherentNoise, GrayNoise
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator

sys.path.insert(0, str(Path(__file__).parent))

WAVE10 = CoherentNoise(amplitude_mv=10.0, frequency_hz=25013.0, duty=0.1)


def _obs(images, scene):
    return measure(((k / scene.fps, im) for k, im in enumerate(images)), scene.target)


def test_explained_needs_the_held_out_gap_to_fall_ninety_percent_toward_the_floor():
    """Matrix row 90 (a 6 MHz cable on VGA, fitted at 6.01 MHz): its held-out gap was 0.864,
    under floor_hi 1.607 before the cable, and fell to 0.766 against a floor of 0.661 (48 %
    of the way): the held-out data do not confirm the cable, so not `explained`. Row 113 (1.5
    MHz, 20.4 -> 0.82, floor 0.46: 98 %) is."""
    assert decide(["lowpass"], 0.864, 0.766, 1.607, [], heldout_floor=0.661) == "partly explained"
    assert decide(["lowpass"], 0.60, 0.55, 1.607, [], heldout_floor=0.661) == "partly explained"
    assert decide(["lowpass"], 20.4, 0.82, 1.27, [], heldout_floor=0.46) == "explained"
    # without a held-out floor (the moving-target diagnosis) the rule is floor_hi alone
    assert decide(["lens_distortion"], 0.864, 0.766, 1.607, []) == "explained"


def test_pixel_model_probe_passes_a_twenty_level_scene_at_its_own_gate():
    """Matrix row 81 (a 30 mV wave on a 20-level 320x240 scene) raised IndexError: the pixel
    model's probe frame, a noisy render of the baseline (plate 100.5, circles 120.5, noise
    1.67 gray with the wave's variance in it), reads its histogram modes 19 apart and the
    extraction's default gate of 20 refused every circle. At the scene's own gate
    (:func:`_scene_gate`: half the contrast) all 36 are found."""
    sc = Scene.stationary(radius_px=9.0, width=320, height=240, offset_px=(0.27, -0.13), plate_level=100.51,
                          circle_level=120.51)
    img = next(iter(Simulator(sc, [GrayNoise(sigma_gray=1.67)], seed=1).run(1))).image
    with pytest.raises(RecordingError, match="holds 0 identified circles"):
        _make_probe(img, sc.target, "bright", "weighted")
    assert _scene_gate(sc) == pytest.approx(10.0)
    assert len(_make_probe(img, sc.target, "bright", "weighted", min_contrast=_scene_gate(sc)).ids) == 36


@pytest.fixture(scope="module")
def mono16_saturated_wave():
    """A 10 mV wave on a mono16 scene with circles at full scale (matrix row 76's levels)."""
    sc = Scene.stationary(radius_px=8.0, offset_px=(0.27, -0.13), plate_level=30, circle_level=255,
                          dtype=np.uint16)
    n = 40
    fx = [GrayNoise(sigma_gray=0.9, slope_per_gray=-0.002, reference_gray=128.0)]
    rec = _obs([f.image for f in Simulator(sc, fx + [WAVE10], seed=3).run(n)], sc)
    w = estimate_wave(rec)
    bl = make_baseline(rec, sc.camera, sc.target)
    base = _obs([f.image for f in Simulator(bl.scene, [bl.gray_noise, *bl.effects], seed=8).run(n)], bl.scene)
    return rec, w, bl, base


def test_mono16_wave_model_keeps_the_measured_levels_and_the_clipped_circles_noise(mono16_saturated_wave):
    """Matrix rows 76 / 7 (mono16): the coherent-noise fit ran to a quarter of the wave (4.26
    of 10 mV). The model added the wave's mean level (duty x pulse, 0.17 gray) to levels
    measured with the wave in them, at an allowance of 0.3 image units (1/257 gray): 69 to
    81 standard errors at 10 mV. And it took the wave's variance out of the circles' noise,
    which, clipped at full scale, hardly held it: noise_circle z +21. Now the model at the
    true amplitude predicts the recording's noise on plate and circles."""
    rec, w, bl, base = mono16_saturated_wave
    assert w is not None and abs(w.amplitude_mv / 10.0 - 1) < 0.1
    sel = Selection(((0, rec.n_frames),), tuple(range(len(rec.ids))), "all")
    d = SignalModel(rec, bl, w).pixel_delta([("coherent_noise", {"amplitude_mv": 10.0, "frequency_hz": w.frequency_hz,
                                                                 "duty": w.duty})], sel)
    assert "plate_level" not in d and "circle_level" not in d
    for k, tol in (("noise_plate", 0.05), ("noise_circle", 0.1)):
        got = math.log(np.nanmean(rec.pix[k]))
        pred = math.log(np.nanmean(base.pix[k])) + d[k]
        assert abs(got - pred) < tol, (k, got, pred)
    assert _u0("plate_level", 257.0) == pytest.approx(0.3 * 257.0)


def test_unclipped_share_of_a_pulse():
    assert _unclipped(30.0, 0.9, 1.7) == pytest.approx(1.0)
    assert 0.02 < _unclipped(255.0, 0.9, 1.7) < 0.04          # P(n < -1.7 gray) at 0.9 gray of noise
    assert _unclipped(280.0, 0.9, 1.7) < 1e-6


def test_matrix_lowpass_cut_offs_are_fractions_of_the_pixel_rate():
    """A cable's blur is f_pixel / (2 pi f_c) px: the matrix's cut-offs are the VGA values
    scaled by width / 640 (6 MHz is above 320 px's 3.04 MHz Nyquist frequency). The plan is
    otherwise unchanged and deterministic."""
    import matrix
    specs = matrix.plan(120, 1)
    assert specs == matrix.plan(120, 1)
    lp = [s for s in specs if "lowpass" in s["effects"]]
    assert lp
    for s in lp:
        w = matrix.RESOLUTIONS[s["res"]][0]
        k = s["magnitude"][list(s["effects"]).index("lowpass")]
        vga = matrix.MAGNITUDES["lowpass"][k]["cutoff_hz"]
        assert s["effects"]["lowpass"]["cutoff_hz"] == pytest.approx(vga * w / 640)
        assert s["effects"]["lowpass"]["cutoff_hz"] < 0.5 * w / 52.6556e-6      # under Nyquist
    assert {s["id"]: s["effects"]["lowpass"]["cutoff_hz"] for s in lp if s["id"] in (39, 28)} == \
        {39: pytest.approx(1.5e6), 28: pytest.approx(3.0e6)}


def test_lowpass_cut_off_at_320_px_fitted_over_the_pixel_rates_range():
    """A 0.75 MHz cable at 320 px (the matrix's 3x magnitude there: 1.5 MHz at 640 px). The
    fit's 1-D search now runs over 1/60-1 of the pixel rate (0.10-6.08 MHz here); fixed at
    0.2-60 MHz, most of it was a plateau where the filter does nothing at 6.08 MHz pixel
    rate (row 68 stopped at 3.21 MHz for a 1.5 MHz cable). The pixel model's edge ratio,
    minimised over the plan's range as the diagnosis does, gives the cut-off within 15 %."""
    from scipy import optimize

    from vps_centroid.sim.effects import Lowpass
    from vps_centroid.sim.effects.lowpass import GAP

    sc = Scene.stationary(radius_px=9.0, width=320, height=240, offset_px=(0.27, -0.13), plate_level=30,
                          circle_level=220)
    fx = [GrayNoise(sigma_gray=0.9)]
    rec = _obs([f.image for f in Simulator(sc, fx + [Lowpass(cutoff_hz=0.75e6)], seed=6).run(8)], sc)
    bl = make_baseline(rec, sc.camera, sc.target)
    base = _obs([f.image for f in Simulator(bl.scene, [bl.gray_noise], seed=7).run(8)], bl.scene)
    sm = SignalModel(rec, bl, None)
    sel = Selection(((0, 8),), tuple(range(len(rec.ids))), "all")
    got = float(np.nanmean(rec.pix["edge_ratio"]))
    b0 = float(np.nanmean(base.pix["edge_ratio"]))

    class _Fc:
        width = 320
    plan = GAP.fit(_Fc())
    lo, hi = plan.bounds
    assert math.exp(hi) == pytest.approx(320 / 52.6556e-6) and math.exp(lo) == pytest.approx(320 / 52.6556e-6 / 60)

    def obj(v):
        p = plan.unpack([v])
        return (b0 + sm.pixel_delta([("lowpass", {"cutoff_hz": p["cutoff_hz"]})], sel)["edge_ratio"] - got) ** 2
    r = optimize.minimize_scalar(obj, bounds=plan.bounds, method="bounded", options=plan.options)
    assert abs(math.exp(r.x) / 0.75e6 - 1) < 0.15, math.exp(r.x)
