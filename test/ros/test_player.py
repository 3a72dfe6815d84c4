"""player: a recording's serialized messages back onto their topics, with the recorded
timing scaled by the rate, start offset, loop, topic filter and remapping, /clock and the
recorded QoS."""
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402

from vps_analysis.bag import BagWriter, camera_info_msg, image_msg, qos_profile_yaml  # noqa: E402
from vps_centroid.bagio.raw import QosSpec, RawRecording, qos_of_offers  # noqa: E402
from vps_centroid.camera import CameraModel  # noqa: E402
from vps_centroid.errors import ParameterError  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402
from vps_centroid.ros.player import Player, parse_remaps  # noqa: E402

pytestmark = pytest.mark.ros
T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 50_000_000          # 20 Hz: 20 frames span 0.95 s
N = 20
CAMERA = CameraModel(64, 48, 80.0, 81.0, 31.5, 23.5, (0.0, 0.0, 0.0, 0.0, 0.0))


def frame(i):
    img = (np.add.outer(np.arange(48), np.arange(64)) % 200).astype(np.uint8)
    img[0, 0] = i
    return img


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "rec.mcap"
    with BagWriter(path) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image",
                      offered_qos=qos_profile_yaml(reliability="best_effort", depth=3))
        bag.add_topic("/camera/camera_info", "sensor_msgs/msg/CameraInfo",
                      offered_qos=qos_profile_yaml(durability="transient_local", depth=1))
        for i in range(N):
            t = T0_NS + i * PERIOD_NS
            bag.write("/camera/camera_info", t, camera_info_msg(CAMERA, t, "cam"))
            bag.write("/camera/image_raw", t, image_msg(frame(i), t, "cam"))
    return path


