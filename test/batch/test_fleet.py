"""The fleet page's statistics on a synthetic fleet table: robust z, trends, verdict changes."""
import datetime as dt

import numpy as np
import pytest

from vps_analysis.batch.fleet import Z_OUTLIER, outliers, robust_z, trends, verdict_changes, write_fleet_page
from vps_analysis.batch.results import compact_gap, gap_verdict
from vps_analysis.batch.table import SCHEMA_FIELDS, identity


def test_robust_z_is_the_modified_z_score():
    # median 1, absolute deviations (0, .1, .1, 0, 4): MAD 0.1, z = 0.6745 (v - 1) / 0.1
    z = robust_z([1.0, 1.1, 0.9, 1.0, 5.0])
    assert z == pytest.approx([0.0, 0.6745, -0.6745, 0.0, 26.98])
    # MAD 0 (most values equal): the mean absolute deviation (0.8 / 5) x 1.2533 scales it
    z = robust_z([2.0, 2.0, 2.0, 2.0, 2.8])
    assert z[-1] == pytest.approx(0.8 / (1.2533 * 0.16))
    assert np.isnan(robust_z([1.0, np.nan, 2.0, 3.0])[1])


def _fleet(seed=0, n_cam=6, n_day=10):
    """std x of 6 cameras x 10 days with 5 % day-to-day scatter; cam5's grows 0.02 -> 0.2 px."""
    rng = np.random.default_rng(seed)
    rows = []
    for c in range(n_cam):
        for d in range(n_day):
            base = 0.02 * (1 + 0.1 * c)
            v = (0.02 + 0.02 * d if c == 5 else base) * (1 + 0.05 * rng.standard_normal())
            bad = c == 5 and d >= 4
            r = {n: None for n, _ in SCHEMA_FIELDS}
            r.update(camera_id=f"cam{c}", recording=f"cam{c}_{d}.mcap", path=f"/f/cam{c}/{d}.mcap",
                     start_time=dt.datetime(2026, 3, 1 + d, tzinfo=dt.timezone.utc), std_x_px=v,
                     std_y_px=0.015 * (1 + 0.05 * rng.standard_normal()), report_status="done",
                     gap_verdict="explained" if bad else "no gap", gap_effects=["line_jitter"] if bad else [])
            rows.append(r)
    return rows


def test_the_camera_whose_jitter_grows_is_the_only_trend():
    tr = trends(_fleet())
    flagged = {(t["camera"], t["statistic"]) for t in tr if t["flagged"]}
    assert flagged == {("cam5", "std_x_px")}
    (t,) = [t for t in tr if t["flagged"]]
    assert t["tau"] > 0.9 and t["slope_per_day"] == pytest.approx(0.02, rel=0.15)


def test_outliers_are_cam5s_late_days():
    rows = _fleet()
    out = outliers(rows)
    assert out and {o["camera"] for o in out} == {"cam5"} and {o["statistic"] for o in out} == {"std_x_px"}
    # from day 3 on, cam5's std x (>= 0.06 px) is over twice the fleet median (about 0.025)
    days = {rows[o["row"]]["start_time"].day for o in out}
    assert set(range(3, 11)) <= days and 1 not in days
    assert all(abs(o["z"]) > Z_OUTLIER for o in out)


def test_verdict_change_found_once_with_its_effect():
    (c,) = verdict_changes(_fleet())
    assert c["camera"] == "cam5"
    assert (c["from"]["gap_verdict"], c["to"]["gap_verdict"]) == ("no gap", "explained")
    assert c["to"]["start_time"].day == 5 and c["to"]["gap_effects"] == ["line_jitter"]


def _verdicts(*seq):
    return [{"camera_id": "c", "start_time": dt.datetime(2026, 3, 1 + d, tzinfo=dt.timezone.utc),
             "gap_verdict": v, "gap_effects": ["line_jitter"] if v != "no gap" else []} for d, v in enumerate(seq)]


