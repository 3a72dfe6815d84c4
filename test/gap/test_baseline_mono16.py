"""The baseline of a mono16 recording: levels and noise back on the simulator's 8-bit scale,
rendered as mono16 again (the simulator writes 257 image units per 8-bit level)."""
import numpy as np
import pytest

from vps_analysis.gap.baseline import make_baseline, simulate
from vps_analysis.gap.measure import measure
from vps_centroid.sim import Simulator
from vps_centroid.sim.effects import GrayNoise
from vps_centroid.sim.scene import Scene


def _obs(dtype, n=24):
    scene = Scene.stationary(radius_px=12.0, width=320, height=240, offset_px=(0.3, 0.1), dtype=dtype)
    sim = Simulator(scene, [GrayNoise(sigma_gray=1.5)], seed=3)
    frames = ((f.stamp_s, f.image) for f in sim.run(n))
    return scene, measure(frames, scene.target, n_frames=n, noise_frames=n)


@pytest.mark.parametrize("dtype, scale", [(np.uint8, 1.0), (np.uint16, 257.0)])
def test_baseline_levels_and_noise_are_on_the_8_bit_scale(dtype, scale):
    scene, obs = _obs(dtype)
    assert obs.gray_scale == scale
    base = make_baseline(obs, scene.camera, scene.target)
    assert base.scene.dtype == dtype
    np.testing.assert_allclose([base.scene.plate_level, base.scene.circle_level], scene.levels, atol=1.0)
    assert base.gray_noise.sigma_gray == pytest.approx(1.5, rel=0.15)
    # a replica of the baseline looks like the recording in image units
    rep = simulate(base, seed=1, n_frames=24)
    # the histogram modes of one noisy image: within one 8-bit level's bin either way
    np.testing.assert_allclose(rep.levels, obs.levels, atol=2.0 * scale)
    # the regions' mean levels (rounded, clipped values, as the camera gave them): within
    # 5 standard errors of a 24-frame mean of the noise (1.5 gray over a few thousand pixels)
    np.testing.assert_allclose([rep.noise.mean_plate, rep.noise.mean_circle],
                               [obs.noise.mean_plate, obs.noise.mean_circle], atol=0.05 * scale)


def test_saturated_circles_clip_in_the_baseline_as_in_the_recording(tmp_path):
    """Circles beyond full scale (the second generator clips them as a camera does): the
    baseline keeps the plate's noise, and its replicas' circles clip to no noise too."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from generator import Spec, generate

    from vps_analysis.bag import open_bag
    from vps_centroid.target import load_target
    generate(Spec(frames=24, circle=280.0, width=320, height=240, radius_px=10.0, seed=2), tmp_path / "s.mcap")
    bag = open_bag(tmp_path / "s.mcap")
    frames = (((fr.stamp_ns - 1_000_000_000) * 1e-9, fr.image) for fr in bag.images())
    tgt = load_target()
    obs = measure(frames, tgt, noise_frames=24)
    assert obs.noise.var_circle == 0.0
    base = make_baseline(obs, bag.camera_info(), tgt)
    assert base.gray_noise.slope_per_gray == 0.0
    assert base.gray_noise.sigma_gray == pytest.approx(0.7, rel=0.15)
    rep = simulate(base, seed=1, n_frames=24)
    assert rep.noise.var_circle == 0.0 and rep.noise.mean_circle == 255.0
    assert rep.noise.mean_plate == pytest.approx(obs.noise.mean_plate, abs=0.05)
