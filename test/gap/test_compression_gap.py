"""The gap diagnosis names JPEG compression in recordings of the second generator (JPEG
through cv2.imencode at a quality it is not told), alone and over line jitter; the
recompression test against OpenCV's own round trip."""
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, generate  # noqa: E402

from vps_centroid.sim.effects.compression import jpeg_ghost  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _frame(seed=0):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:240, 0:320]
    img = np.where((xx - 160.3) ** 2 + (yy - 119.6) ** 2 < 64, 210.0, 40.0) + 0.7 * rng.standard_normal((240, 320))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_recompression_test_reads_the_quality_and_nothing_on_raw_frames():
    raw = [_frame(s) for s in range(2)]
    assert jpeg_ghost(raw)["quality"] is None
    for q in (23, 55, 90):
        jp = [cv2.imdecode(cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, q])[1], cv2.IMREAD_UNCHANGED)
              for f in raw]
        g = jpeg_ghost(jp)
        # the same encoder's tables put every coefficient back: (almost) no change at q
        assert g["quality"] == q and g["err"] < 0.6 * g["neighbours"] and g["err"] < g["err_100"], g


def _diagnose(tmp_path, effects, seed):
    rec = tmp_path / "c.mcap"
    generate(Spec(effects=effects, frames=200, seed=seed, width=320, height=240, radius_px=8.0), rec)
    out = tmp_path / "c.json"
    r = subprocess.run([sys.executable, "-m", "vps_analysis", "gap", str(rec), "--replicas", "3", "--json", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(out.read_text())


def _fall(d):
    h = d["heldout"]
    return (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"])


def test_compression_over_line_jitter_from_the_second_generator_both_named(tmp_path):
    d = _diagnose(tmp_path, {"compression": {"quality": 55},
                             "line_jitter": {"sigma_px": 0.04, "correlation_lines": 0.0}}, 41)
    assert set(d["diagnosis"]) == {"compression", "line_jitter"}, d["verdict_text"]
    assert d["diagnosis"][0] == "compression"
    fits = {e["name"]: e["params"] for e in d["effects"]}
    assert fits["compression"]["quality"] == 55
    assert abs(fits["line_jitter"]["white_equivalent_sigma_px"] / 0.04 - 1) < 0.2, fits["line_jitter"]
    # the test set's criterion (run_testset.py): >= 50 % of the way to the floor (74 % here;
    # what remains is the plate noise's correlation along lines, which JPEG raises: the model
    # renders JPEG's centroid and area changes, not its pixel statistics)
    assert _fall(d) >= 0.5
