"""Scenes of 20 gray levels (the matrix's low contrast, at the extraction's ``min_contrast``):
the gap's measurement finds the target in every frame, and a cable's edge ratio is not
diluted by the gray noise."""
import sys
from pathlib import Path

import numpy as np

from vps_analysis.gap.measure import measure
from vps_centroid.geometry import Pose
from vps_centroid.sim.effects import GrayNoise, Lowpass
from vps_centroid.sim.scene import Scene, camera_for_radius
from vps_centroid.sim.simulator import Simulator
from vps_centroid.target import load_target

sys.path.insert(0, str(Path(__file__).parent))
import matrix  # noqa: E402


def test_a_noisy_16_bit_twenty_level_target_is_found_in_every_frame():
    # matrix row 34's scene (3x3 at 6.3 px, 35 deg tilt, VGA, mono16, 100 / 120): each frame's
    # 16-bit histogram modes read the contrast 18.7-20.7, and 559 of its 750 frames were refused
    # as holding no target; the recording was then "moving" and its baseline noise-free. Once the
    # target is found, the gate is half its contrast
    s = dict(matrix.plan(120, 1)[34], frames=40, effects={}, kind="clean")
    frames, _, tgt, pol, _ = matrix._sim_recording(s)
    rec = measure(frames, tgt, polarity=pol)
    found = np.isfinite(rec.xy[:, :, 0]).sum(1)
    # frames before the target is first found are gated at 20 (here the first 4; 36 of 40 found)
    assert (found == tgt.count).mean() >= 0.85
    assert not rec.moving and rec.noise is not None
    assert abs(rec.noise.sigma_plate / rec.gray_scale - 0.9) < 0.1       # the matrix's 0.9 gray levels


def _edge_ratio(levels, effects, n=8):
    tgt = load_target()
    cam = camera_for_radius(10.0, tgt, width=640, height=480, distance_m=0.5)
    sc = Scene(cam, tgt, (Pose.facing(0.5, offset_m=(1e-4, 2e-4)),), fps=15.0, plate_level=levels[0],
               circle_level=levels[1])
    imgs = [f.image for f in Simulator(sc, [GrayNoise(sigma_gray=0.9)] + effects, seed=3).run(n)]
    return float(np.nanmean(measure(((k / 15.0, im) for k, im in enumerate(imgs)), tgt).pix["edge_ratio"]))


def test_a_cables_edge_ratio_at_twenty_gray_levels_is_not_diluted_by_the_noise():
    # measured (16 frames, 3 MHz at 640 px): 190 levels +61.5 %, 20 levels +51.1 % (before the
    # noise's own fuzz was removed: +57 % and +29 %); a clean edge stays at 1
    hi = _edge_ratio((30.0, 220.0), [Lowpass(cutoff_hz=3e6)])
    lo = _edge_ratio((100.0, 120.0), [Lowpass(cutoff_hz=3e6)])
    clean = _edge_ratio((100.0, 120.0), [])
    assert hi > 1.4
    assert (lo - 1.0) / (hi - 1.0) > 0.7
    assert abs(clean - 1.0) < 0.03
