import json

import numpy as np
import pytest

from vps_analysis.cli import main
from vps_analysis.stats.area import area_trend
from vps_centroid.errors import ParameterError
from vps_centroid.sim.effects import CoherentNoise, LineContext, VideoTiming


def test_area_trend_slopes_are_exact_on_power_laws():
    r = np.array([28.0, 42, 56, 70, 84])
    t = area_trend(r, 0.1 * r ** -0.5, 0.02 * r ** -0.1)
    assert t.slope_x == pytest.approx(-0.5) and t.slope_y == pytest.approx(-0.1)
    assert t.slope_x_se == pytest.approx(0, abs=1e-9)    # an exact power law: residuals of log values ~ eps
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


def _coherent_ctx(frame_start_s=0.0, shape=(480, 640)):
    tm = VideoTiming()
    return LineContext(tm, frame_start_s, tm.pixel_times(*shape))


def test_coherent_noise_sync_filter_slows_the_edge_the_slicer_sees():
    cn = CoherentNoise(amplitude_mv=150.0, sync_filter_hz=1.0e6)
    # rise times add in quadrature: 140 ns and 0.35 / 1 MHz = 350 ns -> 377 ns
    assert cn.sync_edge_rise_s == pytest.approx(376.97e-9, rel=1e-4)
    assert cn.sync_slew_v_per_s == pytest.approx(0.8 * 0.286 / 376.97e-9, rel=1e-4)
    # 150 mV / 0.607 V/us = 247 ns = 3.00 px at 640 px per 52.66 us (1.12 px with the bare edge)
    assert cn.max_sync_shift_px(VideoTiming(), 640) == pytest.approx(3.004, abs=0.002)
    assert CoherentNoise(amplitude_mv=150.0).max_sync_shift_px(VideoTiming(), 640) == pytest.approx(1.116, abs=0.002)
    for bad in ({"sync_filter_hz": 0.0}, {"sync_pll_lines": -1.0}, {"sweep_law": "cubic"}):
        with pytest.raises(ParameterError, match="coherent_noise." + next(iter(bad))):
            CoherentNoise(**bad)


def test_coherent_noise_without_a_pll_each_line_follows_its_own_sync_edge():
    cn = CoherentNoise(amplitude_mv=150.0)
    ctx = _coherent_ctx(0.4)
    d = cn.line_shifts(ctx, np.random.default_rng(5))
    e = cn.sync_errors_px(cn.sync_times_s(ctx), ctx.phases[id(cn)], ctx.timing, 640)
    assert np.array_equal(d, e)
    hit = d < -1e-9
    assert 0.08 < hit.mean() < 0.13                     # the 10 % duty wave hits ~10 % of the edges
    assert d[hit].min() == pytest.approx(-1.116, abs=0.002)


def test_coherent_noise_pll_is_a_first_order_loop_down_each_field():
    tau = 5.0
    cn = CoherentNoise(amplitude_mv=150.0, sync_filter_hz=1.0e6, sync_pll_lines=tau)
    ctx = _coherent_ctx(0.2)
    d = cn.line_shifts(ctx, np.random.default_rng(2))
    phase = ctx.phases[id(cn)]
    g = 1.0 - np.exp(-1.0 / tau)
    T = ctx.timing.line_period_s
    st = cn.sync_times_s(ctx)
    for f in (0, 1):                                   # field 1: even rows, field 2: odd rows
        rows = np.arange(f, 480, 2)
        t = st[rows[0]] + T * np.arange(-200, rows.size)
        e = cn.sync_errors_px(t, phase, ctx.timing, 640)
        y, out = 0.0, []
        for v in e:
            y += g * (v - y)
            out.append(y)
        np.testing.assert_allclose(d[rows], out[200:], atol=1e-3 * 3.0)
    raw = CoherentNoise(amplitude_mv=150.0, sync_filter_hz=1.0e6).line_shifts(_coherent_ctx(0.2),
                                                                               np.random.default_rng(2))
    # unity gain at DC (same mean shift), smoothed (smaller swings)
    assert d.mean() == pytest.approx(raw.mean(), rel=0.1)
    assert np.abs(d).max() < 0.45 * np.abs(raw).max()