def test_a_one_recording_flip_is_not_a_change_of_the_camera():
    """A verdict at its boundary flips for one recording and back: not a change; the same flip
    held for two recordings is one; a flip on the newest recording is not confirmed yet."""
    E, P = "explained", "partly explained"
    ch = verdict_changes(_verdicts(E, E, P, E, E, E))
    assert [(c["kind"], c["n"], c["to"]["start_time"].day) for c in ch] == [("single", 1, 3)]
    (c,) = verdict_changes(_verdicts(E, E, P, P, E, E), hold=3)
    assert (c["kind"], c["n"]) == ("single", 2)
    ch = verdict_changes(_verdicts(E, E, P, P, P, E))
    assert [(c["kind"], c["n"]) for c in ch] == [("change", 3), ("latest", 1)]
    assert ch[0]["from"]["start_time"].day == 2 and ch[1]["from"]["start_time"].day == 5
    # a flip to a third verdict and on: compared with the verdict held, not with the flip
    ch = verdict_changes(_verdicts(E, "no gap", P, P))
    assert [(c["kind"], c["from"]["gap_verdict"], c["to"]["gap_verdict"]) for c in ch] == \
        [("single", E, "no gap"), ("change", E, P)]


def test_the_page_counts_only_held_changes(tmp_path):
    rows = _verdicts("explained", "explained", "partly explained", "explained", "explained")
    for r in rows:
        r.update(recording="x.mcap", std_x_px=0.02, std_y_px=0.02)
    page = write_fleet_page(rows, tmp_path / "f.html").read_text()
    changes = page.split("<h2>Cameras whose gap verdict changed</h2>")[1].split("<h2>")[0]
    assert "No camera's verdict changed." in changes and "partly explained (line_jitter) for 1 recording" in changes


def test_fleet_page_is_self_contained_and_names_cam5(tmp_path):
    p = write_fleet_page(_fleet(), tmp_path / "fleet.html", title="Synthetic fleet")
    page = p.read_text()
    assert "src='http" not in page and page.count("data:image/png;base64,") == 2   # std x, std y
    trend_table = page.split("<h2>Cameras with a trend</h2>")[1].split("<h2>")[0]
    assert "cam5" in trend_table and "cam4" not in trend_table
    changes = page.split("<h2>Cameras whose gap verdict changed</h2>")[1].split("<h2>")[0]
    assert "no gap" in changes and "explained (line_jitter)" in changes


def test_gap_verdict_from_the_diagnosis_fields():
    assert gap_verdict({"diagnosis": [], "unexplained": False}) == "no gap"
    assert gap_verdict({"diagnosis": ["line_jitter"], "unexplained": False}) == "explained"
    assert gap_verdict({"diagnosis": ["line_jitter"], "unexplained": True}) == "partly explained"
    assert gap_verdict({"diagnosis": [], "unexplained": True}) == "unexplained"
    assert gap_verdict({"conclusions": ["the target moves"]}) == "cannot tell"
    assert gap_verdict({"verdict": "cannot tell", "diagnosis": [], "unexplained": False}) == "cannot tell"
    g = compact_gap({"diagnosis": ["line_jitter"], "unexplained": False, "gap": 5.0, "floor": 0.6,
                     "effects": [{"name": "line_jitter", "selected": True,
                                  "params": {"sigma_px": 0.05, "kind": "white", "ok": True}},
                                 {"name": "vibration", "selected": False, "params": {"sigma_x_px": 1.0}}]})
    assert g["params"] == {"line_jitter.sigma_px": 0.05}


def test_identity_rules():
    probe = {"start_ns": 1_767_225_600_000_000_000, "duration_ns": 600_000_000_000,
             "custom_data": {"robot_id": "r17", "camera_id": "wrist"}}
    i = identity("s3://b/robot3/cam2/2026-04-01T08:30.mcap", probe,
                 r"(?P<robot>robot\d+)/(?P<camera>cam\d+)/(?P<start>[\dT:-]+)")
    assert (i["camera_id"], i["robot_id"], i["id_source"]) == ("cam2", "robot3", "pattern")
    assert i["start_time"] == dt.datetime(2026, 4, 1, 8, 30, tzinfo=dt.timezone.utc)
    assert i["duration_s"] == 600.0
    i = identity("/data/x.mcap", probe)
    assert (i["camera_id"], i["robot_id"], i["id_source"]) == ("wrist", "r17", "metadata")
    assert i["start_time"] == dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    i = identity("/data/x.mcap", {})
    assert (i["camera_id"], i["id_source"], i["start_time"]) == ("x", "path", None)
