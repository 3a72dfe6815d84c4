"""centroid_node on bad input, bad parameters and overload: it keeps running, publishes what
it honestly can and says why in /diagnostics."""
import random

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import spin_until, use_package_profile  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image, PointCloud2  # noqa: E402

from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.centroid_node import CentroidNode  # noqa: E402
from vps_centroid.sim import Scene, Simulator  # noqa: E402

pytestmark = pytest.mark.ros


PERIOD_NS = 66_666_667


class Rig:
    def __init__(self, context):
        self.node = CentroidNode(context=context, parameter_overrides=[
            Parameter("diagnostics_period_s", value=0.05), Parameter("image_reliability", value="reliable"),
            Parameter("image_depth", value=1)])
        self.io = rclpy.create_node("test_io", context=context)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_image = self.io.create_publisher(Image, "camera/image_raw", qos)
        self.pub_info = self.io.create_publisher(CameraInfo, "camera/camera_info", qos)
        self.diag, self.clouds, self.poses = [], [], []
        self.io.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 100)
        self.io.create_subscription(PointCloud2, "centroids", self.clouds.append, 100)
        self.io.create_subscription(PoseStamped, "pose", self.poses.append, 100)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.node)
        self.ex.add_node(self.io)
        self.scene = Scene.stationary(radius_px=15.0)
        self.frame = next(Simulator(self.scene, seed=0).run(1))
        self.stamp = 10_000_000_000
        assert spin_until(self.ex, lambda: self.pub_image.get_subscription_count() == 1
                          and self.pub_info.get_subscription_count() == 1 and len(self.diag) > 0, 20)

    def good_image(self, image=None):
        return convert.image_msg_from_gray(self.frame.image if image is None else image, self.stamp, "camera")

    def good_info(self):
        return convert.camera_info_msg(self.scene.camera, self.stamp, "camera")

    def send(self, image, info=None):
        """Publish (info, then image); wait until the node has dealt with the image and a
        /diagnostics message from after that has arrived; return its values."""
        self.stamp += PERIOD_NS
        image.header.stamp = convert.time_msg(self.stamp)
        s = self.node.stats
        before = s.processed + s.rejected_images
        if info is not None:
            self.pub_info.publish(info)
            spin_until(self.ex, lambda: False, 0.05)
        self.pub_image.publish(image)
        assert spin_until(self.ex, lambda: s.processed + s.rejected_images > before, 20), "frame never handled"
        n = len(self.diag)
        assert spin_until(self.ex, lambda: len(self.diag) > n + 1, 10)
        status = self.diag[-1].status[0]
        return {kv.key: kv.value for kv in status.values} | {"_level": status.level[0], "_message": status.message}

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.io.destroy_node()


@pytest.fixture(scope="module")
def rig():
    use_package_profile()
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=random.SystemRandom().randint(60, 99))
    r = Rig(ctx)
    first = r.send(r.good_image(), r.good_info())
    assert first["_level"] == 0 and first["poses"] == "1", first
    yield r
    r.close()
    ctx.try_shutdown()


def _still_works(rig):
    poses = int(rig.node.stats.poses)
    d = rig.send(rig.good_image(), rig.good_info())
    assert d["_level"] == 0 and int(d["poses"]) == poses + 1 and d["image_error"] == ""
    return d


def _raw_image(width, height, encoding, step, data):
    msg = Image(width=width, height=height, encoding=encoding, step=step)
    msg.data = bytes(data)
    return msg


