"""open_bag streams images, camera_info and centroids; recovers truncated files; fails clearly."""
import warnings

import numpy as np
import pytest
from bag_samples import CAMERA, N_FRAMES, PERIOD_NS, T0_NS, frame, write_sample

from vps_analysis.bag import TruncatedRecordingWarning, open_bag
from vps_centroid.errors import RecordingError


def test_topics_and_counts_come_from_the_summary(sample_bag):
    reader = open_bag(sample_bag)
    assert reader.topics == {"/camera/image_raw": "sensor_msgs/msg/Image",
                             "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
                             "/centroids": "sensor_msgs/msg/PointCloud2"}
    assert reader.message_count == 3 * N_FRAMES and not reader.truncated


def test_images_round_trip_with_header_stamps(sample_bag):
    frames = list(open_bag(sample_bag).images())
    assert [f.stamp_ns for f in frames] == [T0_NS + i * PERIOD_NS for i in range(N_FRAMES)]
    for i in (0, 17, N_FRAMES - 1):
        np.testing.assert_array_equal(frames[i].image, frame(i))
    assert frames[0].frame_id == "cam" and frames[0].image.dtype == np.uint8


def test_camera_info_gives_back_the_camera_model(sample_bag):
    assert open_bag(sample_bag).camera_info() == CAMERA


def test_centroids_round_trip_per_message(sample_bag):
    clouds = list(open_bag(sample_bag).centroids("centroids"))  # relative name accepted
    assert len(clouds) == N_FRAMES
    assert clouds[9].stamp_ns == T0_NS + 9 * PERIOD_NS
    np.testing.assert_array_equal(clouds[9].xy, [[9.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(clouds[9].area, [5.0, 6.0])


def test_messages_filter_topics_and_keep_log_time_order(sample_bag):
    recs = list(open_bag(sample_bag).messages(["/camera/camera_info", "centroids"]))
    assert {r.topic for r in recs} == {"/camera/camera_info", "/centroids"}
    times = [r.log_time_ns for r in recs]
    assert len(recs) == 2 * N_FRAMES and times == sorted(times)


def test_a_copy_cut_at_60_percent_yields_its_first_frames_with_one_warning(sample_bag, tmp_path):
    data = sample_bag.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.6 * len(data))])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reader = open_bag(cut)
        frames = list(reader.images())
        clouds = list(reader.centroids())
    assert [str(w.message) for w in caught if w.category is TruncatedRecordingWarning] == [reader.stop_reason]
    assert len(caught) == 1
    assert "truncated" in reader.stop_reason and "stops at byte" in reader.stop_reason
    assert reader.truncated and reader.message_count is None
    assert 0.4 * N_FRAMES <= len(frames) < N_FRAMES
    for i, f in enumerate(frames):
        np.testing.assert_array_equal(f.image, frame(i))
    assert len(clouds) >= len(frames) - 1
    assert reader.camera_info() == CAMERA


def test_a_file_cut_inside_its_first_chunk_yields_nothing_but_still_opens(sample_bag, tmp_path):
    cut = tmp_path / "tiny.mcap"
    cut.write_bytes(sample_bag.read_bytes()[:200])
    with pytest.warns(TruncatedRecordingWarning, match="after 0 complete chunk"):
        reader = open_bag(cut)
    with pytest.raises(RecordingError, match="no sensor_msgs/msg/Image topic"):
        list(reader.images())


def test_rosbag2_directory_written_by_rosbags_is_read(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from vps_analysis.bag import image_msg

    ts = get_typestore(Stores.ROS2_JAZZY)
    bagdir = tmp_path / "rosbag2_dir"
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/camera/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        for i in range(5):
            writer.write(conn, 100 + i, ts.serialize_cdr(image_msg(frame(i), 100 + i), conn.msgtype))
    frames = list(open_bag(bagdir).images())
    assert [f.stamp_ns for f in frames] == [100, 101, 102, 103, 104]
    np.testing.assert_array_equal(frames[4].image, frame(4))


@pytest.mark.parametrize("make, match", [
    (lambda p: p / "missing.mcap", "does not exist"),
    (lambda p: (p / "notes.mcap").write_text("hello") and p / "notes.mcap", "not an MCAP file"),
    (lambda p: (p / "empty_dir").mkdir() or p / "empty_dir", "without .mcap files"),
])
def test_open_errors_are_one_line_reasons(tmp_path, make, match):
    with pytest.raises(RecordingError, match=match) as info:
        open_bag(make(tmp_path))
    assert "\n" not in str(info.value)


def test_asking_for_a_missing_or_ambiguous_topic_is_an_error(tmp_path, sample_bag):
    reader = open_bag(sample_bag)
    with pytest.raises(RecordingError, match="no topic 'pose'"):
        list(reader.messages(["pose"]))
    with pytest.raises(RecordingError, match="not sensor_msgs/msg/PointCloud2"):
        list(reader.centroids("/camera/image_raw"))
    from vps_analysis.bag import BagWriter, image_msg

    with BagWriter(tmp_path / "two.mcap") as bag:
        for t in ("/left/image", "/right/image"):
            bag.add_topic(t, "sensor_msgs/msg/Image")
            bag.write(t, 1, image_msg(frame(0), 1))
    with pytest.raises(RecordingError, match="several sensor_msgs/msg/Image topics"):
        list(open_bag(tmp_path / "two.mcap").images())
    assert len(list(open_bag(tmp_path / "two.mcap").images("right/image"))) == 1


def test_a_bad_image_in_the_file_is_reported_by_the_image_validator(tmp_path):
    from vps_analysis.bag import BagWriter, image_msg
    from vps_centroid.errors import InvalidImageError

    msg = image_msg(frame(0), 1)
    msg.encoding = "yuv422"
    with BagWriter(tmp_path / "bad.mcap") as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        bag.write("/camera/image_raw", 1, msg)
    with pytest.raises(InvalidImageError, match="unknown encoding 'yuv422'"):
        list(open_bag(tmp_path / "bad.mcap").images())


def test_directory_of_a_single_file_recording(tmp_path):
    (tmp_path / "d").mkdir()
    write_sample(tmp_path / "d" / "x.mcap", n=3)
    assert len(list(open_bag(tmp_path / "d").images())) == 3