def test_coherent_noise_log_sweep_spends_equal_time_per_decade():
    cn = CoherentNoise(waveform="sawtooth_sweep", sweep_law="log", sweep_period_s=1.0)
    t = np.array([0.0, 0.5, 1.0 - 1e-7, 1.0, 1.25])
    h = 1e-8
    f = (cn.cycles(t + h) - cn.cycles(t)) / h            # instantaneous frequency
    np.testing.assert_allclose(f, [1e5, 1e6, 1e7, 1e5, 1e5 * 100 ** 0.25], rtol=1e-3)
    assert cn.cycles(1.0 - 1e-12) == pytest.approx(cn.cycles(1.0), abs=1e-3)    # continuous phase
    lin = CoherentNoise(waveform="sawtooth_sweep")
    f_lin = (lin.cycles(0.5 + h) - lin.cycles(0.5)) / h
    assert f_lin == pytest.approx(0.5 * (1e5 + 1e7), rel=1e-3)


def test_videolink_amplitude_and_cable_stay_within_the_papers_limits(tmp_path):
    out = tmp_path / "v.json"
    assert main(["videolink", "--frames", "20", "--only", "amplitude", "--only", "cable",
                 "--amplitude-vpp", "1.5,0.6", "--cable-ft", "0,700", "--json", str(out),
                 "--plot", str(tmp_path / "v.png")]) == 0
    assert (tmp_path / "v.png").stat().st_size > 10_000
    d = json.loads(out.read_text())
    assert d["scene"]["blur_px"] == 0.8 and d["digitizer"] == {"sync_filter_mhz": 1.0, "pll_lines": 5.0}
    for sweep, limit in (("amplitude", 0.004), ("cable", 0.007)):     # section 3.2.3.2 and 3.2.3.3
        lo, hi = d["results"][sweep]
        assert lo["features"] == hi["features"] == 36
        assert 0.018 < lo["std_x"] < 0.024 and 0.008 < lo["std_y"] < 0.013   # the board_sync floor
        assert abs(hi["std_x"] - lo["std_x"]) < limit and abs(hi["std_y"] - lo["std_y"]) < limit
    assert [f.split(":")[0] for f in d["findings"]] == ["amplitude", "cable"]
    assert all("-> agrees" in f for f in d["findings"])


def test_videolink_noise_reproduces_section_3_2_3_1(tmp_path):
    """30 frames, one seed (the full 150 frames x 3 seeds: square 15 mV 0.0234 / 0.0127, 150 mV
    0.0493 / 0.0308 px; sweep 0.0221 / 0.0118 and 0.0578 / 0.0235)."""
    out = tmp_path / "n.json"
    assert main(["videolink", "--frames", "30", "--only", "noise", "--noise-mv", "15,150",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    rows = {r["label"]: r for r in d["results"]["noise"]}
    assert all(r["features"] == 36 for r in rows.values())
    lo, hi = rows["square 15 mV"], rows["square 150 mV"]
    # paper: about 0.05 / 0.03 px at 150 mV (here within 20 %), about 0.02 / 0.01 at 15 mV
    assert hi["std_x"] == pytest.approx(0.05, rel=0.2) and hi["std_y"] == pytest.approx(0.03, rel=0.2)
    assert lo["std_x"] == pytest.approx(0.02, rel=0.25) and 0.008 < lo["std_y"] < 0.014
    lo, hi = rows["sawtooth_sweep 15 mV"], rows["sawtooth_sweep 150 mV"]
    assert hi["std_x"] == pytest.approx(0.05, rel=0.3) and hi["std_y"] == pytest.approx(0.03, rel=0.3)
    assert lo["std_x"] == pytest.approx(0.02, rel=0.25) and 0.008 < lo["std_y"] < 0.014
    # the findings flag exactly the numbers beyond 25 % of the paper's
    for k, wf in enumerate(("square", "sawtooth_sweep")):
        lo, hi = rows[f"{wf} 15 mV"], rows[f"{wf} 150 mV"]
        off = [f"{ax} at {r['label']}" for r, ax, ref in ((hi, "x", 0.05), (hi, "y", 0.03), (lo, "x", 0.02),
                                                          (lo, "y", 0.01))
               if not ref / 1.25 <= r[f"std_{ax}"] <= ref * 1.25]
        verdict = d["findings"][2 * k + 1]
        assert all(o in verdict for o in off) and verdict.strip().startswith("departs" if off else "agrees")


def test_videolink_rejects_bad_digitizer_options():
    assert main(["videolink", "--pll-lines", "-1", "--only", "cable"]) == 2
    assert main(["videolink", "--repeats", "0"]) == 2
    # every line restarting on a 0.5 MHz-filtered edge: 5.7 px jumps, no circle passes the shape test
    assert main(["videolink", "--frames", "3", "--only", "noise", "--noise-mv", "150", "--waveform", "square",
                 "--pll-lines", "0", "--sync-filter-mhz", "0.5"]) == 2
