"""Random discs and noise never give a pose reported as good; the target itself always does.

The images are the fuzz generators of bench/bench_fuzz.py (seeded); bench_fuzz runs 200 of
each (the issue's campaign size), this test 40 of each."""
import dataclasses

import numpy as np
import pytest

from vps_centroid.consistency import ConsistencyOptions, check_pose, projected_circle_areas_px
from vps_centroid.errors import ParameterError
from vps_centroid.extract import extract
from vps_centroid.geometry import Pose
from vps_centroid.pose import PoseTracker
from vps_centroid.sim.fuzz import noise_image, random_discs_image
from vps_centroid.sim.scene import camera_for_radius, render_target
from vps_centroid.target import load_target

T = load_target()
CAM = camera_for_radius(15, T)


@pytest.mark.parametrize("make", [random_discs_image, noise_image])
def test_random_discs_and_noise_give_no_good_pose(make):
    rng = np.random.default_rng(2024)
    good = 0
    reasons = set()
    for _ in range(40):
        step = PoseTracker(T, CAM).process(extract(make(rng, (CAM.height, CAM.width))))
        good += bool(step.estimate)
        if not step.estimate and step.estimate.reason:
            reasons.add(step.estimate.reason.split(":")[0])
    assert good == 0, f"{good} of 40 chance images gave a pose reported as good"
    assert reasons                                   # each refusal carries its reason


@pytest.mark.parametrize("tilt, offset, estimator", [(0, (0.0, 0.0), "weighted"), (50, (0.01, -0.006), "binary"),
                                                     (35, (0.045, 0.0), "ellipse")])
def test_the_target_passes(tilt, offset, estimator):
    pose = Pose.facing(0.5, tilt_deg=tilt, tilt_axis=(1, 0.3, 0), offset_m=offset)
    frame = render_target(CAM, T, pose)
    step = PoseTracker(T, CAM).process(extract(frame.image, estimator=estimator))
    assert step.estimate, step.estimate.reason
    assert np.linalg.norm(step.estimate.position_m - pose.translation_m) < 1e-3


def test_each_test_refuses_with_its_reason():
    pose = Pose.facing(0.5, tilt_deg=20, tilt_axis=(1, 0, 0))
    feats = extract(render_target(CAM, T, pose).image)
    tr = PoseTracker(T, CAM)
    step = tr.process(feats)
    est, ident = step.estimate, step.identification
    assert check_pose(est, ident, feats, T, CAM) is None
    half = dataclasses.replace(T, radius_m=T.radius_m * 0.5)       # the blobs are 4x too large
    assert "area" in check_pose(est, ident, feats, half, CAM)
    assert "RMS" in check_pose(dataclasses.replace(est, reprojection_rms_px=1.5), ident, feats, T, CAM)
    few = dataclasses.replace(est, ids=est.ids[:5])
    assert "only 5 features" in check_pose(few, ident, feats, T, CAM)
    strip = dataclasses.replace(est, ids=np.arange(6) * 6)           # one column of six
    assert "grid cell" in check_pose(strip, ident, feats, T, CAM, ConsistencyOptions(min_features=6))
    with pytest.raises(ParameterError):
        ConsistencyOptions(area_ratio=(1.2, 2.0))


def test_projected_area_of_a_front_on_circle():
    pose = Pose.facing(0.5)
    a = projected_circle_areas_px(CAM, pose, T.points()[:1], T.radius_m, n=64)
    r = CAM.fx * T.radius_m / 0.5
    assert a[0] == pytest.approx(np.pi * r * r, rel=2e-3)          # a 64-gon: 1 - sin(2pi/64)/(2pi/64)
