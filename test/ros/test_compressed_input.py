"""centroid_node with image_transport:=compressed: sensor_msgs/CompressedImage (png, jpeg) in,
the same centroids as the same pixels sent raw; and the offline reader reads such recordings."""
import cv2
import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2  # noqa: E402

from vps_centroid.image import image_from_compressed  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.centroid_node import CentroidNode  # noqa: E402
from vps_centroid.sim import Scene, Simulator  # noqa: E402
from vps_centroid.sim.presets import preset_effects  # noqa: E402

pytestmark = pytest.mark.ros
PERIOD_NS = 66_666_667


class TwoNodes:
    """A raw node (namespace r) and a compressed one (namespace c), fed frame by frame."""

    def __init__(self, context):
        common = [Parameter("image_reliability", value="reliable"), Parameter("diagnostics_period_s", value=0.5)]
        self.raw = CentroidNode(context=context, namespace="r", parameter_overrides=common)
        self.comp = CentroidNode(context=context, namespace="c", parameter_overrides=common + [
            Parameter("image_transport", value="compressed")])
        self.io = rclpy.create_node("test_io", context=context)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_raw = self.io.create_publisher(Image, "/r/camera/image_raw", qos)
        self.pub_comp = self.io.create_publisher(CompressedImage, "/c/camera/image_raw/compressed", qos)
        self.pub_info = [self.io.create_publisher(CameraInfo, f"/{ns}/camera/camera_info", qos) for ns in "rc"]
        self.out = {"r": [], "c": []}
        for ns in "rc":
            self.io.create_subscription(PointCloud2, f"/{ns}/centroids", self.out[ns].append, 100)
        self.ex = SingleThreadedExecutor(context=context)
        for n in (self.raw, self.comp, self.io):
            self.ex.add_node(n)
        self.scene = Scene.stationary(radius_px=15.0)
        self.stamp = 10_000_000_000
        assert spin_until(self.ex, lambda: self.pub_raw.get_subscription_count() == 1
                          and self.pub_comp.get_subscription_count() == 1
                          and all(p.get_subscription_count() == 1 for p in self.pub_info), 20)

    def send(self, raw_image, comp_msg):
        """Publish one frame to each node; return the two centroid sets (ids, xy)."""
        self.stamp += PERIOD_NS
        info = convert.camera_info_msg(self.scene.camera, self.stamp, "camera")
        for p in self.pub_info:
            p.publish(info)
        spin_until(self.ex, lambda: False, 0.05)
        n = (len(self.out["r"]), len(self.out["c"]))
        self.pub_raw.publish(convert.image_msg_from_gray(raw_image, self.stamp, "camera"))
        comp_msg.header = convert.header_msg(self.stamp, "camera")
        self.pub_comp.publish(comp_msg)
        assert spin_until(self.ex, lambda: len(self.out["r"]) > n[0] and len(self.out["c"]) > n[1], 20)
        return [convert.centroids_from_pointcloud2(self.out[ns][-1]) for ns in "rc"]

    def close(self):
        self.raw.destroy_node()
        self.comp.destroy_node()
        self.io.destroy_node()


def _xy(cloud):
    return np.asarray(cloud.ids), np.asarray(cloud.xy)


@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_compressed_stream_gives_the_raw_streams_centroids(context, fmt):
    rig = TwoNodes(context)
    try:
        frames = [f.image for f in Simulator(rig.scene, preset_effects("camera_sync"), seed=1).run(6)]
        worst = 0.0
        for img in frames:
            msg = convert.compressed_msg_from_gray(img, 0, "camera", fmt=fmt, jpeg_quality=95)
            decoded = image_from_compressed(bytes(msg.data), fmt)
            if fmt == "png":
                assert np.array_equal(decoded, img)
            # the decoded pixels sent raw: the node must give the very same centroids
            r, c = rig.send(decoded, msg)
            (ir, xr), (ic, xc) = _xy(r), _xy(c)
            assert len(ir) == 36 and np.array_equal(ir, ic)
            assert np.array_equal(xr, xc)
            worst = max(worst, float(np.abs(xr - xc).max()))
        assert worst == 0.0
    finally:
        rig.close()


def test_jpeg95_against_the_original_frames_within_0_01_px(context):
    """The original frames raw against the same frames as JPEG quality 95 (lossy): the
    node's weighted centroids move by the coding noise, measured 0.0055 px at most."""
    rig = TwoNodes(context)
    try:
        frames = [f.image for f in Simulator(rig.scene, preset_effects("camera_sync"), seed=1).run(6)]
        worst = 0.0
        for img in frames:
            r, c = rig.send(img, convert.compressed_msg_from_gray(img, 0, "camera", fmt="jpeg", jpeg_quality=95))
            (ir, xr), (ic, xc) = _xy(r), _xy(c)
            assert np.array_equal(ir, ic)
            worst = max(worst, float(np.abs(xr - xc).max()))
        assert 0.0 < worst <= 0.01
    finally:
        rig.close()


def test_bad_compressed_data_is_rejected_not_fatal():
    from vps_centroid.errors import InvalidImageError

    with pytest.raises(InvalidImageError, match="neither JPEG nor PNG"):
        image_from_compressed(b"GIF89a....", "gif")
    ok, buf = cv2.imencode(".png", np.zeros((8, 8), np.uint8))
    with pytest.raises(InvalidImageError, match="damaged"):
        image_from_compressed(buf.tobytes()[:30], "png")


def test_offline_reader_reads_compressed_recordings(tmp_path):
    from vps_analysis.bag import BagWriter, open_bag
    from vps_centroid.bagio import typestore

    ts = typestore()
    cls = ts.types["sensor_msgs/msg/CompressedImage"]
    hdr = ts.types["std_msgs/msg/Header"]
    stamp = ts.types["builtin_interfaces/msg/Time"]
    img = next(Simulator(Scene.stationary(radius_px=15.0), seed=0).run(1)).image
    ok, buf = cv2.imencode(".png", img)
    p = tmp_path / "c.mcap"
    with BagWriter(p) as bag:
        bag.add_topic("/camera/image_raw/compressed", "sensor_msgs/msg/CompressedImage")
        for i in range(3):
            m = cls(header=hdr(stamp=stamp(sec=1, nanosec=i), frame_id="camera"), format="png",
                    data=np.frombuffer(buf.tobytes(), np.uint8))
            bag.write("/camera/image_raw/compressed", 1_000_000_000 + i, m)
    frames = list(open_bag(p).images())
    assert len(frames) == 3 and np.array_equal(frames[0].image, img) and frames[2].stamp_ns == 1_000_000_002
