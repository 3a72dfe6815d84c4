"""Pure message <-> array conversions (rclpy message classes, no spinning)."""
import numpy as np
import pytest

pytest.importorskip("rclpy")

from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from vps_centroid.camera import CameraModel  # noqa: E402
from vps_centroid.errors import InvalidImageError, ParameterError  # noqa: E402
from vps_centroid.geometry import Pose  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402

pytestmark = pytest.mark.ros


def _image(data, width=4, height=3, encoding="mono8", step=4, bigendian=0):
    msg = Image(width=width, height=height, encoding=encoding, step=step, is_bigendian=bigendian)
    msg.data = bytes(data)
    return msg


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_gray_round_trips_through_an_image_message(dtype):
    gray = (np.arange(12).reshape(3, 4) * 1000 % 256 if dtype == np.uint8
            else np.arange(12).reshape(3, 4) * 5000).astype(dtype)
    msg = convert.image_msg_from_gray(gray, 1_234_567_890_123, "cam")
    assert convert.stamp_ns(msg) == 1_234_567_890_123 and msg.header.frame_id == "cam"
    assert msg.encoding == ("mono8" if dtype == np.uint8 else "mono16") and msg.step == 4 * gray.itemsize
    np.testing.assert_array_equal(convert.gray_from_image_msg(msg), gray)


def test_padded_rows_big_endian_and_colour_images_are_read():
    padded = _image(bytes([1, 2, 3, 4, 99, 99]) * 3, step=6)
    np.testing.assert_array_equal(convert.gray_from_image_msg(padded), [[1, 2, 3, 4]] * 3)
    be = _image(np.array([[256, 513]], ">u2").tobytes(), width=2, height=1, encoding="mono16", step=4, bigendian=1)
    np.testing.assert_array_equal(convert.gray_from_image_msg(be), [[256, 513]])
    rgb = _image(bytes([255, 0, 0] * 2), width=2, height=1, encoding="rgb8", step=6)
    np.testing.assert_array_equal(convert.gray_from_image_msg(rgb), [[76, 76]])  # 0.299 * 255


@pytest.mark.parametrize("msg, match", [
    (_image(bytes(12), encoding="yuv422"), "unknown encoding 'yuv422'"),
    (_image(bytes(12), step=3), "step 3 shorter than a row"),
    (_image(bytes(11)), "buffer of 11 bytes too short"),
    (_image(b"", width=0, height=0, step=0), "empty image"),
    (_image(bytes(12), width=0, step=0), "empty"),
])
def test_bad_images_are_refused_with_the_reason(msg, match):
    with pytest.raises(InvalidImageError, match=match):
        convert.gray_from_image_msg(msg)


def test_image_data_is_assigned_from_bytes():
    msg = convert.image_msg_from_gray(np.zeros((1080, 1920), np.uint8), 0)
    assert len(msg.data) == 1920 * 1080 and msg.data.typecode == "B"


