import json

import numpy as np
import pytest

from vps_analysis.bag import BagWriter, image_msg
from vps_analysis.cli import main
from vps_analysis.stats.graynoise import PixelMoments, find_flat_regions, region_noise
from vps_centroid.sim.effects import GrayNoise

LEVELS = (55, 135, 200, 245)
NOISE = GrayNoise(sigma_gray=1.0, slope_per_gray=-0.4 / 190, reference_gray=55.0)  # 1.0 -> 0.6


def _scene():
    img = np.full((120, 200), 20.0)
    for k, lv in enumerate(LEVELS):
        img[10:50, 10 + 47 * k:50 + 47 * k] = lv
    img[70:110, 10:190] = np.linspace(20, 250, 180)[None, :]  # a ramp: not flat
    return img


def _frames(n, seed=0):
    rng = np.random.default_rng(seed)
    base = _scene()
    for _ in range(n):
        yield np.clip(np.rint(NOISE.apply_gray(base, rng)), 0, 255).astype(np.uint8)


def test_per_region_std_recovered_within_10_percent():
    mom = PixelMoments()
    for f in _frames(100):
        mom.add(f)
    boxes = find_flat_regions(mom.mean, size=30)
    regs = region_noise(mom, boxes)
    assert [round(r.level) for r in regs] == list(LEVELS)
    for r in regs:
        truth = float(NOISE.sigma_at(r.level))
        assert r.mean_std_corrected == pytest.approx(truth, rel=0.10)
        assert r.min_std < r.mean_std < r.max_std
    assert regs[0].mean_std > regs[-1].mean_std  # falls with intensity, as Fig. 3


def test_welford_equals_numpy():
    stack = np.random.default_rng(1).integers(0, 255, (20, 8, 9)).astype(np.uint8)
    mom = PixelMoments()
    for f in stack:
        mom.add(f)
    assert np.allclose(mom.var, stack.astype(float).var(axis=0, ddof=1))


def test_noise_command_on_a_recording(tmp_path):
    p = tmp_path / "n.mcap"
    with BagWriter(p) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        for i, f in enumerate(_frames(40, seed=2)):
            bag.write("/camera/image_raw", 10**9 + i, image_msg(f, 10**9 + i))
    out = tmp_path / "n.json"
    png = tmp_path / "fig3.png"
    assert main(["noise", str(p), "--json", str(out), "--plot", str(png)]) == 0
    d = json.loads(out.read_text())
    assert d["n_images"] == 40 and len(d["regions"]) == 4
    assert png.stat().st_size > 2000
    assert main(["noise", str(p), "--region", "10,10,30"]) == 2
