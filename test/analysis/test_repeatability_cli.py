import json

import numpy as np
import pytest
from analysis_samples import PERIOD_NS, T0_NS, write_discs

from vps_analysis.cli import main

SUMMARY_KEYS = {"features", "aggregate", "block_std", "allan", "acf", "period_frames", "randomness",
                "drift", "dropouts"}


def _shifts(n=1500, seed=0, period=75, drop=None):
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    s = np.c_[0.015 * np.sin(2 * np.pi * t / period) + rng.normal(0, 0.01, n), rng.normal(0, 0.008, n)]
    if drop:
        s[drop[0]:drop[1], 1] -= 1.0
    return s


def test_repeatability_json_recovers_what_was_put_in(tmp_path):
    p = tmp_path / "r.mcap"
    s = _shifts(drop=(600, 900))
    write_discs(p, s, centroids=True, images=False)
    out = tmp_path / "r.json"
    assert main(["repeatability", str(p), "--json", str(out), "--max-lag", "200", "--block-size", "16"]) == 0
    d = json.loads(out.read_text())
    assert SUMMARY_KEYS <= set(d)
    # float64 centroids of ~300 px with shifts of 0.01 px: the std keeps ~eps * 300 / 0.01 = 7e-12 relative
    assert d["aggregate"]["std_x"] == pytest.approx(np.std(s[:, 0], ddof=1), rel=1e-6)
    assert d["period_frames"]["x"] == pytest.approx(75, rel=0.05)
    assert d["block_std"]["M"] == list(range(1, 17))
    assert len(d["acf"]["lags"]) == 201 and d["acf"]["significance"] == pytest.approx(1.96 / np.sqrt(1299))
    (drop,) = d["dropouts"]
    assert drop["axis"] == "y" and drop["start_s"] == pytest.approx(600 / 15, abs=2)
    assert drop["duration_s"] == pytest.approx(300 / 15, abs=2) and drop["offset_px"] == pytest.approx(-1, abs=0.05)


def test_report_writes_html_markdown_figures_and_summary(tmp_path, capsys):
    p = tmp_path / "r.mcap"
    write_discs(p, _shifts(n=600, seed=1), centroids=False, images=True, noise=1.0)
    out = tmp_path / "rep"
    assert main(["report", str(p), "--out", str(out), "--estimator", "weighted", "--max-lag", "100"]) == 0
    d = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(d) and len(d["features"]) == 36
    assert set(d["features"][0]) >= {"id", "mean_x", "mean_y", "std_x", "std_y", "std_area"}
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 7 and "src='http" not in html
    assert "Comparison with the seed paper" in html and "Gray-level noise (section 3.2.1)" in html
    for f in ("fig5_timeseries.png", "fig6_acf.png", "fig7_block_std.png", "allan.png", "periodogram.png",
              "fig10_drift.png", "fig3_gray_noise.png", "report.md"):
        assert (out / f).stat().st_size > 2000
    assert "Gray-level noise (section 3.2.1)" in (out / "report.md").read_text()
    # section 3.2.1 on the first 100 images: the plate's gray noise (std 1.0) recovered
    n = d["noise"]
    assert n["n_images"] == 100 and len(n["regions"]) >= 1
    for r in n["regions"]:
        assert r["level"] == pytest.approx(30, abs=1.0)                  # the plate, away from the discs
        assert r["mean_std_corrected"] == pytest.approx(1.0, rel=0.10)
        assert r["min_std"] < r["mean_std"] < r["max_std"]
    text = capsys.readouterr().out
    assert "report:" in text and "gray-level noise (section 3.2.1): 100 images" in text


