"""recorder: raw subscriptions into a rosbag2-compatible MCAP; SIGINT finishes the file,
kill -9 leaves a complete file up to the last flushed chunk, read by ours, rosbags and mcap."""
import os
import signal
import subprocess
import sys
import warnings

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from vps_analysis.bag import open_bag  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.recorder import Recorder  # noqa: E402

pytestmark = pytest.mark.ros
IMAGE_HASH = "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"


def test_in_process_recording_holds_every_message_with_qos_and_type_hash(context, tmp_path):
    out = tmp_path / "rec.mcap"
    pub_node = rclpy.create_node("test_camera", context=context)
    image_pub = pub_node.create_publisher(type(convert.image_msg_from_gray(np.zeros((1, 1), np.uint8), 0)),
                                          "camera/image_raw",
                                          QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    text_pub = pub_node.create_publisher(String, "centroids_text", 10)
    rec = Recorder(context=context, parameter_overrides=[
        Parameter("output", value=str(out)),
        Parameter("topics", value=["camera/image_raw", "centroids_text", "pose"]),
        Parameter("discovery_period_s", value=0.1)])
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(pub_node)
    ex.add_node(rec)
    try:
        assert spin_until(ex, lambda: image_pub.get_subscription_count() == 1
                          and text_pub.get_subscription_count() == 1)
        frames = [np.full((48, 64), i, np.uint8) for i in range(20)]
        for i, f in enumerate(frames):
            image_pub.publish(convert.image_msg_from_gray(f, 1000 + i, "cam"))
            text_pub.publish(String(data=f"m{i}"))
            ex.spin_once(timeout_sec=0.01)
        assert spin_until(ex, lambda: rec.message_count == 40)
    finally:
        rec.close()
        ex.shutdown()
        rec.destroy_node()
        pub_node.destroy_node()
    reader = open_bag(out)
    assert reader.topics == {"/camera/image_raw": "sensor_msgs/msg/Image", "/centroids_text": "std_msgs/msg/String"}
    got = list(reader.images())
    assert [g.stamp_ns for g in got] == [1000 + i for i in range(20)]
    np.testing.assert_array_equal(got[13].image, frames[13])
    assert [r.msg.data for r in reader.messages(["centroids_text"])] == [f"m{i}" for i in range(20)]
    meta = reader.channel_metadata("/camera/image_raw")
    assert meta["topic_type_hash"] == IMAGE_HASH
    qos = yaml.safe_load(meta["offered_qos_profiles"])
    assert len(qos) == 1 and qos[0]["reliability"] == "reliable"


def _start_recorder(out, domain_id, extra=()):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "vps_centroid.ros.recorder", "--ros-args", "-p", f"output:={out}",
           "-p", "topics:=[chatter]", "-p", "discovery_period_s:=0.1", *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _publish(context, count, sent, pub, ex, period_s=0.01):
    for _ in range(count):
        pub.publish(String(data=str(len(sent))))
        sent.append(len(sent))
        ex.spin_once(timeout_sec=period_s)


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_run_leaves_a_complete_file_with_every_message_sent_before_it(
        context, domain_id, tmp_path, signum):
    out = tmp_path / "sig.mcap"
    proc = _start_recorder(out, domain_id)
    node = rclpy.create_node("talker", context=context)
    pub = node.create_publisher(String, "chatter", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    sent = []
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 20.0), "recorder never subscribed"
        _publish(context, 60, sent, pub, ex)
        spin_until(ex, lambda: False, 0.5)  # let the last ones arrive
        before = len(sent)
        proc.send_signal(signum)
        _publish(context, 30, sent, pub, ex)  # still publishing while it shuts down
        out_text, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        ex.shutdown()
        node.destroy_node()
    assert proc.returncode == 0, out_text
    reader = open_bag(out)  # a complete file: no truncation warning (filterwarnings=error)
    assert not reader.truncated
    got = [int(r.msg.data) for r in reader.messages()]
    assert got[:before] == list(range(before))  # every message sent before the signal
    assert before <= len(got) <= len(sent) and reader.message_count == len(got)
    assert f"wrote {len(got)} messages" in out_text


@pytest.mark.slow
def test_kill_9_leaves_a_file_readable_up_to_its_last_flushed_chunk(context, domain_id, tmp_path):
    out = tmp_path / "killed.mcap"
    proc = _start_recorder(out, domain_id, ["-p", "flush_interval_s:=0.2"])
    node = rclpy.create_node("talker", context=context)
    pub = node.create_publisher(String, "chatter", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    sent = []
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 20.0), "recorder never subscribed"
        _publish(context, 40, sent, pub, ex)
        spin_until(ex, lambda: False, 1.0)  # > flush interval: everything is on disk
        proc.kill()
        proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        ex.shutdown()
        node.destroy_node()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reader = open_bag(out)
        got = [int(r.msg.data) for r in reader.messages()]
    # BagWriter ends every flush with a summary-less footer: the killed file is a complete
    # MCAP (nothing flushed is missing, so nothing is said), and rosbags and mcap's seeking
    # reader open it too (before: "File end magic is invalid", RecordLengthLimitExceeded)
    assert not reader.truncated and not caught
    assert got == list(range(40))
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([out], default_typestore=store) as rb:
        assert [int(rb.deserialize(raw, c.msgtype).data) for c, _, raw in rb.messages()] == list(range(40))
    with open(out, "rb") as f:
        assert [int(store.deserialize_cdr(m.data, "std_msgs/msg/String").data)
                for _, _, m in make_reader(f).iter_messages()] == list(range(40))
    fastdds = os.path.join(os.path.dirname(sys.executable), "fastdds")
    if os.path.exists(fastdds):  # the killed participant's shared-memory files stay otherwise
        subprocess.run([fastdds, "shm", "clean"], capture_output=True, timeout=30, check=False)


def test_recorder_follows_remapped_topics_and_names_those_that_never_appeared(context, tmp_path, capfd):
    out = tmp_path / "remapped.mcap"
    pub_node = rclpy.create_node("driver", context=context)
    image_pub = pub_node.create_publisher(type(convert.image_msg_from_gray(np.zeros((1, 1), np.uint8), 0)),
                                          "/my_cam/image_raw", 10)
    # as a launch file remaps the camera topics of the node and of the recorder alike
    rec = Recorder(context=context, cli_args=["--ros-args", "-r", "camera/image_raw:=/my_cam/image_raw"],
                   parameter_overrides=[Parameter("output", value=str(out)),
                                        Parameter("topics", value=["camera/image_raw", "camera/camera_info", "pose"]),
                                        Parameter("discovery_period_s", value=0.1)])
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(pub_node)
    ex.add_node(rec)
    try:
        assert rec.wanted == ["/my_cam/image_raw", "/camera/camera_info", "/pose"]
        assert spin_until(ex, lambda: image_pub.get_subscription_count() == 1)
        for i in range(5):
            image_pub.publish(convert.image_msg_from_gray(np.full((4, 4), i, np.uint8), 10 + i))
        assert spin_until(ex, lambda: rec.message_count == 5)
    finally:
        rec.close()
        ex.shutdown()
        rec.destroy_node()
        pub_node.destroy_node()
    assert open_bag(out).topics == {"/my_cam/image_raw": "sensor_msgs/msg/Image"}
    assert rec.never_appeared == ["/camera/camera_info", "/pose"]
    err = capfd.readouterr().err
    assert "never appeared, not in remapped.mcap: /camera/camera_info, /pose" in err


def test_recorder_follows_the_inputs_of_a_remapped_node(context, tmp_path):
    from sensor_msgs.msg import Image

    out = tmp_path / "followed.mcap"
    driver = rclpy.create_node("driver", context=context)
    image_pub = driver.create_publisher(Image, "/my_cam/image_raw", 10)
    # only the node is remapped; the recorder is not, and finds the node's input in the graph
    node = rclpy.create_node("centroid_node", context=context,
                             cli_args=["--ros-args", "-r", "camera/image_raw:=/my_cam/image_raw"])
    node.create_subscription(Image, "camera/image_raw", lambda m: None, 10)
    rec = Recorder(context=context, parameter_overrides=[Parameter("output", value=str(out)),
                                                         Parameter("topics", value=["camera/image_raw"]),
                                                         Parameter("discovery_period_s", value=0.1)])
    ex = SingleThreadedExecutor(context=context)
    for n in (driver, node, rec):
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: image_pub.get_subscription_count() == 2, 20)
        for i in range(3):
            image_pub.publish(convert.image_msg_from_gray(np.full((4, 4), i, np.uint8), 10 + i))
        assert spin_until(ex, lambda: rec.message_count == 3)
    finally:
        rec.close()
        ex.shutdown()
        for n in (driver, node, rec):
            n.destroy_node()
    assert "/my_cam/image_raw" in rec.wanted and rec.never_appeared == ["/camera/image_raw"]
    assert open_bag(out).topics == {"/my_cam/image_raw": "sensor_msgs/msg/Image"}