def test_camera_info_round_trips_to_the_camera_model():
    cam = CameraModel(640, 480, 800.0, 802.0, 320.5, 240.5, (-0.1, 0.01, 0.001, -0.002, 0.0))
    msg = convert.camera_info_msg(cam, 5)
    assert list(msg.p) == [800.0, 0.0, 320.5, 0.0, 0.0, 802.0, 240.5, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert convert.camera_model_from_info(msg) == cam


@pytest.mark.parametrize("k, width, match", [
    ([0.0] * 9, 640, "degenerate CameraInfo: K"),
    ([float("nan")] * 9, 640, "degenerate CameraInfo: K"),
    ([800.0, 0, 320, 0, 800, 240, 0, 0, 1], 0, "image size 0x480"),
])
def test_degenerate_camera_info_is_refused_with_the_reason(k, width, match):
    msg = CameraInfo(width=width, height=480, distortion_model="plumb_bob")
    msg.k = k
    with pytest.raises(ParameterError, match=match):
        convert.camera_model_from_info(msg)


def test_pointcloud2_uses_the_one_shared_layout_and_round_trips():
    from vps_analysis.bag.messages import pack_centroids

    xy = np.array([[10.25, 20.5], [30.0, 40.0]])
    msg = convert.pointcloud2_msg([3, 4], xy, [100.0, 101.0], xy + 0.1, stamp_ns_=99, n=[25, 24],
                                  std_xy=[[0.02, 0.01], [0.03, 0.02]])
    data, fields, step = pack_centroids([3, 4], xy, [100.0, 101.0], xy + 0.1, n=[25, 24],
                                        std_xy=[[0.02, 0.01], [0.03, 0.02]])
    assert bytes(msg.data) == data and msg.point_step == step == 72 and msg.row_step == 144
    assert [(f.name, f.offset, f.datatype) for f in msg.fields] == [(f.name, f.offset, f.datatype) for f in fields]
    cloud = convert.centroids_from_pointcloud2(msg)
    np.testing.assert_array_equal(cloud.xy, xy)
    np.testing.assert_array_equal(cloud.n, [25, 24])
    assert cloud.stamp_ns == 99


def test_pose_messages_and_covariance():
    pose = Pose.facing(0.4, tilt_deg=10.0)
    ps = convert.pose_stamped_msg(pose, 7)
    o = ps.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], pose.quaternion, atol=1e-15)   # a few eps of |q| <= 1
    cov = np.diag(np.arange(1.0, 7.0)) * 1e-8
    pc = convert.pose_with_covariance_msg(pose, cov, 7)
    np.testing.assert_array_equal(np.reshape(pc.pose.covariance, (6, 6)), cov)
    with pytest.raises(ParameterError, match="finite"):
        convert.pose_with_covariance_msg(pose, np.full((6, 6), np.nan), 7)


def test_diagnostic_levels_are_bytes():
    from diagnostic_msgs.msg import DiagnosticStatus

    from vps_analysis.bag.messages import DiagnosticStatusSpec

    arr = convert.diagnostic_array_msg([DiagnosticStatusSpec("a", 2, "no pose: 3 features", values={"found": 3})], 1)
    assert arr.status[0].level == DiagnosticStatus.ERROR == b"\x02"
    assert arr.status[0].values[0].key == "found" and arr.status[0].values[0].value == "3"


def test_qos_yaml_and_type_hash_from_graph_info():
    import yaml
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.type_hash import TypeHash

    prof = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    got = yaml.safe_load(convert.qos_profile_yaml_of([prof]))
    assert got[0]["reliability"] == "best_effort" and got[0]["depth"] == 5
    assert got[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    th = TypeHash(version=1, value=bytes(range(32)))
    assert convert.type_hash_text(th) == "RIHS01_" + bytes(range(32)).hex()
    assert convert.type_hash_text(None) == ""


def test_transform_stamped_is_the_target_in_the_optical_frame():
    from vps_centroid.geometry import Pose

    pose = Pose.facing(0.5, tilt_deg=20.0, offset_m=(0.01, -0.02))
    t = convert.transform_stamped_msg(pose, 1_500_000_001, "cam_optical_frame", "target")
    assert (t.header.frame_id, t.child_frame_id, convert.stamp_ns(t)) == ("cam_optical_frame", "target",
                                                                          1_500_000_001)
    q = t.transform.rotation
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], pose.quaternion, atol=1e-15)
    tr = t.transform.translation
    np.testing.assert_allclose([tr.x, tr.y, tr.z], [0.01, -0.02, 0.5], atol=1e-15)


def test_marker_array_places_the_circles_and_the_plate_behind_them():
    from vps_centroid.geometry import Pose
    from vps_centroid.target import load_target

    target = load_target(None)
    pose = Pose.facing(0.5)
    ma = convert.marker_array_msg(target, pose, 42, "cam", plate_thickness_m=0.002)
    plate, circles = ma.markers
    assert [m.id for m in ma.markers] == [0, 1] and {m.ns for m in ma.markers} == {convert.MARKER_NS}
    assert {m.header.frame_id for m in ma.markers} == {"cam"} and convert.stamp_ns(plate) == 42
    # the plate's front face is the target plane z = 0.5 m: its centre 1 mm further away
    assert abs(plate.pose.position.z - 0.501) < 1e-12 and abs(plate.scale.z - 0.002) < 1e-15
    span = (target.cols - 1 + 2) * target.pitch_m
    assert abs(plate.scale.x - span) < 1e-12
    assert abs(circles.scale.x - 2 * target.radius_m) < 1e-15
    assert len(circles.points) == target.count and abs(circles.pose.position.z - 0.5) < 1e-15


