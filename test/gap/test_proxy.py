"""The gap diagnosis's proxies against full simulation (the simulator is the reference)."""
import numpy as np

from vps_analysis.gap.baseline import fit_pose
from vps_analysis.gap.measure import measure
from vps_analysis.gap.proxy import Proxy, line_weights
from vps_centroid.sim.effects import GrayNoise, LensDistortion, LineJitter, SyncWobble, Vibration
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator

SCENE = Scene.stationary(radius_px=15.0, offset_px=(0.27, -0.13))


def _obs(effects, n, seed):
    sim = Simulator(SCENE, [GrayNoise(sigma_gray=0.5)] + effects, seed=seed)
    return measure(((f.stamp_s, f.image) for f in sim.run(n)), SCENE.target)


def _std(xy, axis):
    return float(np.mean(np.std(xy[..., axis] - xy[..., axis].mean(0), 0)))


def _proxy(obs, seed=5):
    pose = fit_pose(SCENE.camera, SCENE.target, obs.ids, obs.ref_xy)
    return Proxy(seed, obs.t_s, obs.ref_xy, obs.radius_px, 480, SCENE.camera, SCENE.target, pose, obs.ids)


def test_line_weights_are_area_shares():
    w = line_weights(np.array([[100.0, 50.3]]), np.array([15.0]), 120)
    assert abs(w.sum() - 1.0) < 1e-12
    # the middle line of a r = 15 disc carries about 2r / (pi r^2) of its area
    assert abs(w[50, 0] - 30.0 / (np.pi * 225.0)) < 0.002


def test_line_jitter_proxy_matches_simulated_std_x():
    base = _obs([], 120, 1)
    sim = _obs([LineJitter(sigma_px=0.08)], 120, 1)
    px = _proxy(base)
    model = base.xy + px.displacement("line_jitter", {"sigma_px": 0.08})
    assert abs(_std(model, 0) / _std(sim.xy, 0) - 1) < 0.1
    assert abs(_std(model, 1) / _std(sim.xy, 1) - 1) < 0.1


def test_frame_shift_proxies_match_simulation():
    base = _obs([], 150, 2)
    for eff, params in ((SyncWobble(amplitude_x_px=0.03, amplitude_y_px=0.01, period_s=3.0),
                         {"amplitude_x_px": 0.03, "amplitude_y_px": 0.01, "period_s": 3.0}),
                        (Vibration(sigma_x_px=0.02, sigma_y_px=0.015, correlation_time_s=0.2),
                         {"sigma_x_px": 0.02, "sigma_y_px": 0.015, "correlation_time_s": 0.2})):
        sim = _obs([eff], 150, 2)
        model = base.xy + _proxy(base).displacement(eff.name, params)
        for ax in (0, 1):
            assert abs(_std(model, ax) / _std(sim.xy, ax) - 1) < 0.15, (eff.name, ax)


def test_lens_proxy_matches_simulated_mean_positions():
    base = _obs([], 10, 3)
    sim = _obs([LensDistortion(k1=0.1)], 10, 3)
    d = _proxy(base).displacement("lens_distortion", {"k1": 0.1})[0]
    true_shift = np.nanmean(sim.xy, 0) - np.nanmean(base.xy, 0)
    assert np.abs(true_shift).max() > 0.1                      # the effect is there
    # measured: the proxy (distorted centre) runs ~3 % larger than the simulated centroid shift
    # (centroid of the distorted disc vs distorted centre, and the supersampled formation); a
    # uniform part is absorbed by the pose fit. 5 % of k1 is well inside the 0.03 target.
    e = d - true_shift
    assert np.abs(e - e.mean(0)).max() < 0.05 * np.abs(true_shift).max()
