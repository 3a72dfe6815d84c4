"""centroid_node with synthetic_camera in one executor: centroids and pose against the
simulator's truth, block averages against the scatter of their own frames."""
import math
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import spin_until, use_package_profile  # noqa: E402
from sensor_msgs.msg import PointCloud2  # noqa: E402

from vps_centroid.averaging import pose_deviations  # noqa: E402
from vps_centroid.geometry import Pose  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.centroid_node import CentroidAverager, CentroidNode, StampGapCounter  # noqa: E402
from vps_centroid.ros.synthetic_camera import SyntheticCamera  # noqa: E402

pytestmark = pytest.mark.ros


class Pipeline:
    """synthetic_camera + centroid_node + a test subscriber in one executor."""

    def __init__(self, context, camera_params=(), node_params=()):
        self.camera = SyntheticCamera(context=context, parameter_overrides=list(camera_params))
        self.node = CentroidNode(context=context, parameter_overrides=[
            Parameter("diagnostics_period_s", value=0.2), *node_params])
        self.sub = rclpy.create_node("test_sink", context=context)
        self.got = {"centroids": [], "pose": [], "pose_averaged": [], "centroids_averaged": [], "diag": []}
        for topic, typ, key in (("centroids", PointCloud2, "centroids"), ("pose", PoseStamped, "pose"),
                                ("pose_averaged", PoseWithCovarianceStamped, "pose_averaged"),
                                ("centroids_averaged", PointCloud2, "centroids_averaged"),
                                ("/diagnostics", DiagnosticArray, "diag")):
            self.sub.create_subscription(typ, topic, lambda m, k=key: self.got[k].append(m), 100)
        self.ex = SingleThreadedExecutor(context=context)
        for n in (self.camera, self.node, self.sub):
            self.ex.add_node(n)

    def close(self):
        self.ex.shutdown()
        for n in (self.camera, self.node, self.sub):
            n.destroy_node()


def _blocks(per_frame, averaged, m):
    """(averaged message, its M per-frame messages) for every averaged message whose block
    the sink received whole: M consecutive per-frame messages (by stamp) whose mean stamp is
    the averaged stamp (a block that began before the sink matched, or lost a message to a
    busy executor, has none)."""
    frames = sorted(per_frame, key=convert.stamp_ns)
    stamps = np.array([convert.stamp_ns(f) for f in frames], dtype=np.int64)
    out = []
    for avg in list(averaged):
        t = convert.stamp_ns(avg)
        for k in range(len(frames) - m + 1):
            w = stamps[k:k + m]
            if abs(np.mean(w - w[0]) + w[0] - t) < 2:
                out.append((avg, frames[k:k + m]))
                break
    return out


def _pose_of(msg) -> Pose:
    p, q = msg.position, msg.orientation
    return Pose.from_quaternion([q.x, q.y, q.z, q.w], [p.x, p.y, p.z])


def test_centroids_and_pose_match_the_simulator_truth(mcontext):
    pipe = Pipeline(mcontext, [Parameter("preset", value="ideal")],
                    [Parameter("estimator", value="weighted")])
    try:
        assert spin_until(pipe.ex, lambda: len(pipe.got["pose"]) >= 5 and len(pipe.got["centroids"]) >= 5, 30)
        truth = next(pipe.camera.simulator.run(1))
    finally:
        pipe.close()
    for msg in pipe.got["centroids"]:
        cloud = convert.centroids_from_pointcloud2(msg)
        assert msg.header.frame_id == "camera"
        np.testing.assert_array_equal(cloud.ids, np.arange(36))
        err = cloud.xy - truth.centres_px[cloud.ids]
        assert np.max(np.abs(err)) <= 0.02
        # front-on, no distortion: the corrected centre is the ideal projection (= truth)
        assert np.max(np.abs(cloud.xy_corrected - truth.centres_px[cloud.ids])) <= 0.02
        assert np.all(np.abs(cloud.area - truth.areas_px2[cloud.ids]) < 0.05 * truth.areas_px2[cloud.ids])
    stamps = [convert.stamp_ns(m) for m in pipe.got["centroids"]]
    assert {convert.stamp_ns(m) for m in pipe.got["pose"]} <= set(stamps)  # header copied from the image
    for msg in pipe.got["pose"]:
        pose = _pose_of(msg.pose)
        assert np.linalg.norm(pose.translation_m - truth.pose.translation_m) < 1e-3
        assert math.degrees(pose.angle_to(truth.pose)) < 0.05


