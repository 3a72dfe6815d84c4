"""centroid_node's input thread: images and CameraInfos are taken from the node's own wait set,
not by the executor, and what arrives over DDS, garbage included, never stops it."""
import random
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.centroid_node import CentroidNode  # noqa: E402
from vps_centroid.sim import Scene, Simulator  # noqa: E402
from vps_centroid.sim.fuzz import garbage_image_fields, noise_image, random_discs_image  # noqa: E402


def _wait(predicate, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < end:
        time.sleep(0.02)
    return predicate()


@pytest.fixture(params=[(1, True), (1, False), (2, True)],
                ids=["frame_queue-1-inline", "frame_queue-1-worker", "frame_queue-2-worker"])
def rig(context, request):
    from sensor_msgs.msg import CameraInfo, Image

    queue, inline = request.param
    node = CentroidNode(context=context, parameter_overrides=[Parameter("frame_queue", value=queue),
                                                              Parameter("inline_processing", value=inline)])
    # frame_queue 1 (inline_processing): the input thread processes each frame itself; else a worker does
    assert (node._worker is None) == (queue == 1 and inline)
    src = rclpy.create_node("input_source", context=context)
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = src.create_publisher(Image, "camera/image_raw", qos)
    info = src.create_publisher(CameraInfo, "camera/camera_info", qos)
    assert _wait(lambda: pub.get_subscription_count() >= 1 and info.get_subscription_count() >= 1)
    yield node, pub, info
    node.destroy_node()
    src.destroy_node()


def test_frames_are_taken_and_processed_with_no_executor_spinning(rig):
    node, pub, info = rig
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    # the executor never waits on the input subscriptions nor their QoS events
    assert not executor.can_execute(node._image_sub) and not executor.can_execute(node._info_sub)
    assert all(not executor.can_execute(h) for s in (node._image_sub, node._info_sub) for h in s.event_handlers)
    scene = Scene.stationary(radius_px=15.0, width=640, height=480)
    frame = next(Simulator(scene, seed=0).run(1))
    for k in range(1, 40):                       # nobody spins: the node's own thread takes them
        info.publish(convert.camera_info_msg(scene.camera, k, "camera"))
        pub.publish(convert.image_msg_from_gray(frame.image, k, "camera"))
        time.sleep(0.03)
        if node.stats.poses >= 3:
            break
    assert _wait(lambda: node.stats.poses >= 3), vars(node.stats)
    assert node.stats.rejected_images == 0 and node.stats.rejected_info == 0
    assert node.stats.last_identified == 36
    node.close()
    assert not node._taker.is_alive() and (node._worker is None or not node._worker.is_alive())


def test_garbage_bytes_on_the_image_topic_never_stop_the_input(rig):
    node, pub, _ = rig
    good = serialize_message(convert.image_msg_from_gray(np.zeros((48, 64), np.uint8), 1, "camera"))
    rng = random.Random(5)
    garbage = [b"", b"\x00\x01\x00\x00", good[:10], good[:40], good[:-100],
               bytes(rng.getrandbits(8) for _ in range(300)),
               good[:4] + b"\xff\xff\xff\x7f" + good[8:],          # a frame_id longer than the message
               good[:20] + b"\xff\xff\xff\xff" + good[24:]]        # a height of 4 G rows
    garbage += [bytes(rng.getrandbits(8) for _ in range(rng.randrange(4, 4000))) for _ in range(30)]
    for blob in garbage:
        pub.publish(blob)                        # serialized bytes, as a broken driver would send
        time.sleep(0.01)
    time.sleep(0.3)
    before = node.stats.processed
    assert node._taker.is_alive() and (node._worker is None or node._worker.is_alive())
    for _ in range(20):                          # valid frames after the garbage are processed
        pub.publish(good)
        time.sleep(0.03)
        if node.stats.processed > before:
            break
    assert _wait(lambda: node.stats.processed > before), vars(node.stats)
    assert node._taker.is_alive()


def test_bad_images_over_dds_are_each_rejected_or_answered_and_the_node_goes_on(rig):
    """Images that deserialize but are wrong (sizes, steps, encodings, data lengths, noise, random
    discs), published over DDS between valid frames: every image the node takes is processed or
    rejected with a reason (or superseded, counted), the input goes on, and the valid frame after
    them gives the target's 36 features and a pose."""
    from sensor_msgs.msg import Image

    node, pub, info = rig
    scene = Scene.stationary(radius_px=15.0, width=640, height=480)
    good = next(Simulator(scene, seed=0).run(1)).image
    rng = np.random.default_rng(8)
    stamp = 10 ** 9
    for _ in range(60):
        stamp += 33_333_333
        r = rng.random()
        if r < 0.6:
            g = garbage_image_fields(rng)
            g.pop("kind")
            msg = Image(width=g["width"], height=g["height"], encoding=g["encoding"], step=g["step"],
                        is_bigendian=g["is_bigendian"])
            msg.data = g["data"]
        else:
            img = (random_discs_image if r < 0.8 else noise_image)(rng, (480, 640))
            msg = convert.image_msg_from_gray(img, stamp, "camera")
        msg.header.stamp = convert.time_msg(stamp)
        info.publish(convert.camera_info_msg(scene.camera, stamp, "camera"))
        pub.publish(msg)
        time.sleep(0.02)
    assert node._taker.is_alive()
    s = node.stats

    def settled():
        with s.lock:
            return s.received == s.processed + s.rejected_images + s.superseded and not node._pending

    assert _wait(settled, 30), vars(s)
    bad = (s.received, s.rejected_images)
    assert bad[0] >= 10 and bad[1] >= 5, bad          # most arrived; the broken ones were refused
    before = s.poses
    for _ in range(40):
        stamp += 33_333_333
        info.publish(convert.camera_info_msg(scene.camera, stamp, "camera"))
        pub.publish(convert.image_msg_from_gray(good, stamp, "camera"))
        time.sleep(0.03)
        if s.poses > before:
            break
    assert _wait(lambda: s.poses > before), vars(s)
    assert s.last_identified == 36 and node._taker.is_alive()
    diag = dict(node.diagnostic_status().values)
    assert int(diag["images_taken"]) == s.received and float(diag["take_age_ms_total"]) > 0
    assert float(diag["process_ms_total"]) > 0 and float(diag["publish_cpu_ms_total"]) > 0


def test_opencv_threads_sets_the_process_pool_and_0_leaves_it(context):
    import cv2

    before = cv2.getNumThreads()
    try:
        cv2.setNumThreads(3)
        node = CentroidNode(context=context, parameter_overrides=[Parameter("opencv_threads", value=0)])
        assert cv2.getNumThreads() == 3
        node.destroy_node()
        node = CentroidNode(context=context)              # the default: one thread
        assert cv2.getNumThreads() == 1
        node.destroy_node()
    finally:
        cv2.setNumThreads(before)


def test_inline_with_a_deep_reader_takes_the_backlog_and_processes_only_the_newest(context):
    """``image_depth`` > 1 with inline processing: frames that waited in the reader while the node
    was busy are all taken at once, the newest is processed and the others are counted as
    superseded (``frames_dropped_node``), never processed late. The backlog is made deterministic
    by holding the first frame's processing until the later frames are in the reader."""
    import threading

    from sensor_msgs.msg import CameraInfo, Image

    node = CentroidNode(context=context, parameter_overrides=[
        Parameter("image_depth", value=8), Parameter("image_reliability", value="reliable")])
    assert node._inline and node._drain
    seen, release = [], threading.Event()
    process = node._process

    def held_process(msg):
        seen.append(convert.stamp_ns(msg))
        if len(seen) == 1:
            release.wait(10.0)                   # busy on frame 1 until the backlog is in the reader
        process(msg)

    node._process = held_process
    src = rclpy.create_node("backlog_source", context=context)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = src.create_publisher(Image, "camera/image_raw", qos)
    info = src.create_publisher(CameraInfo, "camera/camera_info", qos)
    try:
        assert _wait(lambda: pub.get_subscription_count() >= 1 and info.get_subscription_count() >= 1)
        scene = Scene.stationary(radius_px=15.0, width=640, height=480)
        image = next(Simulator(scene, seed=0).run(1)).image
        stamps = [10 ** 9 + k * 33_333_333 for k in range(6)]
        info.publish(convert.camera_info_msg(scene.camera, stamps[0], "camera"))
        time.sleep(0.2)
        pub.publish(convert.image_msg_from_gray(image, stamps[0], "camera"))
        assert _wait(lambda: len(seen) == 1)
        for s in stamps[1:]:                      # 5 frames arrive while frame 1 is processed
            pub.publish(convert.image_msg_from_gray(image, s, "camera"))
        time.sleep(0.5)                           # delivered into the reliable depth-8 reader
        release.set()
        st = node.stats
        assert _wait(lambda: st.received == 6 and st.processed + st.rejected_images == 2), vars(st)
        time.sleep(0.3)
        assert seen == [stamps[0], stamps[-1]], [(s - stamps[0]) // 33_333_333 for s in seen]
        assert st.superseded == 4 and st.received == 6, vars(st)
        assert st.poses == 2 and st.last_identified == 36, vars(st)
        diag = dict(node.diagnostic_status().values)
        assert int(diag["images_taken"]) == 6 and int(diag["frames_dropped_node"]) == 4
    finally:
        release.set()
        node.destroy_node()
        src.destroy_node()
