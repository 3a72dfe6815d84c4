"""launch/vps.launch.py, as installed, executed and its processes run: what ``ros2 launch
vps_centroid vps.launch.py`` does, through test/ros/launch_shim.py where the ``launch`` wheels
are missing (test/ros/test_launch.py runs the real ``launch`` where it is installed)."""
import random
import subprocess

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped  # noqa: E402
from launch_shim import plan_with_shim  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from ros_helpers import install_env, spin_until, stop_in_order  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_centroid.geometry import Pose  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _launch_file(prefix):
    return prefix / "share" / "vps_centroid" / "launch" / "vps.launch.py"


def _plan(prefix, tmp_path, monkeypatch, **args):
    monkeypatch.setenv("AMENT_PREFIX_PATH", install_env(prefix, 0)["AMENT_PREFIX_PATH"])
    return plan_with_shim(_launch_file(prefix), args, tmp_path)


def test_the_launch_file_resolves_to_the_commands_ros2_launch_runs(install_prefix, tmp_path, monkeypatch):
    procs = dict(_plan(install_prefix, tmp_path, monkeypatch, output="run.mcap", estimator="binary"))
    assert list(procs) == ["synthetic_camera", "centroid_node", "recorder"]
    lib = install_prefix / "lib" / "vps_centroid"
    for name, cmd in procs.items():
        assert cmd[:4] == [str(lib / name), "--ros-args", "-r", f"__node:={name}"]
        assert "camera/image_raw:=/camera/image_raw" in cmd and "camera/camera_info:=/camera/camera_info" in cmd
    node = procs["centroid_node"]
    files = [node[i + 1] for i, a in enumerate(node) if a == "--params-file"]
    # the shipped parameters file from the install's share/, then the launch arguments over it
    assert files[0] == str(install_prefix / "share" / "vps_centroid" / "config" / "centroid_node.yaml")
    assert "estimator: binary" in (tmp_path / "centroid_node_1.yaml").read_text()
    assert "camera_frame: ''" in (tmp_path / "centroid_node_1.yaml").read_text()
    # a driver's topics instead of the synthetic camera, no recorder
    procs = dict(_plan(install_prefix, tmp_path, monkeypatch, camera="false", record="0",
                       image_topic="/my_cam/image_raw", camera_info_topic="/my_cam/camera_info"))
    assert list(procs) == ["centroid_node"]
    assert "camera/image_raw:=/my_cam/image_raw" in procs["centroid_node"]
    with pytest.raises(ValueError, match="not a valid boolean"):
        _plan(install_prefix, tmp_path, monkeypatch, camera="yes please")
    with pytest.raises(KeyError, match="not declared"):
        _plan(install_prefix, tmp_path, monkeypatch, outptu="x.mcap")


def test_launched_camera_node_and_recorder_record_poses(install_prefix, tmp_path, monkeypatch):
    out = tmp_path / "launched.mcap"
    procs = _plan(install_prefix, tmp_path, monkeypatch, output=str(out), preset="ideal", estimator="weighted")
    domain_id = random.SystemRandom().randint(60, 99)
    env = install_env(install_prefix, domain_id)
    running = {name: subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
               for name, cmd in procs}
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("launch_probe", context=ctx)
    poses = []
    node.create_subscription(PoseStamped, "pose", poses.append, 50)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    estimator = None
    try:
        recording = lambda: all(any(i.node_name == "recorder" for i in node.get_subscriptions_info_by_topic(t))  # noqa: E731
                                for t in ("/camera/image_raw", "/centroids", "/pose"))
        ok = spin_until(ex, lambda: len(poses) >= 10 and recording()
                        or any(p.poll() is not None for p in running.values()), 60)
        assert ok and all(p.poll() is None for p in running.values()), "a launched process ended or nothing came"
        client = AsyncParameterClient(node, "centroid_node")
        assert client.wait_for_services(timeout_sec=10.0)
        fut = client.get_parameters(["estimator"])
        ex.spin_until_future_complete(fut, timeout_sec=10.0)
        estimator = fut.result().values[0].string_value
        spin_until(ex, lambda: False, 1.5)           # > the recorder's flush interval
    finally:
        outputs = stop_in_order(running)
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    for k, p in running.items():
        assert p.returncode == 0, f"{k} exited {p.returncode}: {outputs[k][-1500:]}"
    assert estimator == "weighted"
    reader = open_bag(out)
    assert {"/camera/image_raw", "/camera/camera_info", "/centroids", "/pose"} <= set(reader.topics)
    recorded = [rec.msg for rec in reader.messages(["/pose"])]
    assert len(recorded) >= 10
    # the ideal preset at 0.5 m facing the camera: weighted centroids on noise-free frames put the
    # pose within 0.1 mm (the node's own test holds 1 mm on camera_sync)
    truth = Pose.facing(0.5)
    for msg in recorded:
        t = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
        assert np.linalg.norm(t - truth.translation_m) < 1e-4
