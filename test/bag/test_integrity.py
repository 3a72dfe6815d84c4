"""Corruption is never silent: chunk CRCs are checked, a damaged chunk is named by its
position and stops the reading (or is skipped and counted with salvage), crafted rosbag2
metadata cannot read outside the bag, and a complete unindexed file is not 'truncated'."""
import struct
import warnings

import numpy as np
import pytest
import yaml
from bag_samples import N_FRAMES, frame, write_sample

from vps_analysis.bag import BagWriter, DamagedChunkError, IntegrityWarning, camera_info_msg, image_msg, open_bag
from vps_analysis.cli import main
from vps_centroid.camera import CameraModel
from vps_centroid.errors import InvalidImageError, RecordingError


def _chunks(path):
    return sorted(open_bag(path)._files[0].summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def _flip(src, dst, pos, bit=2):
    data = bytearray(src.read_bytes())
    data[pos] ^= 1 << bit
    dst.write_bytes(bytes(data))
    return dst


def test_our_writer_stores_chunk_and_data_section_crcs(sample_bag):
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    with open(sample_bag, "rb") as f:
        recs = list(StreamReader(f, validate_crcs=True, emit_chunks=True).records)
    chunks = [r for r in recs if type(r).__name__ == "Chunk"]
    assert chunks and all(c.uncompressed_crc != 0 for c in chunks)
    assert [r.data_section_crc for r in recs if isinstance(r, DataEnd)][0] != 0
    assert open_bag(sample_bag).notes == []


def test_a_damaged_chunk_stops_reading_and_names_its_position(sample_bag, tmp_path):
    ci = _chunks(sample_bag)[2]
    bad = _flip(sample_bag, tmp_path / "bad.mcap", ci.chunk_start_offset + ci.chunk_length - 30)
    with pytest.raises(DamagedChunkError, match=rf"chunk 3 of {len(_chunks(sample_bag))} at byte "
                                                rf"{ci.chunk_start_offset}.*--salvage") as err:
        list(open_bag(bad).images())
    assert "\n" not in str(err.value)


def test_salvage_skips_the_chunk_and_says_how_much(sample_bag, tmp_path):
    ci = _chunks(sample_bag)[2]
    bad = _flip(sample_bag, tmp_path / "bad.mcap", ci.chunk_start_offset + ci.chunk_length - 30)
    lost = len(ci.message_index_offsets) and None
    with pytest.warns(IntegrityWarning, match="skipped"):
        bag = open_bag(bad, salvage=True)
        frames = list(bag.images())
    good = [f.image[0, 0] for f in open_bag(sample_bag).images()]
    (skip,) = bag.skipped
    n_lost = skip["messages"]["/camera/image_raw"]
    assert lost is None and n_lost > 0 and len(frames) == N_FRAMES - n_lost
    assert skip["chunk"] == 3 and skip["byte"] == ci.chunk_start_offset and skip["bytes"] == ci.chunk_length
    kept = [f.image[0, 0] for f in frames]
    assert kept == [g for g in good if g in kept]            # the others, unchanged and in order


def test_salvage_option_of_the_pose_command(sample_bag, tmp_path, capsys):
    ci = _chunks(sample_bag)[1]
    bad = _flip(sample_bag, tmp_path / "bad.mcap", ci.chunk_start_offset + 60)
    assert main(["pose", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ERROR:") and "damaged chunk 2" in err and "\n" not in err
    with warnings.catch_warnings():
        warnings.simplefilter("default")          # shown (one line) as a user sees it
        main(["pose", str(bad), "--salvage"])     # the ramp frames hold no target: exit 2, but past the chunk
    err = capsys.readouterr().err
    assert "NOTE:" in err and "skipped" in err and "damaged chunk 2" in err


def test_single_byte_flips_never_change_a_result_silently(tmp_path):
    src = write_sample(tmp_path / "s.mcap", chunk_size=20000)
    ref = [f.image.tobytes() for f in open_bag(src).images()]
    data = src.read_bytes()
    rng = np.random.default_rng(7)
    outcomes = {"same": 0, "error": 0}
    for _ in range(120):
        pos = int(rng.integers(8, len(data) - 8))
        bad = _flip(src, tmp_path / "f.mcap", pos, int(rng.integers(8)))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                got = [f.image.tobytes() for f in open_bag(bad).images()]
        except (RecordingError, InvalidImageError) as exc:
            assert "\n" not in str(exc)
            outcomes["error"] += 1
            continue
        assert got == ref, f"byte {pos} flipped: a different result without a word"
        outcomes["same"] += 1
    assert outcomes["error"] > 20                 # the chunks are most of the file


def test_recording_without_crcs_is_read_with_a_note(tmp_path):
    from mcap.writer import CompressionType, Writer

    from vps_analysis.bag import message_definition, typestore

    path = tmp_path / "nocrc.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, enable_crcs=False)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2msg", message_definition("sensor_msgs/msg/Image").encode())
        cid = w.register_channel("/camera/image_raw", "cdr", sid)
        for i in range(3):
            w.add_message(cid, log_time=i, publish_time=i, data=typestore().serialize_cdr(
                image_msg(frame(i), i, "cam"), "sensor_msgs/msg/Image"))
        w.finish()
    bag = open_bag(path)
    assert len(list(bag.images())) == 3
    assert len(bag.notes) == 1 and "no CRC" in bag.notes[0] and "cannot be detected" in bag.notes[0]


def test_complete_unindexed_file_is_not_reported_truncated(tmp_path):
    from mcap.writer import IndexType, Writer

    from vps_analysis.bag import message_definition, typestore

    path = tmp_path / "noindex.mcap"
    with open(path, "wb") as f:
        w = Writer(f, index_types=IndexType.NONE, use_summary_offsets=False, use_statistics=False,
                   repeat_channels=False, repeat_schemas=False)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2msg", message_definition("sensor_msgs/msg/Image").encode())
        cid = w.register_channel("/camera/image_raw", "cdr", sid)
        for i in range(4):
            w.add_message(cid, log_time=i, publish_time=i, data=typestore().serialize_cdr(
                image_msg(frame(i), i, "cam"), "sensor_msgs/msg/Image"))
        w.finish()
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # no TruncatedRecordingWarning
        bag = open_bag(path)
        assert not bag.truncated and len(list(bag.images())) == 4


def test_cut_inside_the_summary_keeps_every_message(sample_bag, tmp_path):
    data = sample_bag.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - 40])       # data section complete, summary cut
    bag = open_bag(cut)
    assert not bag.truncated and len(list(bag.images())) == N_FRAMES


