"""The executables of a colcon-style install (lib/vps_centroid/NAME, as ``ros2 run`` starts
them) as separate processes over DDS, LOCALHOST discovery, a domain id of their own:
synthetic_camera -> centroid_node -> recorder, checked by a subscriber in this process."""
import os
import random
import subprocess
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TransformStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from ros_helpers import install_env, spin_until, stop_in_order  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_centroid.geometry import Pose  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[2]


RECORDED = ("/camera/image_raw", "/camera/camera_info", "/centroids", "/pose", "/pose_averaged",
            "/centroids_averaged", "/diagnostics")


def recorder_subscribed(node, topics) -> bool:
    """The recorder process has subscribed to every topic (as the probe's graph shows it).
    DDS discovery between two processes can take one lease announcement (~3 s) when the
    first announcements cross before both participants listen: the test waits for it
    instead of assuming it."""
    return all(any(i.node_name == "recorder" for i in node.get_subscriptions_info_by_topic(t)) for t in topics)


def test_install_has_the_executables_where_ros2_run_looks(install_prefix):
    for name in ("centroid_node", "synthetic_camera", "recorder", "player", "vps_analysis"):
        exe = install_prefix / "lib" / "vps_centroid" / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    assert (install_prefix / "share" / "vps_centroid" / "config" / "centroid_node.yaml").is_file()
    assert (install_prefix / "share" / "vps_centroid" / "launch" / "vps.launch.py").is_file()
    assert (install_prefix / "share" / "ament_index" / "resource_index" / "packages" / "vps_centroid").is_file()


def test_camera_node_and_recorder_as_processes(install_prefix, tmp_path):
    domain_id = random.SystemRandom().randint(60, 99)
    env = install_env(install_prefix, domain_id)
    lib = install_prefix / "lib" / "vps_centroid"
    out = tmp_path / "run.mcap"
    share = install_prefix / "share" / "vps_centroid" / "config"
    procs = {
        "recorder": [str(lib / "recorder"), "--ros-args", "-p", f"output:={out}", "-p", "discovery_period_s:=0.2"],
        "centroid_node": [str(lib / "centroid_node"), "--ros-args", "--params-file", str(share / "centroid_node.yaml"),
                          "-p", "block_size:=5", "-p", "diagnostics_period_s:=0.3"],
        "synthetic_camera": [str(lib / "synthetic_camera")],
    }
    running = {k: subprocess.Popen(v, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
               for k, v in procs.items()}
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("test_probe", context=ctx)
    poses, averaged, diags = [], [], []
    node.create_subscription(PoseStamped, "pose", poses.append, 50)
    node.create_subscription(PoseWithCovarianceStamped, "pose_averaged", averaged.append, 50)
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
    # an independent subscriber in another process sees the outputs for people and TF (issue 15)
    transforms, markers, overlays = [], [], []
    node.create_subscription(TransformStamped, "target_transform", transforms.append, 50)
    node.create_subscription(MarkerArray, "markers", markers.append, 50)
    node.create_subscription(Image, "/centroid_node/overlay", overlays.append, 5)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    refused, kept = [], []
    try:
        ok = spin_until(ex, lambda: len(averaged) >= 2 and len(diags) >= 1 and diags[-1].status[0].level == b"\x00"
                        and recorder_subscribed(node, RECORDED) and len(overlays) >= 1 and len(markers) >= 1
                        or any(p.poll() is not None for p in running.values()), 60)
        assert ok and all(p.poll() is None for p in running.values()), "a process ended or nothing came"
        # what `ros2 param set /centroid_node estimator bogus` does: refused with a reason, old value kept
        client = AsyncParameterClient(node, "centroid_node")
        assert client.wait_for_services(timeout_sec=10.0)
        for param, value in (("estimator", "bogus"), ("block_size", 1), ("image_depth", 3)):
            fut = client.set_parameters([Parameter(param, value=value)])
            ex.spin_until_future_complete(fut, timeout_sec=10.0)
            (res,) = fut.result().results
            refused.append((param, res.successful, res.reason))
        fut = client.get_parameters(["estimator", "block_size", "image_depth"])
        ex.spin_until_future_complete(fut, timeout_sec=10.0)
        kept = [v.string_value or v.integer_value for v in fut.result().values]
        spin_until(ex, lambda: False, 1.5)           # > the recorder's flush interval
    finally:
        # producers first, the recorder last (after it has taken what is already in flight:
        # under load it may lag the probe by a few messages)
        outputs = stop_in_order(running)
        ex.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
    for k, p in running.items():
        assert p.returncode == 0, f"{k} exited {p.returncode}: {outputs[k][-1500:]}"
    assert [ok for _, ok, _ in refused] == [False, False, False] and all(r for _, _, r in refused), refused
    assert "estimator must be one of" in refused[0][2] and "read-only" in refused[2][2]
    assert kept == ["weighted", 5, 1]
    truth = Pose.facing(0.5)
    for msg in poses:
        t = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
        assert np.linalg.norm(t - truth.translation_m) < 1e-3
    pose_stamps = {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in poses}
    assert transforms and all(t.header.frame_id == "camera" and t.child_frame_id == "target" for t in transforms)
    assert {t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec for t in transforms} & pose_stamps
    assert all(m.header.frame_id == "camera" for ma in markers for m in ma.markers)
    assert overlays[-1].encoding == "bgr8" and overlays[-1].header.frame_id == "camera"
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert values["features_identified"] == "36" and int(values["poses"]) >= 10
    reader = open_bag(out)
    assert set(RECORDED) <= set(reader.topics), outputs["recorder"][-3000:]
    recorded = {}
    for rec in reader.messages(["/pose", "/pose_averaged"]):
        h = rec.msg.header.stamp
        recorded.setdefault(rec.topic, []).append(h.sec * 1_000_000_000 + h.nanosec)
    seen = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in poses]
    first = min(recorded["/pose"])
    # from its first pose on the recorder lost none of those the probe saw
    assert {t for t in seen if t >= first} <= set(recorded["/pose"]) and len(recorded["/pose"]) >= 10
    assert len(recorded["/pose_averaged"]) >= 1
    assert "wrote" in outputs["recorder"]


def test_live_demo_pipeline_records_and_summarises(tmp_path):
    from vps_analysis.live_demo import centroid_summary, run_pipeline

    res = run_pipeline(tmp_path, seconds=6.0, preset="camera_sync", block_size=10)
    assert res["failed"] == [], [p.read_text()[-800:] for p in res["logs"].values()]
    s = centroid_summary(res["recording"])
    assert s["features"] == 36 and s["frames"] >= 20
    # camera_sync, binary centroids (the demo default): about the paper's 0.019 px
    assert 0.002 < s["std_x_px"] < 0.03 and 0.002 < s["std_y_px"] < 0.03


def test_live_demo_exits_non_zero_when_a_stage_fails(tmp_path, capsys):
    from vps_analysis import live_demo

    # block_size 1 is outside centroid_node's declared range: the node refuses to start
    assert live_demo.main(["--out", str(tmp_path), "--seconds", "4", "--block-size", "1"]) == 1
    err = capsys.readouterr().err
    assert "centroid_node ended early (exit 2)" in err
    assert "block_size" in (tmp_path / "centroid_node.log").read_text()
