"""The gap diagnosis names JPEG compression in recordings of the second generator (JPEG
through cv2.imencode at a quality it is not told), alone and over line jitter; the
recompression test against OpenCV's own round trip."""
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, diagnose_recording, generate, heldout_fall  # noqa: E402

from vps_centroid.sim.effects.compression import jpeg_ghost  # noqa: E402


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


def test_compression_over_line_jitter_from_the_second_generator_both_named(tmp_path):
    rec = tmp_path / "c.mcap"
    # 140 frames: quality exact, jitter -0.7 %, fall 96.5 % (200 frames: -4.6 %, 98.2 %)
    generate(Spec(effects={"compression": {"quality": 55}, "line_jitter": {"sigma_px": 0.04, "correlation_lines": 0.0}},
                  frames=140, seed=41, width=320, height=240, radius_px=8.0), rec)
    d = diagnose_recording(rec)
    assert set(d.diagnosis) == {"compression", "line_jitter"}, d.verdict_text
    assert d.diagnosis[0] == "compression"
    fits = {e.name: e.params for e in d.effects}
    assert fits["compression"]["quality"] == 55
    assert abs(fits["line_jitter"]["white_equivalent_sigma_px"] / 0.04 - 1) < 0.2, fits["line_jitter"]
    # the replicas rendered through JPEG with the noise the camera had before it (JPEG at q 55
    # quantizes the plate's 0.7 gray to 0.016): their pixel statistics (the plate noise's
    # correlation along lines, 0.875) are the model's too
    assert heldout_fall(d) >= 0.8, d.heldout