@pytest.mark.parametrize("make, expect", [
    (lambda: _raw_image(64, 48, "yuv422", 128, bytes(128 * 48)), "unknown encoding 'yuv422'"),
    (lambda: _raw_image(64, 48, "bogus", 64, bytes(64 * 48)), "unknown encoding 'bogus'"),
    # wrong encoding: a mono8 buffer declared rgb8 / mono16
    (lambda: _raw_image(64, 48, "rgb8", 64, bytes(64 * 48)), "step 64 shorter than a row"),
    (lambda: _raw_image(64, 48, "mono16", 64, bytes(64 * 48)), "step 64 shorter than a row"),
    # step/size mismatch: data for half the rows
    (lambda: _raw_image(64, 48, "mono8", 64, bytes(64 * 24)), "too short"),
    (lambda: _raw_image(0, 0, "mono8", 0, b""), "empty image"),
], ids=["unknown-yuv422", "unknown-bogus", "rgb8-of-mono8", "mono16-of-mono8", "short-data", "empty"])
def test_an_unreadable_image_is_rejected_with_its_reason(rig, make, expect):
    rejected = rig.node.stats.rejected_images
    clouds = len(rig.clouds)
    d = rig.send(make())
    assert d["_level"] == 2 and expect in d["image_error"] and expect in d["_message"]
    assert int(d["images_rejected"]) == rejected + 1
    assert len(rig.clouds) == clouds          # nothing published for an image it cannot read
    _still_works(rig)


@pytest.mark.parametrize("k", [np.zeros(9), np.full(9, np.nan)], ids=["zeros", "nan"])
def test_a_degenerate_camera_info_gives_centroids_but_no_pose_and_says_why(rig, k):
    info = rig.good_info()
    info.k = [float(v) for v in k]
    if np.isnan(k).all():
        info.d = [float("nan")] * 5
    rejected = rig.node.stats.rejected_info
    poses = len(rig.poses)
    d = rig.send(rig.good_image(), info)
    assert int(d["camera_info_rejected"]) == rejected + 1 and "degenerate CameraInfo" in d["camera_info_error"]
    assert d["_level"] == 1 and "CameraInfo rejected" in d["no_pose_reason"]
    spin_until(rig.ex, lambda: False, 0.1)
    assert len(rig.poses) == poses
    cloud = convert.centroids_from_pointcloud2(rig.clouds[-1])
    np.testing.assert_array_equal(cloud.ids, np.arange(36))        # identified without a camera
    assert np.max(np.abs(cloud.xy - rig.frame.centres_px)) <= 0.02
    assert np.all(np.isnan(cloud.xy_corrected))                     # unknown without a camera
    _still_works(rig)


@pytest.mark.parametrize("level", [30, 255], ids=["no-circles", "saturated"])
def test_an_image_without_circles_gives_an_empty_cloud_and_the_reason(rig, level):
    d = rig.send(rig.good_image(np.full((480, 640), level, np.uint8)))
    assert d["_level"] == 1 and d["features_found"] == "0" and d["no_pose_reason"]
    assert "no identification" in d["no_pose_reason"]
    assert rig.clouds[-1].width == 0 and convert.stamp_ns(rig.clouds[-1]) == rig.stamp
    _still_works(rig)


def test_an_over_exposed_target_still_gives_its_pose(rig):
    img = np.clip(rig.frame.image.astype(np.int32) * 3, 0, 255).astype(np.uint8)   # circles clipped at 255
    assert (img == 255).sum() > 36 * 500
    d = rig.send(rig.good_image(img))
    assert d["_level"] == 0 and d["features_identified"] == "36"
    cloud = convert.centroids_from_pointcloud2(rig.clouds[-1])
    assert np.max(np.abs(cloud.xy - rig.frame.centres_px)) <= 0.05
    _still_works(rig)


def test_half_the_target_out_of_view_gives_the_visible_half_with_the_right_ids(rig):
    scene = Scene.stationary(radius_px=15.0, offset_px=(300.0, 0.0))
    frame = next(Simulator(scene, seed=0).run(1))
    visible = np.flatnonzero(frame.visible)
    assert 0 < len(visible) <= 18
    d = rig.send(rig.good_image(frame.image))
    assert d["images_rejected"] == str(rig.node.stats.rejected_images)
    cloud = convert.centroids_from_pointcloud2(rig.clouds[-1])
    assert set(cloud.ids) <= set(visible) and len(cloud.ids) >= len(visible) - 2
    assert np.max(np.abs(cloud.xy - frame.centres_px[cloud.ids])) <= 0.02
    if d["_level"] == 0:                        # a pose from the visible half: it must be right
        p = rig.poses[-1].pose.position
        assert np.linalg.norm(np.array([p.x, p.y, p.z]) - frame.pose.translation_m) < 1e-3
    else:
        assert d["no_pose_reason"]
    _still_works(rig)


