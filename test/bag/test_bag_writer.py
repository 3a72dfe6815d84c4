"""BagWriter writes what `ros2 bag record -s mcap` writes, readable by rosbags and mcap-ros2."""
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_samples import N_FRAMES, T0_NS, frame, write_sample
from mcap.reader import make_reader

from vps_analysis.bag import BagWriter, image_msg, message_definition, open_bag, qos_profile_yaml
from vps_centroid.errors import RecordingError

# RIHS01 hashes as rosidl computed them for Jazzy (share/sensor_msgs/msg/*.json of the wheels)
IMAGE_HASH = "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"
POINTCLOUD2_HASH = "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"


def test_file_has_ros2_profile_ros2msg_schemas_cdr_channels_and_a_summary(sample_bag):
    with open(sample_bag, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    names = {s.name: s for s in summary.schemas.values()}
    assert set(names) == {"sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/PointCloud2"}
    assert {s.encoding for s in names.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert summary.statistics.message_count == 3 * N_FRAMES
    assert sorted(summary.statistics.channel_message_counts.values()) == [N_FRAMES] * 3
    assert summary.statistics.message_start_time == T0_NS
    assert len(summary.chunk_indexes) > 1  # 8000-byte chunks: flushed as it went
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)


def test_schemas_hold_the_full_definition_with_dependencies_after_separator_lines(sample_bag):
    with open(sample_bag, "rb") as f:
        summary = make_reader(f).get_summary()
    image = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/Image").data.decode()
    first, *deps = image.split("=" * 80 + "\n")
    assert first.splitlines()[:2] == ["std_msgs/Header header", "uint32 height"]
    assert [d.splitlines()[0] for d in deps] == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    cloud = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/PointCloud2").data.decode()
    assert "MSG: sensor_msgs/PointField" in cloud and "uint8 FLOAT64=8" in cloud


def test_channels_carry_rosbag2_qos_yaml_and_rihs01_type_hash(sample_bag):
    with open(sample_bag, "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {c.topic: c.metadata for c in summary.channels.values()}
    assert by_topic["/camera/image_raw"]["topic_type_hash"] == IMAGE_HASH
    assert by_topic["/centroids"]["topic_type_hash"] == POINTCLOUD2_HASH
    qos = yaml.safe_load(by_topic["/centroids"]["offered_qos_profiles"])
    assert qos[0]["reliability"] == "reliable" and qos[0]["depth"] == 10
    assert qos[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}


def test_rosbag2_metadata_record_counts_every_topic(sample_bag):
    with open(sample_bag, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    info = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])
    assert info["message_count"] == 3 * N_FRAMES and info["storage_identifier"] == "mcap"
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]} == {
        "/camera/image_raw": N_FRAMES, "/camera/camera_info": N_FRAMES, "/centroids": N_FRAMES}


