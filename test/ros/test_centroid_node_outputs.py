"""centroid_node's outputs for people and TF, seen by an independent subscriber:
target_transform and markers with the image's stamp and the optical frame, ~/overlay
drawn only while someone subscribes and no faster than overlay_rate_hz."""
import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import PoseStamped, TransformStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.centroid_node import CentroidNode  # noqa: E402
from vps_centroid.ros.outputs import tf_broadcaster_class  # noqa: E402
from vps_centroid.ros.synthetic_camera import SyntheticCamera  # noqa: E402
from vps_centroid.target import load_target  # noqa: E402

pytestmark = pytest.mark.ros
OPTICAL = "wrist_camera_optical_frame"


def test_transform_markers_and_overlay_only_while_subscribed(mcontext):
    camera = SyntheticCamera(context=mcontext, parameter_overrides=[Parameter("frame_id", value=OPTICAL)])
    node = CentroidNode(context=mcontext, parameter_overrides=[Parameter("overlay_rate_hz", value=100.0),
                                                                Parameter("target_frame", value="plate")])
    probe = rclpy.create_node("independent_probe", context=mcontext)
    got = {"pose": [], "tf": [], "markers": [], "overlay": []}
    probe.create_subscription(PoseStamped, "pose", got["pose"].append, 100)
    probe.create_subscription(TransformStamped, "target_transform", got["tf"].append, 100)
    probe.create_subscription(MarkerArray, "markers", got["markers"].append, 100)
    ex = SingleThreadedExecutor(context=mcontext)
    for n in (camera, node, probe):
        ex.add_node(n)
    try:
        # nobody subscribes to ~/overlay: nothing is drawn
        assert spin_until(ex, lambda: len(got["tf"]) >= 8 and len(got["markers"]) >= 8, 60)
        assert node.outputs.overlays == 0 and node.outputs.overlay_s == 0.0
        assert node.outputs.pub_overlay.topic_name == "/centroid_node/overlay"
        sub = probe.create_subscription(Image, "/centroid_node/overlay", got["overlay"].append, 10)
        assert spin_until(ex, lambda: len(got["overlay"]) >= 3, 60)
        drawn = node.outputs.overlays
        probe.destroy_subscription(sub)
        assert spin_until(ex, lambda: node.outputs.pub_overlay.get_subscription_count() == 0, 20)
        after = node.outputs.overlays
        n_tf = len(got["tf"])
        assert spin_until(ex, lambda: len(got["tf"]) >= n_tf + 8, 60)
        stopped = node.outputs.overlays == after              # unsubscribed: drawing stops
    finally:
        ex.shutdown()
        for n in (camera, node, probe):
            n.destroy_node()
    assert drawn >= 3 and stopped
    pose_stamps = {convert.stamp_ns(m) for m in got["pose"]}
    for t in got["tf"]:
        assert t.header.frame_id == OPTICAL and t.child_frame_id == "plate"
        assert convert.stamp_ns(t) in pose_stamps
        tr = t.transform.translation
        assert abs(tr.x) < 1e-3 and abs(tr.y) < 1e-3 and abs(tr.z - 0.5) < 1e-3     # front-on at 0.5 m
    target = load_target(None)
    for ma in got["markers"]:
        plate, circles = ma.markers
        assert {m.header.frame_id for m in ma.markers} == {OPTICAL}
        assert convert.stamp_ns(plate) in pose_stamps and convert.stamp_ns(circles) == convert.stamp_ns(plate)
        assert (plate.type, circles.type) == (Marker.CUBE, Marker.SPHERE_LIST)
        pts = np.array([[p.x, p.y, p.z] for p in circles.points])
        np.testing.assert_allclose(pts, target.points(), atol=1e-12)
        assert abs(circles.pose.position.z - 0.5) < 1e-3
    img = got["overlay"][-1]
    assert (img.encoding, img.width, img.height, img.header.frame_id) == ("bgr8", 640, 480, OPTICAL)
    assert convert.stamp_ns(img) in {convert.stamp_ns(t) for t in got["tf"]} | pose_stamps
    bgr = np.frombuffer(bytes(img.data), np.uint8).reshape(480, 640, 3)
    assert (bgr[:, :, 1] > 200).sum() > 36 * 20          # 36 green circles drawn


def test_overlay_rate_is_limited_and_camera_frame_can_be_named(mcontext):
    camera = SyntheticCamera(context=mcontext, parameter_overrides=[Parameter("fps", value=30.0)])
    node = CentroidNode(context=mcontext, parameter_overrides=[Parameter("overlay_rate_hz", value=2.0),
                                                                Parameter("markers_rate_hz", value=2.0),
                                                                Parameter("camera_frame", value="cam_optical")])
    probe = rclpy.create_node("independent_probe", context=mcontext)
    overlays, tfs, markers = [], [], []
    probe.create_subscription(Image, "/centroid_node/overlay", overlays.append, 10)
    probe.create_subscription(TransformStamped, "target_transform", tfs.append, 100)
    probe.create_subscription(MarkerArray, "markers", markers.append, 100)
    ex = SingleThreadedExecutor(context=mcontext)
    for n in (camera, node, probe):
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: len(overlays) >= 1 and len(markers) >= 1, 60)
        n0, t0, m0 = node.stats.processed, node.outputs.overlays, len(markers)
        spin_until(ex, lambda: False, 3.0)
        frames, drawn, marked = node.stats.processed - n0, node.outputs.overlays - t0, len(markers) - m0
    finally:
        ex.shutdown()
        for n in (camera, node, probe):
            n.destroy_node()
    # 2 Hz over 3 s: at most 7 (one more at each end), however many frames came
    assert frames >= 8 and 1 <= drawn <= 7 and 1 <= marked <= 7, (frames, drawn, marked)
    assert tfs and {t.header.frame_id for t in tfs} == {"cam_optical"}


def test_tf_is_broadcast_only_where_tf2_ros_imports():
    try:
        import tf2_ros  # noqa: F401
    except ImportError:
        assert tf_broadcaster_class() is None
    else:
        assert tf_broadcaster_class().__name__ == "TransformBroadcaster"