def test_pose_averaged_every_m_frames_with_a_covariance_from_their_scatter(mcontext):
    m = 8
    pipe = Pipeline(mcontext, [Parameter("preset", value="ideal"), Parameter("fps", value=30.0),
                               Parameter("effects", value=["gray_noise:sigma_gray=3.0"]),
                               ],
                    [Parameter("block_size", value=m), Parameter("move_threshold_mm", value=50.0),
                     Parameter("move_threshold_deg", value=10.0), Parameter("move_threshold_px", value=50.0)])
    try:
        assert spin_until(pipe.ex, lambda: len(_blocks(pipe.got["pose"], pipe.got["pose_averaged"], m)) >= 2, 60)
        stats = pipe.node.stats
        with stats.lock:
            assert stats.averaged_poses == stats.poses // m and stats.block_restarts == 0
    finally:
        pipe.close()
    for avg, block in _blocks(pipe.got["pose"], pipe.got["pose_averaged"], m):
        pos = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in block])
        quat = np.array([[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w]
                         for p in block])
        mean_pose, dev = pose_deviations(pos, quat)
        got = _pose_of(avg.pose.pose)
        # the same mean of ~0.5 m values, here and in the node: a few eps * 0.5 m
        assert np.linalg.norm(got.translation_m - pos.mean(axis=0)) < 1e-9
        assert got.angle_to(mean_pose) < 1e-6      # arccos resolution near 0
        cov = np.array(avg.pose.covariance).reshape(6, 6)
        scatter = np.cov(dev, rowvar=False, ddof=1)
        assert np.all(np.diag(scatter) > 0)
        ratio = np.diag(cov) / (np.diag(scatter) / m)     # = M / n_eff per component
        # never below the white-noise value S / M (up to the deviations being taken about the mean of the
        # history and block together), and not wildly above it for white pixel noise
        assert np.all(ratio >= 0.99) and np.all(ratio < 4.0), ratio


