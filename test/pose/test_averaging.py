"""Block-averaged poses: proper quaternion mean, and a covariance of the mean that stays
honest when the jitter is correlated in time (where S / M is several times too small)."""
import cv2
import numpy as np
import pytest

from vps_centroid.averaging import BlockAverager, average_poses, block_mean_variance
from vps_centroid.errors import ParameterError
from vps_centroid.geometry import Pose
from vps_centroid.pose import PoseTracker
from vps_centroid.target import load_target

BASE = Pose.facing(0.5, tilt_deg=25, tilt_axis=(1, 1, 0))


def jitter_series(n, phi, rng, scale=1e-4):
    e = rng.normal(size=(n, 6))
    x = np.empty_like(e)
    x[0] = e[0]
    for i in range(1, n):
        x[i] = phi * x[i - 1] + np.sqrt(1 - phi ** 2) * e[i]
    return x * scale


def poses_from(x):
    out = []
    for d in x:
        out.append(Pose(cv2.Rodrigues(d[3:])[0] @ BASE.rotation, BASE.translation_m + d[:3]))
    return out


def run_blocks(x, m, history_blocks=8):
    av = BlockAverager(m, history_blocks=history_blocks)
    outs = []
    for p in poses_from(x):
        o = av.add(p.translation_m, p.quaternion)
        if o is not None:
            outs.append(o)
    return outs


def observed_over_predicted(outs):
    dev = np.array([np.r_[o.position_m - BASE.translation_m,
                          cv2.Rodrigues(o.pose.rotation @ BASE.rotation.T)[0].ravel()] for o in outs])
    pred = np.mean([np.diag(o.covariance) for o in outs], axis=0)
    naive = np.mean([np.diag(o.naive_covariance) for o in outs], axis=0)
    obs = dev.var(axis=0)
    return obs / pred, obs / naive


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.8])
def test_block_covariance_honest_under_ar1_jitter(phi):
    rng = np.random.default_rng(3)
    outs = run_blocks(jitter_series(32 * 200, phi, rng), 32)
    honest, naive = observed_over_predicted(outs)
    assert np.all((honest > 0.7) & (honest < 1.4)), honest
    if phi >= 0.5:
        assert np.all(naive > 2.0), naive                     # S / M is far too small
    c_true = 1 + 2 * sum((1 - k / 32) * phi ** k for k in range(1, 32))
    neff = np.mean([o.n_effective for o in outs[8:]], axis=0)
    assert np.allclose(neff, 32 / c_true, rtol=0.35)


def test_block_covariance_honest_under_periodic_sync_wobble():
    rng = np.random.default_rng(4)
    n = 32 * 200
    t = np.arange(n)
    x = 0.7 * np.sin(2 * np.pi * t / 75.0 + 1.0)[:, None] * np.ones(6) + 0.7 * rng.normal(size=(n, 6))
    honest, naive = observed_over_predicted(run_blocks(x * 1e-4, 32))
    assert np.all((honest > 0.7) & (honest < 1.4)), honest
    assert np.all(naive > 4)


def test_first_block_alone_is_conservative_for_white_jitter():
    rng = np.random.default_rng(5)
    ratios = []
    for _ in range(300):
        b = rng.normal(size=(32, 1))
        v, _ = block_mean_variance(b)
        ratios.append(v[0])
    # true variance of the mean is 1 / 32; never reported smaller on average
    assert 1.0 / 32 <= np.mean(ratios) <= 1.8 / 32


def test_quaternion_mean_and_stamp():
    rots = [cv2.Rodrigues(np.array([0, 0, a]))[0] @ BASE.rotation for a in (-0.01, 0.0, 0.01)]
    q = np.array([Pose(r, BASE.translation_m).quaternion for r in rots])
    q[1] = -q[1]                                            # same rotation, other sign
    avg = average_poses(np.tile(BASE.translation_m, (3, 1)), q, stamps_s=[1.0, 2.0, 4.0])
    assert avg.pose.angle_to(BASE) < 1e-7      # arccos' resolution near 0 is sqrt(2 eps) = 2.1e-8 rad
    assert avg.stamp_s == pytest.approx(7 / 3)
    d = avg.to_dict()
    assert np.array(d["covariance"]).shape == (6, 6) and d["n_frames"] == 3


def test_averager_validation_and_reset():
    with pytest.raises(ParameterError, match="block_size"):
        BlockAverager(2)
    av = BlockAverager(3)
    av.add(BASE.translation_m, BASE.quaternion)
    av.reset()
    assert len(av) == 0
    with pytest.raises(ParameterError, match="unit quaternion"):
        av.add(BASE.translation_m, [0, 0, 0, 2.0])


def test_tracker_restarts_block_when_target_moves():
    from vps_centroid.camera import CameraModel
    from vps_centroid.tilt import tilt_bias_px
    t = load_target()
    cam = CameraModel(640, 480, 800.0, 800.0, 319.5, 239.5)
    tracker = PoseTracker(t, cam, block_size=4)
    rng = np.random.default_rng(0)
    averaged, restarts = [], 0
    for k in range(14):
        pose = Pose.facing(0.5, offset_m=(0.0005 * (k >= 6), 0.0))     # a 0.5 mm step at frame 6
        xc = pose.apply(t.points())
        px = np.stack([800 * xc[:, 0] / xc[:, 2] + 319.5, 800 * xc[:, 1] / xc[:, 2] + 239.5], axis=1)
        px += tilt_bias_px(cam, pose, t.points(), t.radius_m) + rng.normal(0, 0.01, px.shape)
        step = tracker.process(px)
        assert step.estimate
        restarts += step.block_restarted
        if step.averaged is not None:
            averaged.append(step.averaged)
    # frames 0-3 -> block, 4-5 dropped by the move, 6-9 and 10-13 -> blocks
    assert restarts == 1 and len(averaged) == 3
    assert averaged[0].position_m[0] == pytest.approx(0.0, abs=2e-5)
    assert averaged[1].position_m[0] == pytest.approx(0.0005, abs=2e-5)
