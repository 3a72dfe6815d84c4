"""The live path, launch-free: verify_node in its own process (Fast DDS profile of the
package, LOCALHOST, this helper's domain id), fed reported tool poses and camera poses by
this process; its deviation topic must show the offset the camera saw, stamped with the
image, the robot pose interpolated to the image stamp."""
import json
import math
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", r"module 'sre_\w+' is deprecated", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401

from geometry_msgs.msg import PoseStamped  # noqa: E402
from handeye_scenes import CAMERA, TARGET, X_TRUE, Y_TRUE, point_views  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from vps_analysis.cli import write_json  # noqa: E402
from vps_centroid.geometry import Pose, rotation_about  # noqa: E402
from vps_centroid.handeye import calibrate_hand_eye, inverse, pose_error  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.verify_node import pose_from_msg  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[2]
PROFILE = REPO / "config" / "fastdds_shm.xml"
DOMAIN = int(os.environ.get("VPS_TEST_DOMAIN_ID", "26"))
T0 = 1_700_000_000_000_000_000
STEP_NS = 20_000_000


def reported(k: float) -> Pose:
    """The robot's reported wrist pose moving at 10 mm/s along base x (k = 20 ms ticks)."""
    b = Y_TRUE.compose(inverse(Pose.facing(0.5))).compose(inverse(X_TRUE))
    return Pose(b.rotation, b.translation_m + np.array([0.0002 * k, 0.0, 0.0]))


OFFSET_M = np.array([0.001, -0.0005, 0.0])
OFFSET_ROT = rotation_about((0.0, 0.0, 1.0), math.radians(0.02))


def actual(k: float) -> Pose:
    r = reported(k)
    return Pose(OFFSET_ROT @ r.rotation, r.translation_m + OFFSET_M)


def test_verify_node_publishes_the_deviation_at_the_image_stamp(tmp_path):
    he = calibrate_hand_eye(point_views(1), TARGET.points(), CAMERA)     # noiseless: X, Y exact
    path = tmp_path / "he.json"
    write_json(str(path), he.to_dict())
    assert json.loads(path.read_text())["mount"] == "wrist"
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               FASTRTPS_DEFAULT_PROFILES_FILE=str(PROFILE), PYTHONUNBUFFERED="1")
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE))
    proc = subprocess.Popen([sys.executable, "-m", "vps_centroid.ros.verify_node", "--ros-args", "-p",
                             f"handeye_file:={path}", "-p", "diagnostics_period_s:=0.3"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = rclpy.create_node("verify_probe", context=ctx)
    qos = convert_qos()
    pub_robot = node.create_publisher(PoseStamped, "robot/tool_pose", qos)
    pub_cam = node.create_publisher(PoseStamped, "pose", qos)
    got = []
    measured = []
    node.create_subscription(PoseStamped, "tool_pose_deviation", got.append, 50)
    node.create_subscription(PoseStamped, "tool_pose_measured", measured.append, 50)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    sent_cam = {}
    import time
    try:
        k = 0
        end = time.monotonic() + 60.0
        while len(got) < 8 and time.monotonic() < end and proc.poll() is None:
            # robot at tick k, the image half-way between ticks k-1 and k (so it must be interpolated)
            pub_robot.publish(convert.pose_stamped_msg(reported(k), T0 + k * STEP_NS, "base"))
            if k >= 1:
                t_img = T0 + k * STEP_NS - STEP_NS // 2
                cam = inverse(X_TRUE).compose(inverse(actual(k - 0.5))).compose(Y_TRUE)
                sent_cam[t_img] = k - 0.5
                pub_cam.publish(convert.pose_stamped_msg(cam, t_img, "camera"))
            k += 1
            ex.spin_once(timeout_sec=0.05)
        assert proc.poll() is None, proc.communicate()[0][-2000:]
        assert len(got) >= 8, "no deviation came within 60 s"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            out = proc.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            out = proc.communicate()[0]
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    assert proc.returncode == 0, out[-2000:]
    for msg in got:
        t = convert.stamp_ns(msg)
        assert t in sent_cam                                             # stamped with the image
        d = pose_from_msg(msg)
        assert msg.header.frame_id == "base"
        assert np.allclose(d.translation_m, OFFSET_M, atol=1e-7), d.translation_m
        assert math.isclose(math.degrees(d.angle_to(Pose(np.eye(3), np.zeros(3)))), 0.02, abs_tol=1e-5)
    for msg in measured:
        k = sent_cam[convert.stamp_ns(msg)]
        dp, dr = pose_error(actual(k), pose_from_msg(msg))
        assert np.linalg.norm(dp) < 1e-7 and np.linalg.norm(dr) < 1e-7


def convert_qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE)


def test_bad_poses_are_refused_with_a_reason():
    from vps_centroid.errors import ParameterError
    msg = PoseStamped()
    msg.pose.orientation.w = 0.5                       # |q| = 0.5: not a rotation
    with pytest.raises(ParameterError, match="quaternion"):
        pose_from_msg(msg)
    msg.pose.orientation.w = 1.0
    msg.pose.position.x = float("nan")
    with pytest.raises(ParameterError, match="finite"):
        pose_from_msg(msg)


def test_live_verifier_waits_interpolates_and_counts_rejections():
    from vps_centroid.verify import LiveVerifier

    v = LiveVerifier(X_TRUE, Y_TRUE, max_gap_ns=3 * STEP_NS)
    cam = inverse(X_TRUE).compose(inverse(actual(0.5))).compose(Y_TRUE)
    assert v.add_camera(T0 + STEP_NS // 2, cam) == "no robot pose received yet"
    v.add_robot(T0, reported(0))
    assert v.add_camera(T0 + STEP_NS // 2, cam) is None              # waits for a robot pose after it
    (d,) = v.add_robot(T0 + STEP_NS, reported(1))                      # released, interpolated
    assert np.allclose(d.position_error_m, OFFSET_M, atol=1e-9) and d.stamp_ns == T0 + STEP_NS // 2
    assert isinstance(v.add_camera(T0 - STEP_NS, cam), str)            # before the first robot pose
    v.add_robot(T0 + 10 * STEP_NS, reported(10))
    assert "apart" in v.add_camera(T0 + 5 * STEP_NS, cam)              # robot poses too far apart
    assert v.rejected and sum(v.rejected.values()) == 3