def test_a_huge_declared_length_is_refused_not_read(sample_bag, tmp_path):
    ci = _chunks(sample_bag)[1]
    data = bytearray(sample_bag.read_bytes())
    data[ci.chunk_start_offset + 1: ci.chunk_start_offset + 9] = struct.pack("<Q", 1 << 60)
    bad = tmp_path / "huge.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(DamagedChunkError, match="chunk 2"):
        list(open_bag(bad).images())


def test_camera_info_on_the_image_channel_gives_our_error(tmp_path):
    path = tmp_path / "mixed.mcap"
    cam = CameraModel(64, 48, 80.0, 81.0, 31.5, 23.5)
    with BagWriter(path) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        raw = __import__("vps_analysis.bag", fromlist=["typestore"]).typestore().serialize_cdr(
            camera_info_msg(cam, 1, "cam"), "sensor_msgs/msg/CameraInfo")
        bag.write_raw("/camera/image_raw", 1, raw)
    with pytest.raises(InvalidImageError, match="another type") as err:
        list(open_bag(path).images())
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("meta", [
    ["a", "list"], "a string", 42, None,
    {"rosbag2_bagfile_information": "text"},
    {"rosbag2_bagfile_information": {"relative_file_paths": [1, 2]}},
    {"rosbag2_bagfile_information": {"relative_file_paths": "x.mcap"}},
    {"rosbag2_bagfile_information": {"storage_identifier": ["mcap"]}},
])
def test_malformed_rosbag2_metadata_is_one_line(tmp_path, sample_bag, meta):
    d = tmp_path / "bag"
    d.mkdir()
    (d / "bag_0.mcap").write_bytes(sample_bag.read_bytes())
    (d / "metadata.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(RecordingError) as err:
        open_bag(d)
    assert "\n" not in str(err.value) and len(str(err.value)) < 400
    assert main(["pose", str(d)]) == 2


@pytest.mark.parametrize("name", ["../../x.mcap", "../outside.mcap", "/etc/x.mcap", "sub/../../x.mcap",
                                  "link.mcap"])
def test_metadata_cannot_point_outside_the_bag(tmp_path, sample_bag, name):
    outside = tmp_path / "outside.mcap"
    outside.write_bytes(sample_bag.read_bytes())
    d = tmp_path / "a" / "bag"
    d.mkdir(parents=True)
    (tmp_path / "x.mcap").write_bytes(sample_bag.read_bytes())
    (d / "link.mcap").symlink_to(outside)
    (d / "metadata.yaml").write_text(yaml.safe_dump(
        {"rosbag2_bagfile_information": {"storage_identifier": "mcap", "relative_file_paths": [name]}}))
    with pytest.raises(RecordingError, match="outside the bag directory"):
        open_bag(d)


def test_report_and_gap_on_too_few_frames_are_clean_errors(tmp_path, capsys):
    from vps_centroid.sim.simulator import Simulator  # noqa: F401 - the simulate command needs it

    rec = tmp_path / "five.mcap"
    assert main(["simulate", "--preset", "ideal", "--frames", "5", "--seed", "1", "--out", str(rec)]) == 0
    capsys.readouterr()
    assert main(["report", str(rec), "--out", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("ERROR:") and "frame(s)" in err[-1]
    assert main(["gap", str(rec), "--replicas", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert "ERROR:" in err and "needs at least 16" in err and "Traceback" not in err
