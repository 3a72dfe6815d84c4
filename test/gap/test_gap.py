"""End-to-end gap diagnosis on recordings of the second generator (small CI subset).

The full test set (every centroid-moving effect, the pairs, clean recordings, at 750
frames) is ``test/gap/run_testset.py``; its slow-marked test is at the bottom.
"""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, generate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


OUTPUTS = {}


def _gap(path, out, *extra, replicas=3):
    rep = Path(out).with_suffix("")
    r = subprocess.run([PY, "-m", "vps_analysis", "gap", str(path), "--replicas", str(replicas), "--json", str(out),
                        "--report", str(rep), *extra], capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(Path(out).read_text())
    OUTPUTS[str(path)] = (r.stdout, d, (rep / "gap.md").read_text(), (rep / "gap.html").read_text())
    return d


def _consistent(path):
    from vps_analysis.gap.verdict import check_outputs
    assert check_outputs(*OUTPUTS[str(path)]) == []


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("gap")
    # 320 x 240, circles of 8 px (CI time): a 2 s wobble keeps 3.3 cycles in each of the two
    # 6.7 s time blocks of 200 frames, as the 3 s wobble had in 300 frames
    truth = {"line_jitter": {"sigma_px": 0.05, "correlation_lines": 0.0},
             "sync_wobble": {"amplitude_x_px": 0.012, "amplitude_y_px": 0.01, "period_s": 2.0}}
    generate(Spec(effects=truth, frames=200, seed=11, width=320, height=240, radius_px=8.0), d / "pair.mcap")
    return truth, _gap(d / "pair.mcap", d / "pair.json")


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    d = tmp_path_factory.mktemp("gapc")
    generate(Spec(effects={}, frames=150, seed=12, width=320, height=240, radius_px=8.0), d / "clean.mcap")
    return _gap(d / "clean.mcap", d / "clean.json")


@pytest.fixture(scope="module")
def signal_pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("gaps")
    # the generator's variants: a 2nd-order Butterworth cable, trapezoidal pulses at 23 kHz
    # 320 x 240 (CI time): the generator's cable runs at the RS-170 pixel rate of 320 px per
    # line, half VGA's, so a 1.25 MHz cut-off blurs the edges by as many pixels as 2.5 MHz at VGA
    truth = {"lowpass": {"cutoff_hz": 1.25e6, "order": 2},
             "coherent_noise": {"amplitude_mv": 20.0, "frequency_hz": 23011.0, "duty": 0.1, "rise_s": 0.2e-6}}
    generate(Spec(effects=truth, frames=100, seed=13, width=320, height=240, radius_px=12.0), d / "sig.mcap")
    return truth, _gap(d / "sig.mcap", d / "sig.json")


def test_lowpass_and_coherent_noise_named_and_fitted(signal_pair):
    truth, d = signal_pair
    assert set(d["diagnosis"]) == {"lowpass", "coherent_noise"}
    fits = {e["name"]: e for e in d["effects"] if e["selected"]}
    c = fits["coherent_noise"]["params"]
    assert abs(c["amplitude_mv"] / 20.0 - 1) < 0.25
    assert abs(c["frequency_hz"] / 23011.0 - 1) < 0.001
    assert abs(c["duty"] / 0.1 - 1) < 0.1
    lp = fits["lowpass"]["params"]
    assert abs(lp["minus3db_hz"] / 1.25e6 - 1) < 0.25
    assert math.isclose(lp["cable_length_m"], 5e8 / lp["cutoff_hz"])
    assert fits["lowpass"]["split"].startswith("interleaved features")
    assert fits["coherent_noise"]["split"].startswith("alternating time blocks")
    h = d["heldout"]
    assert (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"]) >= 0.5


def test_verdict_stated_once_and_identically(pair, clean, signal_pair):
    assert len(OUTPUTS) >= 3
    for path in OUTPUTS:
        _consistent(path)
    assert clean["verdict"] == "no gap"
    assert pair[1]["verdict"] in ("explained", "partly explained")


def test_clean_recording_claims_nothing(clean):
    assert clean["diagnosis"] == []
    assert clean["unexplained"] is False
    assert clean["floor"] > 0
    # the signal-stage effects are looked for and not found
    assert "no sign" in clean["not_identifiable"]["lowpass"]
    assert "no sign" in clean["not_identifiable"]["coherent_noise"]


def test_pair_line_jitter_and_sync_wobble_both_named(pair):
    truth, d = pair
    assert set(d["diagnosis"]) == {"line_jitter", "sync_wobble"}
    fits = {e["name"]: e["params"] for e in d["effects"] if e["selected"]}
    w = fits["sync_wobble"]
    assert abs(w["period_s"] / 2.0 - 1) < 0.05
    # the second generator's wobble has a 30 % harmonic; the fundamental is what is fitted
    assert abs(w["amplitude_x_px"] / 0.012 - 1) < 0.25
    assert abs(fits["line_jitter"]["white_equivalent_sigma_px"] / 0.05 - 1) < 0.25


def test_pair_heldout_gap_reduced_toward_floor(pair):
    _, d = pair
    h = d["heldout"]
    assert h["gap_before"] > 10 * h["floor"]
    assert (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"]) >= 0.5
    assert d["where"][0]["z"] > 3
    assert {"statistic", "recording", "baseline", "z"} <= set(d["where"][0])
    for e in d["effects"]:
        assert {"name", "params", "gap_before", "gap_after", "heldout_gap_before", "heldout_gap_after",
                "split"} <= set(e)


@pytest.mark.parametrize("args,msg", [(["--baseline-preset", "nope"], "unknown preset"),
                                      (["--baseline", "MISSING"], "cannot read"),
                                      (["--baseline-preset", "ideal", "--baseline", "x.yaml"], "not both")])
def test_bad_baseline_is_one_error_line(tmp_path, args, msg):
    generate(Spec(effects={}, frames=20, seed=1), tmp_path / "c.mcap")
    args = [str(tmp_path / "MISSING.yaml") if a == "MISSING" else a for a in args]
    r = subprocess.run([PY, "-m", "vps_analysis", "gap", str(tmp_path / "c.mcap"), *args], capture_output=True,
                       text=True, cwd=ROOT, timeout=300)
    assert r.returncode != 0
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("ERROR:") and msg in last, last


def test_baseline_config_file(tmp_path):
    from vps_analysis.cli import CliError
    from vps_analysis.commands.gap import baseline_options
    p = tmp_path / "sim.yaml"
    p.write_text("preset: camera_sync\neffects:\n  sync_wobble: {period_s: 4.0}\n  line_jitter: 'off'\n"
                 "scene: {blur_px: 0.5}\n")
    o = baseline_options(None, str(p))
    names = [e.name for e in o["effects"]]
    assert "line_jitter" not in names and "gray_noise" in names
    assert next(e for e in o["effects"] if e.name == "sync_wobble").period_s == 4.0
    assert o["blur_px"] == 0.5
    p.write_text("preset: ideal\nscene: {width: 100}\n")
    with pytest.raises(CliError, match="recording's own"):
        baseline_options(None, str(p))


def test_missing_recording_is_one_error_line(tmp_path):
    r = subprocess.run([PY, "-m", "vps_analysis", "gap", str(tmp_path / "nope.mcap")], capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    assert r.returncode != 0
    assert r.stderr.strip().splitlines()[-1].startswith("ERROR:")


def test_paper_measurements_file_holds_the_papers_numbers():
    d = yaml.safe_load((ROOT / "bags" / "paper_measurements.yaml").read_text())
    cs = d["configurations"]["camera_sync"]
    assert (cs["std_x_px"], cs["std_y_px"], cs["std_area_px2"], cs["period_images"]) == (0.0187, 0.0177, 1.128, 75)
    t1 = d["total_error"]["table1"]
    assert len(t1) == 9
    assert math.isclose(sum(v[1] for v in t1.values()) / 9, d["total_error"]["measured_mean_std_px"], abs_tol=1e-6)


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("VPS_GAP_TESTSET"),
                    reason="the full test set (14 recordings) takes 15-30 min on 2 cores: VPS_GAP_TESTSET=1 to run it "
                           "(results of the last run: test/gap/testset_results_750.json)")
def test_full_testset(tmp_path):
    import run_testset
    run_testset.main(["--frames", "750", "--out", str(tmp_path)])
    res = json.loads((tmp_path / "results.json").read_text())
    for case, r in res.items():
        assert r["pass_first"], case
        if r["truth"]:
            assert r["heldout_reduction_toward_floor"] >= 0.5, case
