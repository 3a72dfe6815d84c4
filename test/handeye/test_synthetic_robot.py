"""synthetic_camera with a robot program: the camera rides the simulated UR5, each image shows
the target from the true arm's pose, and robot/tool_pose carries the reported pose with the
image's stamp."""
import math
import random
import warnings

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", r"module 'sre_\w+' is deprecated", DeprecationWarning)
    import rosidl_generator_py  # noqa: F401

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from vps_centroid.extract import extract  # noqa: E402
from vps_centroid.handeye import pose_error  # noqa: E402
from vps_centroid.identify import identify  # noqa: E402
from vps_centroid.pose import estimate_pose  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.synthetic_camera import SyntheticCamera  # noqa: E402
from vps_centroid.sim.robot import program_motion  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_synthetic_camera_rides_the_robot_program():
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=random.SystemRandom().randint(60, 99))
    offs = [0.0, 0.0, 0.05, 0.0, 0.0, 0.0]
    cam = SyntheticCamera(context=ctx, parameter_overrides=[
        Parameter("robot_program", value="verification"), Parameter("robot_frames_per_station", value=2),
        Parameter("robot_joint_offset_deg", value=offs), Parameter("frames", value=6), Parameter("fps", value=50.0)])
    sink = rclpy.create_node("sink", context=ctx)
    images, robot = [], []
    sink.create_subscription(Image, "camera/image_raw", images.append, 50)
    sink.create_subscription(PoseStamped, "robot/tool_pose", robot.append, 50)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(cam)
    ex.add_node(sink)
    import time
    end = time.monotonic() + 120
    try:
        while (len(images) < 6 or len(robot) < 6) and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        model = cam.simulator.scene.camera
        target = cam.simulator.scene.target
    finally:
        ex.shutdown()
        cam.destroy_node()
        sink.destroy_node()
        ctx.try_shutdown()
    assert len(images) == 6 and len(robot) == 6
    motion = program_motion("verification", joint_offset_rad=[math.radians(v) for v in offs])
    by_stamp = {convert.stamp_ns(m): m for m in robot}
    for n, img in enumerate(images):
        k = n // 2
        rep = by_stamp[convert.stamp_ns(img)]                      # stamped with the image
        p = rep.pose.position
        assert np.allclose([p.x, p.y, p.z], motion.commanded[k].translation_m, atol=1e-12)
        gray = convert.gray_from_image_msg(img)
        est = estimate_pose(identify(extract(gray), target, image_size=(model.width, model.height)), target, model)
        dp, dr = pose_error(motion.camera_poses[k], est.pose)
        assert np.linalg.norm(dp) < 1e-3 and math.degrees(np.linalg.norm(dr)) < 0.1     # the true arm's view
    # station 0 and 1 differ: the camera moved with the robot
    assert np.linalg.norm(motion.camera_poses[0].translation_m - motion.camera_poses[1].translation_m) > 0.01