def test_overlay_image_message_is_bgr8():
    bgr = np.zeros((3, 4, 3), np.uint8)
    bgr[1, 2] = (1, 2, 3)
    msg = convert.image_msg_from_bgr(bgr, 7, "f")
    assert (msg.encoding, msg.width, msg.height, msg.step) == ("bgr8", 4, 3, 12)
    assert bytes(msg.data)[(1 * 4 + 2) * 3:(1 * 4 + 2) * 3 + 3] == b"\x01\x02\x03"


def test_read_centroids_on_the_rclpy_message():
    from vps_centroid.interfaces import read_centroids

    msg = convert.pointcloud2_msg([2, 5], [[1.25, 2.5], [3.0, 4.0]], [10.0, 11.0], stamp_ns_=1_000_000_007,
                                  frame_id="cam", n=[3, 4], std_xy=[[0.1, 0.2], [0.3, 0.4]])
    c = read_centroids(msg)
    assert c.ids.tolist() == [2, 5] and c.stamp_ns == 1_000_000_007 and c.frame_id == "cam"
    np.testing.assert_array_equal(c.xy, [[1.25, 2.5], [3.0, 4.0]])
    assert c.n.tolist() == [3, 4] and c.std_xy[1, 1] == 0.4


def test_reused_frame_messages_equal_the_built_ones():
    """FrameMessages (the node's per-frame messages, refilled) give the messages the functions
    build, field by field and byte by byte, also after a frame with more points and one with none."""
    rng = np.random.default_rng(3)
    msgs = convert.FrameMessages()
    for count, stamp in ((3, 1_000_000_007), (150, 2_999_999_999), (0, 5), (36, 7_123_456_789)):
        ids = np.sort(rng.choice(1000, count, replace=False))
        xy, area, xyc = rng.random((count, 2)) * 600, rng.random(count) * 300, rng.random((count, 2)) * 600
        xyc[::3] = np.nan
        built = convert.pointcloud2_msg(ids, xy, area, xyc, stamp_ns_=stamp, frame_id=f"cam{count}")
        assert msgs.centroids(ids, xy, area, xyc, stamp, f"cam{count}") == built
        assert bytes(msgs.centroids(ids, xy, area, xyc, stamp, f"cam{count}").data) == bytes(built.data)
        pose = Pose.from_rvec_tvec(rng.normal(size=3), rng.normal(size=3))
        assert msgs.pose_stamped(pose, stamp, "cam") == convert.pose_stamped_msg(pose, stamp, "cam")
        assert (msgs.transform_stamped(pose, stamp, "cam", "target")
                == convert.transform_stamped_msg(pose, stamp, "cam", "target"))


def test_reused_markers_equal_the_built_ones_also_after_the_target_changes():
    from pathlib import Path

    from vps_centroid.target import load_target

    config = Path(__file__).resolve().parents[2] / "config"
    small, large = load_target(None), load_target(str(config / "target_robot_cal_tools_10x10.yaml"))
    rng = np.random.default_rng(4)
    msgs = convert.FrameMessages()
    for target, stamp in ((small, 3), (small, 1_000_000_007), (large, 9_999_999_999), (small, 11)):
        pose = Pose.from_rvec_tvec(rng.normal(size=3) * 0.3, rng.normal(size=3) + [0, 0, 2])
        reused = msgs.markers(target, pose, stamp, f"cam{stamp}")
        assert reused == convert.marker_array_msg(target, pose, stamp, f"cam{stamp}")
        assert len(reused.markers[1].points) == target.count