def test_no_period_and_no_dropout_on_white_noise(tmp_path):
    p = tmp_path / "w.mcap"
    rng = np.random.default_rng(5)
    write_discs(p, rng.normal(0, 0.02, (2000, 2)), centroids=True, images=False)
    out = tmp_path / "w.json"
    assert main(["repeatability", str(p), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["period_frames"] == {"x": None, "y": None} and d["dropouts"] == []


def test_single_frame_writes_means_and_exits_non_zero(tmp_path, capsys):
    p = tmp_path / "one.mcap"
    write_discs(p, np.zeros((1, 2)), centroids=True, images=False)
    out = tmp_path / "one.json"
    assert main(["repeatability", str(p), "--json", str(out)]) == 2
    assert "at least 2" in capsys.readouterr().err
    d = json.loads(out.read_text())
    assert d["features"][0]["mean_x"] == pytest.approx(40.3) and d["features"][0]["std_x"] is None


def test_non_monotonic_stamps_are_reordered_with_a_note(tmp_path, capsys):
    p = tmp_path / "nm.mcap"
    st = T0_NS + np.arange(100) * PERIOD_NS
    st[[10, 11]] = st[[11, 10]]
    write_discs(p, _shifts(n=100), stamps_ns=st, centroids=True, images=False)
    assert main(["repeatability", str(p)]) == 0
    assert "went backwards" in capsys.readouterr().out


def test_missing_topics_and_corrupt_files_exit_2(tmp_path, capsys):
    p = tmp_path / "img_only_none.mcap"
    write_discs(p, np.zeros((3, 2)), centroids=True, images=False)
    assert main(["repeatability", str(p), "--source", "images"]) == 2
    assert "no sensor_msgs/msg/Image topic" in capsys.readouterr().err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all" * 10)
    assert main(["repeatability", str(junk)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ERROR:") and len(err.strip().splitlines()) == 1


def test_truncated_recording_gives_partial_results(tmp_path, capsys):
    p = tmp_path / "t.mcap"
    write_discs(p, _shifts(n=400), centroids=True, images=False, chunk_size=4096)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "t.json"
    assert main(["repeatability", str(cut), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["truncated"] and 0 < d["extra"]["timebase"]["n_frames"] < 400
    assert "truncated" in capsys.readouterr().out


def test_bytes_damaged_mid_file_give_results_with_notes_not_a_crash(tmp_path, capsys):
    from vps_analysis.bag import BagWriter, pointcloud2
    p = tmp_path / "src.mcap"
    with BagWriter(p, compression=None, chunk_size=4096) as bag:
        bag.add_topic("/centroids", "sensor_msgs/msg/PointCloud2")
        for i in range(200):
            t = T0_NS + i * PERIOD_NS
            xy = np.random.default_rng(i).normal(100, 0.01, (4, 2)) + [[0, 0], [50, 0], [0, 50], [50, 50]]
            bag.write("/centroids", t, pointcloud2(np.arange(4), xy, np.full(4, 300.0), stamp_ns=t))
    data = bytearray(p.read_bytes())
    off = len(data) // 2
    data[off:off + 64] = b"\xff" * 64
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    rc = main(["repeatability", str(bad)])
    out, err = capsys.readouterr()
    if rc == 0:
        assert "4 feature(s)" in out
    else:
        assert rc == 2 and err.startswith("ERROR:") and len(err.strip().splitlines()) == 1


def test_report_with_dropped_frames_says_so(tmp_path, capsys):
    p = tmp_path / "g.mcap"
    keep = np.delete(np.arange(700), np.r_[100:130, 400:401])
    write_discs(p, _shifts(n=700)[keep], stamps_ns=T0_NS + keep * PERIOD_NS, centroids=True, images=False)
    out = tmp_path / "rep"
    assert main(["report", str(p), "--out", str(out), "--max-lag", "100"]) == 0
    d = json.loads((out / "summary.json").read_text())
    tb = d["extra"]["timebase"]
    assert tb["n_dropped"] == 31 and len(tb["gaps"]) == 2
    assert d["noise"] is None and "Image topic" in d["noise_note"]       # a centroids-only recording
    assert tb["gaps"][0]["start_s"] == pytest.approx(99 / 15)
    assert "dropped frame(s) in 2 gap(s)" in capsys.readouterr().out
    assert d["period_frames"]["x"] == pytest.approx(75, rel=0.05)
