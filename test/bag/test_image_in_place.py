"""The reader's in-place sensor_msgs/Image (its pixels a view into the chunk, not a copy)
reads every field as mcap-ros2-support does on the same bytes, for frame ids and encodings
of every length modulo 4 (CDR alignment), padded rows, big-endian flags and 16-bit
images; what it does not read (big-endian CDR, a cut message) goes to the library. The
chunk records are the mcap library's (``breakup_chunk``) with ``data`` as views."""
import struct

import numpy as np
import pytest

from vps_analysis.bag import BagWriter, image_msg, open_bag, typestore
from vps_analysis.bag.messages import header
from vps_analysis.bag.reader import _image_in_place, _split_records


def _image(h, w, encoding, step, big, frame_id, stamp_ns, rng):
    data = rng.integers(0, 256, h * step, dtype=np.uint8)
    return typestore().types["sensor_msgs/msg/Image"](header=header(stamp_ns, frame_id), height=h, width=w,
                                                      encoding=encoding, is_bigendian=big, step=step, data=data)


CASES = [(5, 7, "mono8", 7, 0, ""), (5, 7, "mono8", 9, 0, "c"), (3, 4, "mono16", 8, 0, "ca"),
         (3, 4, "mono16", 10, 1, "cam"), (2, 3, "rgb8", 9, 0, "came"), (4, 2, "bgr8", 8, 0, "camera_optical"),
         (1, 1, "8UC1", 1, 0, "ü"), (6, 5, "mono8", 5, 0, "x" * 255)]


@pytest.fixture(scope="module")
def varied(tmp_path_factory):
    rng = np.random.default_rng(3)
    p = tmp_path_factory.mktemp("inplace") / "varied.mcap"
    with BagWriter(p, chunk_size=1 << 10) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        for i, (h, w, enc, step, big, fid) in enumerate(CASES):
            bag.write("/camera/image_raw", 10**18 + i, _image(h, w, enc, step, big, fid, 10**18 + 7 * i, rng))
    return p


def test_in_place_image_reads_what_the_library_reads(varied):
    bag = open_bag(varied)
    n = 0
    for f, ch, raw in bag._raw(["/camera/image_raw"], None, None):
        assert isinstance(raw.data, memoryview)
        mine, lib = _image_in_place(raw.data), bag._decode(f, ch, raw, bytes(raw.data))
        assert mine is not None
        assert (mine.header.stamp.sec, mine.header.stamp.nanosec, mine.header.frame_id) == \
               (lib.header.stamp.sec, lib.header.stamp.nanosec, lib.header.frame_id)
        assert (mine.height, mine.width, mine.encoding, mine.step) == (lib.height, lib.width, lib.encoding, lib.step)
        assert mine.is_bigendian == bool(lib.is_bigendian)
        assert bytes(mine.data) == bytes(lib.data)
        assert mine.data.obj is raw.data.obj                       # a view of the chunk, not a copy
        n += 1
    assert n == len(CASES)


def test_frames_are_the_library_decoded_images(tmp_path):
    rng = np.random.default_rng(5)
    p = tmp_path / "gray.mcap"
    imgs = [rng.integers(0, 256, (6, 9), dtype=np.uint8) for _ in range(5)] + \
           [rng.integers(0, 65536, (4, 3), dtype=np.uint16) for _ in range(3)]
    with BagWriter(p, chunk_size=1 << 8) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        for i, g in enumerate(imgs):
            bag.write("/camera/image_raw", 10**18 + i, image_msg(g, 10**18 + 3 * i, frame_id=f"f{i}"))
    frames = list(open_bag(p).images())
    recs = list(open_bag(p).messages(["/camera/image_raw"]))      # decoded by mcap-ros2-support
    assert len(frames) == len(imgs) == len(recs)
    for fr, g, rec in zip(frames, imgs, recs):
        assert fr.image.dtype == g.dtype and np.array_equal(fr.image, g)
        assert fr.frame_id == rec.msg.header.frame_id and fr.log_time_ns == rec.log_time_ns
        assert fr.stamp_ns == rec.msg.header.stamp.sec * 10**9 + rec.msg.header.stamp.nanosec


def test_what_it_does_not_read_goes_to_the_library():
    cdr = bytes(typestore().serialize_cdr(image_msg(np.zeros((2, 2), np.uint8), 5), "sensor_msgs/msg/Image"))
    assert _image_in_place(cdr) is not None
    assert _image_in_place(b"\x00\x00" + cdr[2:]) is None          # big-endian CDR
    for cut in (3, 10, 20, len(cdr) - 1):                          # every cut message
        assert _image_in_place(cdr[:cut]) is None


def test_chunk_records_are_the_mcap_librarys(varied):
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    f = open_bag(varied)._files[0]
    fh = open(varied, "rb")  # noqa: SIM115 - closed below
    for ci in f.summary.chunk_indexes:
        fh.seek(ci.chunk_start_offset + 9)
        body = fh.read(ci.chunk_length - 9)
        start, end, usize, crc, clen = struct.unpack_from("<QQQII", body, 0)
        (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
        lib = breakup_chunk(Chunk(compression=body[32:32 + clen].decode(), data=body[40 + clen:40 + clen + dlen],
                                  message_start_time=start, message_end_time=end, uncompressed_crc=crc,
                                  uncompressed_size=usize), validate_crc=True)
        _, _, mine = f._chunk_records(fh, ci.chunk_start_offset, ci.chunk_length)
        assert len(mine) == len(lib) > 0
        for a, b in zip(mine, lib):
            assert type(a) is type(b)
            if isinstance(a, Message):
                assert (a.channel_id, a.sequence, a.log_time, a.publish_time, bytes(a.data)) == \
                       (b.channel_id, b.sequence, b.log_time, b.publish_time, b.data)
            else:
                assert a == b
    fh.close()


def test_a_record_past_the_chunk_end_is_refused():
    rec = struct.pack("<BQ", 5, 40) + bytes(22)                    # declares 40 bytes, holds 22
    with pytest.raises(ValueError, match="past its end"):
        _split_records(rec)


def test_the_chunk_crc_is_zlibs():
    import zlib

    from vps_analysis.bag import reader

    data = np.random.default_rng(0).integers(0, 256, 1 << 20, dtype=np.uint8).tobytes()
    for n in (0, 1, 7, 4096, 65537, len(data)):
        assert reader._crc32(data[:n]) == zlib.crc32(data[:n])
    assert reader._crc32(memoryview(data)[3:100_003]) == zlib.crc32(data[3:100_003])
