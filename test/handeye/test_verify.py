"""Verification on a simulated UR5 with a 0.05 deg offset on joint 2 (projected centres with
noise, block-averaged per station): the error pattern, the joint offset it points to, and
the FTS verdicts."""
import math

import numpy as np
import pytest

from vps_centroid.averaging import average_poses
from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose
from vps_centroid.handeye import calibrate_hand_eye, view_from_points
from vps_centroid.pose import PoseOptions, estimate_pose
from vps_centroid.sim.robot import RobotErrors, robot_motion, robot_motion_to, ur5, verification_program, viewing_poses
from vps_centroid.target import load_target
from vps_centroid.verify import FTS_REQUIREMENTS, Station, verify

pytestmark = pytest.mark.slow
CAM = CameraModel(640, 480, 800.0, 800.0, 319.5, 239.5)
X = Pose(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.0, 0.05, 0.03])
Y = Pose(np.diag([1.0, -1.0, -1.0]), [-0.55, -0.11, -0.05])
Q0 = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
TGT = load_target()
SIGMA_PX = 0.02
NOFIX = PoseOptions(compensate_tilt=False)


def _noisy(c, rng):
    return CAM.project(c.apply(TGT.points())) + rng.normal(0.0, SIGMA_PX, (TGT.count, 2))


@pytest.fixture(scope="module")
def run():
    rng = np.random.default_rng(0)
    arm = ur5()
    err = RobotErrors(joint_offset_rad={2: math.radians(0.05)}, repeat_sigma_m=2e-6)
    cal = robot_motion(arm, err, X, Y, viewing_poses(15, 1, distance_m=(0.3, 0.4), tilt_deg=20.0), q0=Q0)
    views = [view_from_points(str(k), b, TGT.ids, _noisy(c, rng), TGT, CAM, NOFIX)
             for k, (c, b) in enumerate(zip(cal.camera_poses, cal.commanded))]
    he = calibrate_hand_eye(views, TGT.points(), CAM)
    wp, labels = verification_program(arm, X, Y)
    mot = robot_motion_to(arm, err, X, Y, wp, q0=Q0, labels=labels, rng=1)
    stations = []
    for c, b, lab, q in zip(mot.camera_poses, mot.commanded, mot.labels, mot.joints_rad):
        est = [estimate_pose(TGT.ids, TGT, CAM, NOFIX, image_xy=_noisy(c, rng)) for _ in range(32)]
        av = average_poses(np.array([e.position_m for e in est]), np.array([e.quaternion for e in est]))
        stations.append(Station.from_average(lab, b, av, joints_rad=q))
    return verify(stations, he.x, he.y, he.covariance, arm=arm), mot


def test_accuracy_errors_are_the_joint_offsets_and_within_their_uncertainty(run):
    res, mot = run
    assert len(res.accuracy) == len(mot.commanded)
    rot = np.array([a["rotation_error_norm_deg"] for a in res.accuracy])
    # the hand-eye absorbs part of the offset; what is left is a few hundredths of a degree
    assert np.all(rot > 0.01) and np.all(rot < 0.06)


def test_the_joint_offset_fit_names_joint_2(run):
    res, _ = run
    jf = res.joint_fit.to_dict()
    assert jf["significant"] and 2 in jf["significant"]
    k = jf["joints"].index(2)
    assert abs(jf["offsets_deg"][k] - 0.05) < 4 * jf["std_deg"][k] + 0.015


def test_repeatability_and_steps(run):
    res, _ = run
    reps = {r["label"]: r for r in res.repeatability}
    assert reps["P0"]["returns"] == 4 and reps["P1"]["returns"] == 3
    # the robot repeats to 2 um; the camera's per-visit std is ~15 um: spread < 4 u
    for r in reps.values():
        assert np.all(np.array(r["position_spread_max_mm"]) < 4 * np.array(r["camera_std_per_visit_mm"]) + 0.01)
    assert len(res.incremental) == 3
    for i in res.incremental:
        assert np.all(np.abs(i["step_error_mm"]) < 4 * np.array(i["step_error_std_mm"]) + 1e-3)


def test_verdicts_say_what_this_camera_can_verify(run):
    res, _ = run
    v = {x.requirement.name: x for x in res.verdicts}
    assert set(v) == {r.name for r in FTS_REQUIREMENTS}
    assert v["accuracy"].verdict == "can verify" and v["accuracy"].meets is True
    assert v["repeatability"].verdict in ("can verify", "marginal")
    assert v["incremental"].verdict == "cannot" and v["incremental"].images_needed > 32
    # M scales as 1 / u^2: more images needed for the tighter requirement
    assert v["incremental"].images_needed > v["repeatability"].images_needed
