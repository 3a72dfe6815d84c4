"""Hand-eye on a rendered sequence: 20 wrist poses with known wrist-to-camera and
base-to-target transforms, the simulator's image formation with gray noise of 1 gray level,
our weighted centroids with tilt compensation. The covariance-against-scatter study over 20
rendered seeds is bench/bench_handeye.py (about 2 min a seed here); its point-noise version is
in test_handeye_math.py."""
import math

import numpy as np
import pytest
from handeye_scenes import CAMERA, TARGET, X_TRUE, Y_TRUE, robot_poses

from vps_centroid.handeye import calibrate_hand_eye, pose_error, view_from_image
from vps_centroid.sim.effects import GrayNoise
from vps_centroid.sim.robot import render_sequence, viewing_poses


@pytest.mark.slow
def test_rendered_sequence_recovers_both_transforms():
    cams = viewing_poses(20, 7)
    frames = render_sequence(CAMERA, TARGET, cams, effects=[GrayNoise(sigma_gray=1.0)], seed=7, supersample=8)
    views = [view_from_image(str(k), b, f.image, TARGET, CAMERA) for k, (f, b) in
             enumerate(zip(frames, robot_poses(cams)))]
    assert all(len(v.ids) == 36 for v in views)
    res = calibrate_hand_eye(views, TARGET.points(), CAMERA)
    assert res.used == 20
    ex, rx = pose_error(X_TRUE, res.x)
    ey, ry = pose_error(Y_TRUE, res.y)
    assert np.linalg.norm(ex) < 1e-4 and np.linalg.norm(ey) < 1e-4                 # 0.1 mm
    assert math.degrees(np.linalg.norm(rx)) < 0.01 and math.degrees(np.linalg.norm(ry)) < 0.01
    # and within the reported uncertainty (4 sigma per component)
    sd = np.sqrt(np.diag(res.covariance))
    assert np.all(np.abs(np.concatenate([ex, rx, ey, ry])) < 4 * sd)
    # the refinement cannot be worse than where it started
    assert res.rms_px <= min(c.rms_px for c in res.closed_forms if c.x is not None) + 1e-9
    for c in res.closed_forms:
        cx, _ = pose_error(X_TRUE, c.x)
        assert np.linalg.norm(cx) < 1e-3                                             # all five near