def test_an_image_of_another_size_than_the_camera_info_gives_no_pose(rig):
    d = rig.send(rig.good_image(np.ascontiguousarray(rig.frame.image[:400])))
    assert d["_level"] == 1 and "does not match CameraInfo 640x480" in d["no_pose_reason"]
    _still_works(rig)


@pytest.mark.parametrize("param, value, expect", [
    ("estimator", "bogus", "estimator must be one of"),
    ("polarity", "sideways", "polarity must be one of"),
    ("block_size", 1, "block_size"),
    ("min_area_px", 2.0e6, "must be smaller than max_area_px"),
    ("target_file", "/nonexistent/target.yaml", "cannot read target file"),
    ("threshold", float("nan"), "threshold"),
    ("image_depth", 5, "read-only"),
], ids=["estimator", "polarity", "block-size-range", "area-order", "target-file", "threshold-nan", "read-only"])
def test_a_bad_parameter_at_run_time_is_refused_with_a_reason_and_the_old_value_kept(rig, param, value, expect):
    old = rig.node.get_parameter(param).value
    config = rig.node.config
    (result,) = rig.node.set_parameters([Parameter(param, value=value)])
    assert not result.successful and expect in result.reason, result.reason
    assert rig.node.get_parameter(param).value == old and rig.node.config is config
    _still_works(rig)


def test_a_good_parameter_at_run_time_takes_effect(rig):
    results = rig.node.set_parameters([Parameter("block_size", value=7), Parameter("estimator", value="binary")])
    assert all(r.successful for r in results)
    try:
        d = _still_works(rig)
        assert d["block_size"] == "7" and d["estimator"] == "binary"
    finally:
        rig.node.set_parameters([Parameter("block_size", value=25), Parameter("estimator", value="weighted")])


def test_frames_faster_than_the_node_are_dropped_and_every_one_counted(rig):
    s = rig.node.stats
    base = (s.received, s.processed, s.superseded, s.gaps.missing)
    rejected = s.rejected_images
    big = Scene.stationary(radius_px=30.0, width=1920, height=1080)
    img = next(Simulator(big, seed=0).run(1)).image
    info = convert.camera_info_msg(big.camera, rig.stamp, "camera")
    rig.pub_info.publish(info)
    sent = 40
    for _ in range(sent):                  # back to back, far faster than 1080p can be processed
        rig.stamp += PERIOD_NS
        rig.pub_image.publish(convert.image_msg_from_gray(img, rig.stamp, "camera"))
        rig.ex.spin_once(timeout_sec=0.0)
    done = lambda: s.processed + s.superseded + s.gaps.missing - (base[1] + base[2] + base[3]) >= sent  # noqa: E731
    # frames lost in DDS are counted from the gap in the stamps, which only a later frame shows:
    # so after the burst, one frame at a time until one gets through (under load the burst's
    # last frames may be lost)
    for _ in range(10):
        if spin_until(rig.ex, lambda: done() and not rig.node._pending, 6):
            break
        rig.stamp += PERIOD_NS
        rig.pub_image.publish(convert.image_msg_from_gray(img, rig.stamp, "camera"))
        sent += 1
    assert spin_until(rig.ex, lambda: done() and not rig.node._pending, 60), (
        sent, s.received - base[0], s.processed - base[1], s.superseded - base[2], s.gaps.missing - base[3])
    processed, superseded, missing = s.processed - base[1], s.superseded - base[2], s.gaps.missing - base[3]
    assert s.rejected_images == rejected
    assert processed + superseded + missing == sent       # every frame processed or counted as dropped
    assert superseded + missing > 0 and processed >= 1
    n = len(rig.diag)
    assert spin_until(rig.ex, lambda: len(rig.diag) > n + 1, 10)
    vals = {kv.key: kv.value for kv in rig.diag[-1].status[0].values}
    assert int(vals["frames_dropped"]) >= superseded + missing
    _still_works(rig)
