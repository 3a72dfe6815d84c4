"""Message builders and the centroid PointCloud2 layout (DESIGN.md, Interfaces)."""
import struct

import numpy as np
import pytest

from vps_analysis.bag.messages import (
    AVERAGED_FIELDS,
    CENTROID_FIELDS,
    DiagnosticStatusSpec,
    PointFieldSpec,
    camera_info_msg,
    diagnostic_array,
    image_msg,
    pack_centroids,
    pointcloud2,
    pose_stamped,
    pose_with_covariance,
    typestore,
    unpack_centroids,
)
from vps_centroid.camera import CameraModel
from vps_centroid.errors import RecordingError
from vps_centroid.geometry import Pose


def _roundtrip(msg, typename):
    ts = typestore()
    return ts.deserialize_cdr(ts.serialize_cdr(msg, typename), typename)


def test_centroid_layout_puts_each_field_at_its_documented_offset():
    data, fields, step = pack_centroids([7, 300], [[1.25, 2.5], [3.0, 4.0]], [10.0, 11.0], [[1.2, 2.4], [2.9, 3.9]])
    assert step == 48 and len(data) == 96
    assert [(f.name, f.offset, f.datatype) for f in fields] == [
        ("id", 0, 6), ("x", 8, 8), ("y", 16, 8), ("area", 24, 8), ("x_corrected", 32, 8), ("y_corrected", 40, 8)]
    second = data[48:]
    assert struct.unpack_from("<I", second, 0)[0] == 300
    assert struct.unpack_from("<5d", second, 8) == (3.0, 4.0, 11.0, 2.9, 3.9)


def test_averaged_layout_appends_n_and_stds_aligned_on_8_bytes():
    data, fields, step = pack_centroids([1], [[5.0, 6.0]], n=[25], std_xy=[[0.02, 0.01]])
    assert step == 72
    assert [(f.name, f.offset) for f in fields[6:]] == [("n", 48), ("std_x", 56), ("std_y", 64)]
    assert struct.unpack_from("<I", data, 48)[0] == 25
    assert struct.unpack_from("<2d", data, 56) == (0.02, 0.01)
    assert all(f.offset % 8 == 0 for f in AVERAGED_FIELDS if f.datatype == 8)


def test_unpack_returns_what_pack_put_in_including_nan_for_unknown_corrections():
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 640, (36, 2))
    data, fields, step = pack_centroids(np.arange(36), xy, np.full(36, 700.0), n=np.full(36, 25),
                                        std_xy=np.full((36, 2), 0.02))
    cloud = unpack_centroids(data, fields=fields, point_step=step, width=36, stamp_ns=5, frame_id="cam")
    np.testing.assert_array_equal(cloud.ids, np.arange(36))
    np.testing.assert_array_equal(cloud.xy, xy)
    assert np.isnan(cloud.xy_corrected).all() and (cloud.n == 25).all() and len(cloud) == 36
    assert cloud.stamp_ns == 5 and cloud.frame_id == "cam"


def test_unpack_reads_a_big_endian_cloud_from_another_writer_by_its_fields():
    fields = [PointFieldSpec("x", 0, 7), PointFieldSpec("y", 4, 7), PointFieldSpec("id", 8, 4)]
    data = struct.pack(">ffH2x", 1.5, -2.0, 9) + struct.pack(">ffH2x", 3.0, 4.0, 10)
    cloud = unpack_centroids(data, fields=fields, point_step=12, width=2, is_bigendian=True)
    np.testing.assert_array_equal(cloud.ids, [9, 10])
    np.testing.assert_array_equal(cloud.xy, [[1.5, -2.0], [3.0, 4.0]])
    assert np.isnan(cloud.area).all() and cloud.n is None


@pytest.mark.parametrize("kwargs, match", [
    ({"fields": [PointFieldSpec("x", 0, 8)], "point_step": 8, "width": 1}, "lacks centroid fields"),
    ({"fields": CENTROID_FIELDS, "point_step": 48, "width": 3}, "shorter than 3 points"),
    ({"fields": [PointFieldSpec("id", 0, 6), PointFieldSpec("x", 4, 9), PointFieldSpec("y", 8, 8)],
      "point_step": 16, "width": 1}, "unknown datatype 9"),
])
def test_unpack_refuses_clouds_it_cannot_read(kwargs, match):
    with pytest.raises(RecordingError, match=match):
        unpack_centroids(bytes(96), **kwargs)


