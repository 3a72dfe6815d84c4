"""CI subset of the scene x effect matrix (test/gap/matrix.py): a few small recordings from
both generators through the same run, scoring and three-outputs check as the full matrix."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import matrix  # noqa: E402


def _spec(**kw):
    s = {"id": 9000, "kind": "clean", "what": None, "gen": "sim", "target": "6x6", "res": "320x240",
         "encoding": "mono8", "levels": "normal", "tilt_deg": 0.0, "camera_info": "no_distortion", "frames": 120,
         "radius_px": 8.0, "seed": 3, "effects": {}, "magnitude": []}
    s.update(kw)
    return s


CASES = {
    # saturated mono16 circles, tilted target, a CameraInfo with (right) distortion: nothing to claim
    "sim_clean_saturated_mono16_tilt": _spec(levels="saturated", encoding="mono16", tilt_deg=35.0,
                                             camera_info="right", radius_px=7.0),
    # dark circles on a bright plate, 10 x 8 target
    "sim_clean_dark_10x8": _spec(id=9001, levels="dark_on_bright", target="10x8", radius_px=6.0, seed=4),
    # the second generator, line jitter at 10x its magnitude range's first step
    "gen2_line_jitter": _spec(id=9002, gen="gen2", kind="single", what=("line_jitter", 2),
                              effects={"line_jitter": {"sigma_px": 0.12}}, magnitude=[2], radius_px=8.0, seed=5),
}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("matrix")
    return {k: matrix.run_one(s, out, replicas=3) for k, s in CASES.items()}


def test_three_outputs_agree_on_every_recording(results):
    for k, r in results.items():
        assert r["consistency_problems"] == [], (k, r["consistency_problems"])


def test_clean_scenes_claim_nothing(results):
    for k in ("sim_clean_saturated_mono16_tilt", "sim_clean_dark_10x8"):
        r = results[k]
        assert r["false_claim"] is False, (k, r["diagnosis"], r["verdict_text"])
        assert r["verdict"] in ("no gap", "cannot tell"), (k, r["verdict_text"])


def test_saturated_circles_have_no_noise_gap(results):
    r = results["sim_clean_saturated_mono16_tilt"]
    assert r["gap"] < 10 * max(r["floor"], 0.3), r["verdict_text"]


def test_second_generator_line_jitter_first(results):
    r = results["gen2_line_jitter"]
    assert r["right_first"], (r["diagnosis"], r["verdict_text"])
    assert all(p["ok"] for p in r["params"]), r["params"]


def test_detection_limits_are_written_from_whatever_rows_exist(tmp_path):
    # two line_jitter magnitudes: 1 of 2 named at the smallest, 2 of 2 at the next; one error row
    def row(m, named, verdict="explained"):
        return {"spec": {"kind": "single", "what": ["line_jitter", m], "magnitude": [m], "frames": 300, "res": "VGA"},
                "verdict": verdict, "diagnosis": ["line_jitter"] if named else []}
    rows = [row(0, True), row(0, False), row(1, True), row(1, True), row(2, False, "error")]
    curves = matrix.limits(rows)
    assert curves["line_jitter"]["detection_limit"] == matrix.MAGNITUDES["line_jitter"][1]["sigma_px"]
    from vps_analysis.gap import limits as lim
    entries = lim.table(curves)
    assert entries["line_jitter"] == ("sigma_px", 0.035, "named at 0.012: 1/2, 0.035: 2/2")
    assert entries["slow_drift"][1] is None and "no single-effect" in entries["slow_drift"][2]
    src = lim.source_text(rows, "matrix.py --sample 4")
    assert src == "matrix.py --sample 4: 5 recordings (300-300 frames; VGA), 2-2 per magnitude"
    p = tmp_path / "limits.py"
    p.write_text(Path(lim.__file__).read_text())
    lim.write(entries, src, p)
    ns: dict = {}
    exec(compile(p.read_text(), str(p), "exec"), ns)
    assert ns["DETECTION_LIMITS"] == entries and ns["SOURCE"] == src
    assert "0.035" in ns["help_text"]() and src in ns["help_text"]()
