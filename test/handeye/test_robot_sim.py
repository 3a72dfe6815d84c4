"""The simulated arm: forward/inverse kinematics, its errors, and the pose programs."""
import math

import numpy as np
import pytest

from vps_centroid.errors import ParameterError
from vps_centroid.geometry import Pose
from vps_centroid.handeye import inverse, pose_error
from vps_centroid.sim.robot import RobotErrors, robot_motion_to, ur5, verification_program, viewing_poses

Q0 = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0])
X = Pose(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.0, 0.05, 0.03])
Y = Pose(np.diag([1.0, -1.0, -1.0]), [-0.55, -0.11, -0.05])


def test_ur5_home_points_the_flange_down():
    p = ur5().forward(Q0)
    assert np.allclose(p.rotation[:, 2], [0, 0, -1], atol=1e-12)
    # by hand from the DH table: upper arm up (|a2| + d1), forearm out (|a3|), wrist 2 out (d5),
    # flange down (-d6), shoulder offset -d4
    assert np.allclose(p.translation_m, [-(0.39225 + 0.09465), -0.10915, 0.089159 + 0.425 - 0.0823], atol=1e-12)


def test_inverse_kinematics_round_trip():
    arm = ur5()
    q = Q0 + np.radians([10, 5, -8, 3, 4, -6])
    want = arm.forward(q)
    got = arm.inverse(want, Q0)
    dp, dr = pose_error(want, arm.forward(got))
    assert np.linalg.norm(dp) < 1e-9 and np.linalg.norm(dr) < 1e-9
    with pytest.raises(ParameterError, match="reach"):
        arm.inverse(Pose(np.eye(3), [3.0, 0.0, 0.0]), Q0)


def test_a_joint_offset_rotates_the_flange_by_that_angle():
    arm = ur5()
    true = arm.with_errors(RobotErrors(joint_offset_rad={2: math.radians(0.05)}))
    _, dr = pose_error(arm.forward(Q0), true.forward(Q0))
    # joints 2, 3, 4 of the UR5 are parallel: an offset on one turns the flange by it
    assert math.isclose(math.degrees(np.linalg.norm(dr)), 0.05, rel_tol=1e-6)
    longer = arm.with_errors(RobotErrors(a_error_m={1: 0.001}))
    dp, _ = pose_error(arm.forward(Q0), longer.forward(Q0))
    assert math.isclose(np.linalg.norm(dp), 0.001, rel_tol=1e-6)


def test_motion_shows_the_camera_what_the_true_arm_did():
    arm = ur5()
    wp, labels = verification_program(arm, X, Y, n_positions=4, returns=2, steps_m=(0.001,), rng=3)
    mot = robot_motion_to(arm, RobotErrors(joint_offset_rad={2: math.radians(0.05)}), X, Y, wp, q0=Q0, labels=labels)
    assert labels.count("P0") == 3 and labels.count("P1") == 2 and labels[-1] == "P0+1mm"
    for c, a, cmd in zip(mot.camera_poses, mot.actual, mot.commanded):
        back = Y.compose(inverse(c)).compose(inverse(X))
        assert np.linalg.norm(pose_error(a, back)[0]) < 1e-12
        assert np.linalg.norm(pose_error(cmd, a)[1]) > math.radians(0.04)     # the error is there
    for c in mot.camera_poses:                                                  # target in front
        assert 0.2 < c.translation_m[2] < 0.6


def test_viewing_poses_keep_the_target_front_on():
    for t in viewing_poses(50, 1, tilt_deg=20.0, roll_deg=10.0):
        assert math.degrees(math.acos(t.rotation[2, 2])) < 20.0 + 10.0 + 1e-9
        assert 0.4 <= t.translation_m[2] / t.rotation[2, 2] ** 0 <= 0.61