def test_pointcloud2_message_survives_cdr_and_unpacks_to_the_input():
    msg = pointcloud2([0, 1, 2], [[1, 2], [3, 4], [5, 6]], [7, 8, 9], stamp_ns=1_500_000_000, frame_id="cam")
    back = _roundtrip(msg, "sensor_msgs/msg/PointCloud2")
    assert (back.width, back.height, back.point_step, back.row_step) == (3, 1, 48, 144)
    cloud = unpack_centroids(back.data, fields=back.fields, point_step=back.point_step, width=back.width)
    np.testing.assert_array_equal(cloud.xy, [[1, 2], [3, 4], [5, 6]])
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1, 500_000_000)


@pytest.mark.parametrize("dtype, encoding, step", [(np.uint8, "mono8", 5), (np.uint16, "mono16", 10)])
def test_image_msg_sets_encoding_step_and_little_endian_bytes(dtype, encoding, step):
    gray = np.arange(15, dtype=dtype).reshape(3, 5) * 3
    msg = _roundtrip(image_msg(gray, 42, "cam"), "sensor_msgs/msg/Image")
    assert (msg.encoding, msg.step, msg.height, msg.width, msg.is_bigendian) == (encoding, step, 3, 5, 0)
    np.testing.assert_array_equal(np.frombuffer(msg.data.tobytes(), dtype=np.dtype(dtype).newbyteorder("<"))
                                  .reshape(3, 5), gray)


def test_image_msg_refuses_colour_and_float():
    with pytest.raises(RecordingError, match="2-D uint8/uint16"):
        image_msg(np.zeros((2, 2, 3), np.uint8), 0)
    with pytest.raises(RecordingError, match="float64"):
        image_msg(np.zeros((2, 2)), 0)


def test_camera_info_msg_is_plumb_bob_with_identity_r_and_p_from_k():
    cam = CameraModel(640, 480, 800.0, 801.0, 319.5, 239.5, (0.1, -0.2, 0.001, 0.002, 0.03))
    msg = _roundtrip(camera_info_msg(cam, 0), "sensor_msgs/msg/CameraInfo")
    assert msg.distortion_model == "plumb_bob"
    np.testing.assert_array_equal(msg.k, [800, 0, 319.5, 0, 801, 239.5, 0, 0, 1])
    np.testing.assert_array_equal(msg.d, [0.1, -0.2, 0.001, 0.002, 0.03])
    np.testing.assert_array_equal(msg.r, np.eye(3).ravel())
    np.testing.assert_array_equal(msg.p, [800, 0, 319.5, 0, 0, 801, 239.5, 0, 0, 0, 1, 0])
    back = CameraModel.from_camera_info(width=msg.width, height=msg.height, k=msg.k, d=msg.d, p=msg.p)
    assert back == cam


def test_pose_messages_carry_translation_quaternion_and_covariance():
    pose = Pose.facing(0.5, tilt_deg=20.0)
    cov = np.diag([1e-8, 2e-8, 3e-8, 1e-6, 2e-6, 3e-6])
    ps = _roundtrip(pose_stamped(pose, 3, "cam"), "geometry_msgs/msg/PoseStamped")
    q = ps.pose.orientation
    # CDR keeps float64 bit for bit: only the quaternion's own rounding, a few eps of |q| <= 1
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], pose.quaternion, atol=1e-15)
    assert ps.pose.position.z == pytest.approx(pose.translation_m[2], abs=1e-15)
    pc = _roundtrip(pose_with_covariance(pose, cov, 3), "geometry_msgs/msg/PoseWithCovarianceStamped")
    np.testing.assert_array_equal(pc.pose.covariance.reshape(6, 6), cov)
    with pytest.raises(RecordingError, match=r"\(6, 6\)"):
        pose_with_covariance(pose, np.eye(3), 0)


def test_diagnostic_array_levels_are_bytes_and_values_strings():
    arr = diagnostic_array([DiagnosticStatusSpec("centroid_node: features", 1, "12 of 36 found",
                                                 values={"found": 12, "dropped": 0})], stamp_ns=7)
    ts = typestore()
    raw = ts.serialize_cdr(arr, "diagnostic_msgs/msg/DiagnosticArray")
    back = ts.deserialize_cdr(raw, "diagnostic_msgs/msg/DiagnosticArray")
    st = back.status[0]
    assert st.level == 1 and st.message == "12 of 36 found"
    assert [(kv.key, kv.value) for kv in st.values] == [("found", "12"), ("dropped", "0")]
    with pytest.raises(RecordingError, match="level must be 0..3"):
        DiagnosticStatusSpec("x", 4)
