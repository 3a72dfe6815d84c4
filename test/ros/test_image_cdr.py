"""convert.image_msg_from_cdr (centroid_node's raw image subscription) against rclpy's own
deserialize_message: the same fields and pixels on every encoding the node accepts, and
malformed bytes rejected with InvalidImageError, never another exception."""
import random

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from vps_centroid.errors import InvalidImageError  # noqa: E402
from vps_centroid.image import ENCODINGS  # noqa: E402
from vps_centroid.ros import convert  # noqa: E402


def _image(encoding, h, w, frame_id, pad=0, bigendian=False, seed=0):
    channels, dtype = ENCODINGS[encoding]
    itemsize = np.dtype(dtype).itemsize
    step = w * channels * itemsize + pad
    rng = np.random.default_rng(seed)
    msg = Image(height=h, width=w, encoding=encoding, is_bigendian=bigendian, step=step)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000 + seed, 123_456_789 + seed
    msg.header.frame_id = frame_id
    msg.data = rng.integers(0, 256, step * h, dtype=np.uint8).tobytes()
    return msg


def _same(ours, ref):
    assert convert.stamp_ns(ours) == convert.stamp_ns(ref)
    assert ours.header.frame_id == ref.header.frame_id
    assert (ours.height, ours.width, ours.encoding, ours.is_bigendian, ours.step) == \
        (ref.height, ref.width, ref.encoding, ref.is_bigendian, ref.step)
    assert bytes(ours.data) == bytes(ref.data)


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
def test_every_encoding_reads_like_deserialize_message(encoding):
    for k, (h, w, frame_id, pad, big) in enumerate([(3, 5, "", 0, False), (4, 7, "c", 1, False),
                                                   (5, 3, "ca", 3, True), (2, 9, "cam", 0, True),
                                                   (6, 6, "camera_optical_frame", 2, False),
                                                   (1, 1, "ü", 0, False)]):
        msg = _image(encoding, h, w, frame_id, pad, big, seed=k)
        raw = serialize_message(msg)
        ours = convert.image_msg_from_cdr(raw)
        ref = deserialize_message(raw, Image)
        _same(ours, ref)
        np.testing.assert_array_equal(convert.gray_from_image_msg(ours), convert.gray_from_image_msg(ref))
        # the pixels are a view of the message's bytes, not a copy
        assert isinstance(ours.data, memoryview) and ours.data.obj is raw


def test_every_truncation_is_rejected_with_a_reason():
    raw = serialize_message(_image("mono8", 4, 6, "camera"))
    for n in range(len(raw)):
        with pytest.raises(InvalidImageError, match="malformed serialized Image"):
            convert.image_msg_from_cdr(raw[:n])


def test_corrupted_bytes_are_rejected_or_read_as_rclpy_reads_them():
    rng = random.Random(7)
    base = [serialize_message(_image(e, 3, 4, f, seed=i)) for i, (e, f) in
            enumerate([("mono8", "camera"), ("rgb8", ""), ("mono16", "ab"), ("bgr8", "abc")])]
    rejected = read = 0
    for _ in range(1500):
        raw = bytearray(rng.choice(base))
        for _ in range(rng.randint(1, 4)):
            raw[rng.randrange(len(raw))] = rng.getrandbits(8)
        raw = bytes(raw)
        try:
            ours = convert.image_msg_from_cdr(raw)
        except InvalidImageError:
            rejected += 1
            continue
        read += 1
        if raw[:2] != b"\x00\x01":
            continue                       # big-endian: read by rclpy itself
        try:
            ref = deserialize_message(raw, Image)
        except Exception:                  # noqa: BLE001 - rclpy refuses some that we read (a longer data)
            continue
        _same(ours, ref)
    assert rejected > 100 and read > 100, (rejected, read)


@pytest.mark.parametrize("blob", [b"", b"\x00", b"\x00\x01\x00", b"\x00\x03\x00\x00" + bytes(40),
                                  b"\x00\x01\x00\x00" + b"\xff" * 60, b"\x00\x00\x00\x00" + b"\xff" * 60])
def test_garbage_is_rejected(blob):
    with pytest.raises(InvalidImageError, match="malformed serialized Image"):
        convert.image_msg_from_cdr(blob)
