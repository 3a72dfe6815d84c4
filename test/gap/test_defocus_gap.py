"""The gap diagnosis names a breathing defocus in a recording of the second generator (a
pillbox PSF whose radius breathes, its own model; not the catalogue's Gaussian) at
magnitudes it is not told, read from the circles' areas."""
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from generator import Spec, generate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_breathing_defocus_from_the_second_generator_is_named_and_fitted(tmp_path):
    rec = tmp_path / "d.mcap"
    truth = generate(Spec(effects={"defocus": {"radius_px": 1.6, "amplitude_px": 0.8, "period_s": 4.0}}, frames=200,
                          seed=41, width=320, height=240, radius_px=8.0), rec)
    # the catalogue's Gaussian that changes a disc's area as much as the pillbox (0.92 +- 0.44 px;
    # by std the pillbox is 0.8 +- 0.4 px, and a model read from areas cannot see that std)
    want = truth["catalogue_equivalent"]["defocus"]["area_equivalent"]
    out = tmp_path / "d.json"
    r = subprocess.run([sys.executable, "-m", "vps_analysis", "gap", str(rec), "--replicas", "3", "--json", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(out.read_text())
    assert d["diagnosis"][0] == "defocus", d["verdict_text"]
    fit = next(e for e in d["effects"] if e["name"] == "defocus")["params"]
    assert abs(fit["sigma_px"] / want["sigma_px"] - 1) < 0.2, (fit, want)
    assert abs(fit["amplitude_px"] / want["amplitude_px"] - 1) < 0.2, (fit, want)
    assert abs(fit["period_s"] / 4.0 - 1) < 0.05, fit
    h = d["heldout"]
    assert (h["gap_before"] - h["gap_after"]) / (h["gap_before"] - h["floor"]) >= 0.8
