"""The gap diagnosis names a thermal scale drift in a recording of the second generator
(its own projection, not vps_centroid.sim), at magnitudes it is not told."""
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, diagnose_recording, generate  # noqa: E402

from vps_centroid.sim.effects.scale_drift import scale_series  # noqa: E402


def test_scale_series_reads_a_scale_about_any_point():
    rng = np.random.default_rng(3)
    ref = rng.uniform(0, 300, (20, 2))
    k = np.array([0.0, 1e-3, -2e-3, 5e-4])
    xy = ref[None] + k[:, None, None] * (ref - np.array([17.0, -40.0]))[None] + np.array([0.1, -0.2])
    xy[2, 3] = np.nan                                    # a feature not found in one frame
    s = scale_series(xy)
    # relative to the mean positions: (k - k0) / (1 + mean k), 1e-7 here; in the frame missing
    # a feature its reference mean is off by that feature's share, k * (x3 - m) / N: 2e-5
    full = np.arange(4) != 2
    np.testing.assert_allclose((s - s[0])[full], (k - k[0])[full], atol=1e-6)
    assert abs((s - s[0])[2] - (k[2] - k[0])) < 5e-5


def test_scale_drift_from_the_second_generator_is_named_and_fitted(tmp_path):
    truth = {"amplitude_ppm": 1800.0, "time_constant_s": 5.0}
    rec = tmp_path / "sd.mcap"
    generate(Spec(effects={"scale_drift": truth}, frames=200, seed=31, width=320, height=240, radius_px=8.0), rec)
    # in process, as `gap PATH --replicas 3 --json` runs it (the CLI itself: test_gap.py);
    # its JSON is the Diagnosis's to_dict
    d = json.loads(json.dumps(diagnose_recording(rec).to_dict()))
    assert d["verdict"] in ("explained", "partly explained"), d["verdict_text"]
    assert d["diagnosis"][0] == "scale_drift"
    fit = next(e for e in d["effects"] if e["name"] == "scale_drift")["params"]
    assert abs(fit["amplitude_ppm"] / truth["amplitude_ppm"] - 1) < 0.2, fit
    # the direct least-squares fit of every frame's scale (1.5 % on this recording; the
    # earlier Nelder-Mead on the gap's block statistics gave 26 % short)
    assert abs(fit["time_constant_s"] / truth["time_constant_s"] - 1) < 0.2, fit
    h = d["heldout"]
    assert h["split"].startswith("interleaved features")
    assert (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"]) >= 0.8


def test_direct_fit_reads_amplitude_and_time_constant_and_a_long_one_cannot_tell():
    """The direct fit against the model itself, with the per-frame scale noise of a 320 x 240
    recording of 200 frames (1e-5, as measured on the second generator's): its standard error
    of tau is the spread over noise draws, so within TAU_REL_SE_MAX (8 %) a fit is within 20 %
    (2.5 se); tau = 0.4 T and 1.1 T are told (40 draws: worst 1.5 % and 8 %), tau = 7.5 T is
    not (se 80 %), and the cannot-tell rule then names it with the length that would do."""
    from types import SimpleNamespace

    from vps_centroid.sim.effects.scale_drift import GAP, TAU_REL_SE_MAX, direct_fit
    rng = np.random.default_rng(4)
    t = np.arange(200) / 15.0
    T = 200 / 15.0
    for a, tau, told in ((1800e-6, 5.0, True), (1500e-6, 15.0, True), (1500e-6, 100.0, False)):
        s = a * -np.expm1(-t / tau) + 3e-4 + 1e-5 * rng.standard_normal(t.size)
        fa, ft, se = direct_fit(t, s, T)
        assert (se <= TAU_REL_SE_MAX) == told, (tau, se)
        if told:
            assert abs(fa / a - 1) < 0.2 and abs(ft / tau - 1) < 0.2, (fa, ft)
        else:                               # the rate a / tau is still read within 20 %
            assert abs((fa / ft) / (a / tau) - 1) < 0.2, (fa, ft)
    fc = SimpleNamespace(duration_s=T)
    assert GAP.cannot_tell({"amplitude_ppm": 1800.0, "time_constant_s": 5.0, "time_constant_rel_se": 0.01},
                           fc) is None
    ct = GAP.cannot_tell({"amplitude_ppm": 9000.0, "time_constant_s": 110.0, "time_constant_rel_se": 0.8}, fc)
    assert ct["effects"] == ["scale_drift"] and ct["seconds"] == 110.0


def test_proxy_is_the_simulators_truth():
    """GAP.proxy against the full simulation: the simulator's per-frame truth (the centres
    the drifting camera projects) minus the first frame's, to 1e-9 px."""
    from vps_analysis.gap.proxy import Proxy
    from vps_centroid.sim import Scene, Simulator, make_effect
    from vps_centroid.sim.effects import gap_model

    sc = Scene.stationary(radius_px=8.0, width=320, height=240, offset_px=(0.3, -0.2))
    p = {"amplitude_ppm": 2500.0, "time_constant_s": 0.4}
    frames = Simulator(sc, [make_effect("scale_drift", **p)], seed=1).render(6)
    ids = np.arange(sc.target.count)
    t = np.array([f.stamp_s for f in frames])
    px = Proxy(0, t, frames[0].centres_px, np.full(ids.size, 8.0), 240, sc.camera, sc.target, sc.poses[0], ids)
    d = gap_model("scale_drift").proxy(px, p)
    want = np.array([f.centres_px for f in frames]) - frames[0].centres_px[None]
    np.testing.assert_allclose(d, want, atol=1e-9)
    assert np.abs(want).max() > 0.05                    # 0.076 px in one axis at the edge