def _run(context, params, subscribe, timeout_s=30.0):
    """A player and a probe in one executor until the player is done; returns (player, got)."""
    probe = rclpy.create_node("probe", context=context)
    got = {}
    for topic, cls in subscribe.items():
        got[topic] = []
        probe.create_subscription(cls, topic, lambda m, t=topic: got[t].append((time.monotonic(), m)),
                                  QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    # delay_s: the executor is spinning before the first message (else they queue and arrive in a burst)
    player = Player(context=context, parameter_overrides=[Parameter("wait_for_subscribers", value=1),
                                                          Parameter("delay_s", value=0.5),
                                                          *[Parameter(k, value=v) for k, v in params.items()]])
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(probe)
    ex.add_node(player)
    try:
        assert spin_until(ex, lambda: player.done.done(), timeout_s)
        spin_until(ex, lambda: False, 0.3)          # the last messages in flight
    finally:
        ex.shutdown()
        player.destroy_node()
        probe.destroy_node()
    return player, got


def test_plays_every_frame_in_order_with_the_recorded_bytes_and_timing(context, recording):
    player, got = _run(context, {"bag": str(recording), "rate": 2.0},
                       {"/camera/image_raw": Image, "/camera/camera_info": CameraInfo})
    frames = got["/camera/image_raw"]
    assert [convert.stamp_ns(m) for _, m in frames] == [T0_NS + i * PERIOD_NS for i in range(N)]
    for i, (_, m) in enumerate(frames):
        np.testing.assert_array_equal(convert.gray_from_image_msg(m), frame(i))
    # recorded span 0.95 s at 2x: 0.475 s between the first and the last arrival (a loaded machine
    # can only make it later, and the schedule is absolute, so lateness does not accumulate)
    span = frames[-1][0] - frames[0][0]
    assert 0.475 - 0.02 < span < 0.475 + 0.5, span
    assert player.published == 2 * N


def test_topic_filter_remap_and_start_offset(context, recording):
    params = {"bag": str(recording), "rate": 4.0, "topics": ["/camera/image_raw"],
              "remap": ["/camera/image_raw:=/cam2/image"], "start_offset_s": 0.5}
    player, got = _run(context, params, {"/cam2/image": Image, "/camera/camera_info": CameraInfo,
                                         "/camera/image_raw": Image})
    assert player.playing == ["/camera/image_raw"]
    stamps = [convert.stamp_ns(m) for _, m in got["/cam2/image"]]
    assert stamps == [T0_NS + i * PERIOD_NS for i in range(10, N)]    # from 0.5 s on
    assert got["/camera/camera_info"] == [] and got["/camera/image_raw"] == []


def test_loop_plays_again_and_clock_follows_the_recording(context, recording):
    from rosgraph_msgs.msg import Clock

    probe = rclpy.create_node("probe", context=context)
    images, clocks = [], []
    probe.create_subscription(Image, "/camera/image_raw", images.append,
                              QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    probe.create_subscription(CameraInfo, "/camera/camera_info", lambda m: None, 10)
    probe.create_subscription(Clock, "/clock", clocks.append, 100)
    player = Player(context=context, parameter_overrides=[
        Parameter("bag", value=str(recording)), Parameter("rate", value=5.0), Parameter("loop", value=True),
        Parameter("clock_hz", value=50.0), Parameter("wait_for_subscribers", value=1)])
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(probe)
    ex.add_node(player)
    try:
        assert spin_until(ex, lambda: len(images) >= N + 5 and len(clocks) >= 5, 30)
        assert not player.done.done()                 # looping never ends by itself
    finally:
        ex.shutdown()
        player.destroy_node()
        probe.destroy_node()
    stamps = [convert.stamp_ns(m) for m in images]
    assert stamps[N:N + 5] == stamps[:5]               # the second pass starts over
    clock_ns = [convert.stamp_ns(c.clock) for c in clocks]
    # the recording's time (each pass starts again at its first stamp), advancing at 5x within a pass
    assert all(T0_NS <= t <= T0_NS + 2 * N * PERIOD_NS for t in clock_ns), clock_ns
    assert clock_ns[:3] == sorted(clock_ns[:3])


def test_each_topic_is_offered_the_recorded_qos(context, recording):
    probe = rclpy.create_node("probe", context=context)
    player = Player(context=context, parameter_overrides=[Parameter("bag", value=str(recording)),
                                                          Parameter("delay_s", value=60.0)])
    try:
        ex = SingleThreadedExecutor(context=context)
        ex.add_node(probe)
        assert spin_until(ex, lambda: len(probe.get_publishers_info_by_topic("/camera/image_raw")) == 1
                          and len(probe.get_publishers_info_by_topic("/camera/camera_info")) == 1)
        img = probe.get_publishers_info_by_topic("/camera/image_raw")[0].qos_profile
        info = probe.get_publishers_info_by_topic("/camera/camera_info")[0].qos_profile
    finally:
        player.destroy_node()
        probe.destroy_node()
    assert img.reliability == ReliabilityPolicy.BEST_EFFORT and img.durability == DurabilityPolicy.VOLATILE
    assert info.reliability == ReliabilityPolicy.RELIABLE and info.durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_qos_of_offers_adapts_like_ros2_bag_play():
    rel = qos_profile_yaml(reliability="reliable", depth=5)
    be = qos_profile_yaml(reliability="best_effort", depth=2)
    assert qos_of_offers(rel) == QosSpec("reliable", "volatile", 5)
    assert qos_of_offers(rel + "\n" + be) == QosSpec("best_effort", "volatile", 5)   # mixed: best effort
    # rosbag2 before Iron: enums as integers (reliability 2 = best effort, durability 1 = transient local)
    assert qos_of_offers("- history: 1\n  depth: 7\n  reliability: 2\n  durability: 1\n") == QosSpec(
        "best_effort", "transient_local", 7)
    assert qos_of_offers("") == QosSpec() and qos_of_offers("::: not yaml") == QosSpec()


def test_remap_entries_must_be_from_to():
    assert parse_remaps(["a:=/b", "", "/c/d:=e"]) == {"/a": "/b", "/c/d": "/e"}
    with pytest.raises(ParameterError, match="'a=b' is not 'from:=to'"):
        parse_remaps(["a=b"])


def test_a_truncated_recording_plays_up_to_its_last_complete_chunk(tmp_path, recording):
    data = recording.read_bytes()
    cut = tmp_path / "cut.mcap"
    with BagWriter(tmp_path / "chunked.mcap", chunk_size=8000) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        for i in range(N):
            bag.write("/camera/image_raw", T0_NS + i, image_msg(frame(i), T0_NS + i))
    data = (tmp_path / "chunked.mcap").read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    rec = RawRecording(cut)
    got = [m.log_time_ns - T0_NS for m in rec.messages()]
    assert 3 <= len(got) < N and got == list(range(len(got)))
    assert rec.topics["/camera/image_raw"].msgtype == "sensor_msgs/msg/Image"


def test_bad_start_is_one_line_and_exit_2(tmp_path):
    import subprocess

    for args, want in ((["--ros-args", "-p", f"bag:={tmp_path / 'missing.mcap'}"], "does not exist"),
                       (["--ros-args", "-p", "rate:=0.0"], "rate"),
                       ([], "bag is not set")):
        proc = subprocess.run([sys.executable, "-m", "vps_centroid.ros.player", *args], capture_output=True,
                              text=True, timeout=120, cwd=Path(__file__).resolve().parents[2])
        lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
        assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("ERROR: ") and want in lines[0], \
            (args, proc.stdout, proc.stderr)