def test_centroids_averaged_hold_n_and_std_of_their_block(mcontext):
    m = 6
    pipe = Pipeline(mcontext, [Parameter("fps", value=30.0), Parameter("effects", value=["gray_noise:sigma_gray=3.0"])],
                    [Parameter("block_size", value=m), Parameter("move_threshold_mm", value=50.0),
                     Parameter("move_threshold_deg", value=10.0)])
    try:
        assert spin_until(pipe.ex, lambda: len(_blocks(pipe.got["centroids"], pipe.got["centroids_averaged"], m)) >= 1,
                          60)
    finally:
        pipe.close()
    for avg_msg, block_msgs in _blocks(pipe.got["centroids"], pipe.got["centroids_averaged"], m):
        avg = convert.centroids_from_pointcloud2(avg_msg)
        block = np.stack([convert.centroids_from_pointcloud2(c).xy for c in block_msgs])
        np.testing.assert_array_equal(avg.n, np.full(36, m))
        # float64 through PointCloud2 bit for bit; the mean of ~300 px values: eps * 300 = 7e-14 px
        np.testing.assert_allclose(avg.xy, block.mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(avg.std_xy, block.std(axis=0, ddof=1), atol=1e-12)
        assert np.all(avg.std_xy > 0)


def test_a_moving_target_restarts_the_centroid_block():
    avg = CentroidAverager(4, move_threshold_px=0.5)
    ids = np.arange(5)
    xy = np.column_stack([np.arange(5) * 30.0, np.zeros(5)])
    nan = np.full((5, 2), np.nan)
    assert avg.add(ids, xy, np.ones(5), nan, 0) is None
    assert avg.add(ids, xy + 0.1, np.ones(5), nan, 1) is None
    assert avg.add(ids, xy + 1.0, np.ones(5), nan, 2) is None        # moved: a new block starts here
    assert avg.restarts == 1 and len(avg) == 1
    for k in range(2):
        assert avg.add(ids, xy + 1.0, np.ones(5), nan, 3 + k) is None
    out = avg.add(ids, xy + 1.2, np.ones(5), nan, 5)
    assert out is not None and out.n_frames == 4 and out.stamp_ns == 4   # mean of stamps 2..5 (3.5 -> 4)
    np.testing.assert_allclose(out.xy, xy + 1.05)
    assert np.all(np.isnan(out.xy_corrected))


def test_stamp_gaps_count_frames_that_never_arrived():
    c = StampGapCounter()
    period = 66_666_667
    stamps = [k * period for k in range(10)] + [k * period for k in range(13, 20)] + [19 * period]
    for s in stamps:
        c.add(s)
    assert c.missing == 3 and c.out_of_order == 1
    assert abs(c.period_s - period * 1e-9) < 1e-9


@pytest.mark.parametrize("node_cls, name, override", [(CentroidNode, "centroid_node", ("block_size", 50)),
                                                      (SyntheticCamera, "synthetic_camera", ("seed", 5))])
def test_the_params_file_in_config_loads_and_states_the_defaults(node_cls, name, override):
    import random

    import yaml

    from vps_centroid.ros.outputs import OUTPUT_PARAMETERS
    from vps_centroid.ros.params import CENTROID_PARAMETERS
    from vps_centroid.ros.synthetic_camera import CAMERA_PARAMETERS

    path = Path(__file__).resolve().parents[2] / "config" / f"{name}.yaml"
    use_package_profile()
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=random.SystemRandom().randint(60, 99),
               args=["--ros-args", "--params-file", str(path), "-p", f"{override[0]}:={override[1]}"])
    try:
        node = node_cls(context=ctx)
        specs = CENTROID_PARAMETERS + OUTPUT_PARAMETERS if node_cls is CentroidNode else CAMERA_PARAMETERS
        listed = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
        assert set(listed) == {s.name for s in specs}
        for s in specs:
            assert s.default == listed[s.name], s.name
            want = override[1] if s.name == override[0] else s.default   # -p after the file wins
            assert node.get_parameter(s.name).value == want, s.name
        node.destroy_node()
    finally:
        ctx.try_shutdown()


def test_averages_never_straddle_a_move_of_the_target(mcontext):
    m = 5
    # a translation stage: 0.5 mm (0.8 px) steps every 10 frames; blocks of 5 must restart
    pipe = Pipeline(mcontext, [Parameter("fps", value=30.0), Parameter("stage_step_mm", value=0.5),
                               Parameter("frames_per_step", value=10), Parameter("stage_steps", value=6),
                               Parameter("effects", value=["gray_noise:sigma_gray=2.0"])],
                    [Parameter("block_size", value=m)])
    try:
        assert spin_until(pipe.ex, lambda: pipe.node.stats.block_restarts >= 3
                          and len(pipe.got["centroids_averaged"]) >= 3 and len(pipe.got["pose_averaged"]) >= 3, 40)
    finally:
        pipe.close()
    for msg in pipe.got["centroids_averaged"]:
        cloud = convert.centroids_from_pointcloud2(msg)
        assert np.all(cloud.n >= 2) and np.nanmax(cloud.std_xy) < 0.1    # a straddled 0.8 px step: ~0.4
    for msg in pipe.got["pose_averaged"]:
        cov = np.array(msg.pose.covariance).reshape(6, 6)
        assert np.sqrt(cov[0, 0]) < 5e-5                              # 0.5 mm steps averaged: > 1e-4 m