def test_rosbags_reads_the_bare_mcap_file_and_decodes_images(sample_bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([Path(sample_bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {"/camera/image_raw": N_FRAMES, "/camera/camera_info": N_FRAMES, "/centroids": N_FRAMES}
        conns = [c for c in reader.connections if c.topic == "/camera/image_raw"]
        images = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
        qos = conns[0].ext.offered_qos_profiles[0]
    assert len(images) == N_FRAMES and qos.depth == 10
    np.testing.assert_array_equal(images[7].data.reshape(48, 64), frame(7))


def test_mcap_ros2_support_decodes_every_message(sample_bag):
    from mcap_ros2.decoder import DecoderFactory

    with open(sample_bag, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        msgs = [(c.topic, m) for _, c, _, m in reader.iter_decoded_messages()]
    assert len(msgs) == 3 * N_FRAMES
    images = [m for topic, m in msgs if topic == "/camera/image_raw"]
    m = images[3]
    assert (m.width, m.height, m.encoding) == (64, 48, "mono8")
    np.testing.assert_array_equal(np.frombuffer(m.data, np.uint8).reshape(48, 64), frame(3))


def test_chunks_reach_the_disk_before_close(tmp_path):
    path = tmp_path / "live.mcap"
    bag = BagWriter(path, chunk_size=5000)
    bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
    for i in range(10):
        bag.write("/camera/image_raw", T0_NS + i, image_msg(frame(i), T0_NS + i))  # 3072 bytes each
    # each flush ends the file with a summary-less footer: a complete file, nothing to warn of
    reader = open_bag(path)
    assert not reader.truncated
    got = [f.image[0, 0] for f in reader.images()]
    assert got == list(range(10))  # 5 chunks of 2 frames, all flushed
    bag.close()
    assert open_bag(path).message_count == 10


def test_flush_interval_writes_a_small_chunk_after_the_interval(tmp_path, monkeypatch):
    import vps_centroid.bagio.writer as writer_mod

    clock = iter([0.0, 0.1, 5.0, 5.1])
    monkeypatch.setattr(writer_mod.time, "monotonic", lambda: next(clock))
    bag = BagWriter(tmp_path / "slow.mcap", flush_interval_s=1.0)
    bag.add_topic("/centroids", "sensor_msgs/msg/PointCloud2")
    from vps_analysis.bag import pointcloud2

    bag.write("/centroids", 1, pointcloud2([0], [[1, 2]], stamp_ns=1))   # t = 0.1 s: pending
    size_before = (tmp_path / "slow.mcap").stat().st_size
    bag.write("/centroids", 2, pointcloud2([0], [[1, 2]], stamp_ns=2))   # t = 5 s: flushed
    assert (tmp_path / "slow.mcap").stat().st_size > size_before + 100
    bag.close()


def test_uncompressed_and_uint16_recordings_round_trip(tmp_path):
    path = write_sample(tmp_path / "u16.mcap", n=3, dtype=np.uint16)
    frames = list(open_bag(path).images())
    assert frames[2].image.dtype == np.uint16
    np.testing.assert_array_equal(frames[2].image, frame(2, np.uint16))
    with BagWriter(tmp_path / "raw.mcap", compression=None) as bag:
        bag.add_topic("camera/image_raw", "sensor_msgs/Image")  # relative name, ROS 1 style type
        bag.write("camera/image_raw", 5, image_msg(frame(1), 5))
    reader = open_bag(tmp_path / "raw.mcap")
    assert reader.topics == {"/camera/image_raw": "sensor_msgs/msg/Image"}


def test_write_raw_stores_the_bytes_unchanged(tmp_path):
    from vps_analysis.bag import typestore

    raw = typestore().serialize_cdr(image_msg(frame(9), 77), "sensor_msgs/msg/Image")
    with BagWriter(tmp_path / "raw.mcap") as bag:
        bag.add_topic("/img", "sensor_msgs/msg/Image", offered_qos=qos_profile_yaml(reliability="best_effort"))
        bag.write_raw("/img", 77, memoryview(raw))
    with open(tmp_path / "raw.mcap", "rb") as f:
        (_, channel, message), = make_reader(f).iter_messages()
    assert message.data == raw and message.log_time == 77
    assert "reliability: best_effort" in channel.metadata["offered_qos_profiles"]


@pytest.mark.parametrize("call, match", [
    (lambda b: b.write("/nope", 0, None), "topic /nope not added"),
    (lambda b: b.add_topic("/x", "my_pkg/msg/Unknown"), "unknown to the rosbags Jazzy typestore"),
    (lambda b: b.add_topic("/x", "Image"), "not of the form pkg/msg/Type"),
    (lambda b: (b.add_topic("/x", "sensor_msgs/msg/Image"), b.add_topic("/x", "std_msgs/msg/Header")),
     "already has type"),
    (lambda b: qos_profile_yaml(reliability="sometimes"), "reliability 'sometimes'"),
])
def test_writer_errors_say_what_is_wrong(tmp_path, call, match):
    with BagWriter(tmp_path / "e.mcap") as bag, pytest.raises(RecordingError, match=match):
        call(bag)


def test_writer_refuses_bad_options_and_existing_files_when_asked(tmp_path):
    with pytest.raises(RecordingError, match="compression 'gzip'"):
        BagWriter(tmp_path / "a.mcap", compression="gzip")
    (tmp_path / "b.mcap").write_bytes(b"x")
    with pytest.raises(RecordingError, match="already exists"):
        BagWriter(tmp_path / "b.mcap", overwrite=False)
    with pytest.raises(RecordingError, match="cannot write"):
        BagWriter(tmp_path / "no_dir" / "c.mcap")


def test_unknown_types_can_be_written_with_their_own_definition(tmp_path):
    with BagWriter(tmp_path / "c.mcap") as bag:
        bag.add_topic("/custom", "my_pkg/msg/Thing", msgdef="int32 a\n", type_hash="RIHS01_" + "0" * 64)
        bag.write_raw("/custom", 1, b"\x00\x01\x00\x00\x05\x00\x00\x00")
    rec, = open_bag(tmp_path / "c.mcap").messages()
    assert rec.msgtype == "my_pkg/msg/Thing" and rec.msg.a == 5
    assert message_definition("std_msgs/Header").startswith("builtin_interfaces/Time stamp")
