"""Target and image files people (and attackers) hand us: every refusal is one line, made
before anything blocks, grows without bound or decodes a bomb."""
import os
import struct
import time
import zlib

import numpy as np
import pytest

from vps_centroid.errors import InvalidImageError, TargetError
from vps_centroid.image import read_image_file
from vps_centroid.target import load_target

GOOD = "rows: 6\ncols: 6\npitch: 0.025\nradius: 0.0094\n"
LAUGHS = ("a: &a [x, x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
          "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
          "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]\nf: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]\n"
          "g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f, *f]\nh: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g, *g]\n"
          "i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h, *h]\n"
          "rows: *i\ncols: 6\npitch: 0.025\nradius: 0.0094\n")


def _refused(path, match):
    t = time.monotonic()
    with pytest.raises(TargetError, match=match) as err:
        load_target(path)
    assert time.monotonic() - t < 5.0
    msg = str(err.value)
    assert "\n" not in msg and len(msg) < 400, msg
    return msg


@pytest.mark.parametrize("text, match", [
    (LAUGHS, "aliases expand"),
    ("rows: 100000\ncols: 6\npitch: 0.025\nradius: 0.0094\n", r"rows must be a whole number in \[1, 1000\]"),
    ("rows: 200\ncols: 200\npitch: 0.025\nradius: 0.0094\n", "40000 circles"),
    ("rows: 100000000000000000000000000\ncols: 6\npitch: 0.025\nradius: 0.0094\n", "rows must be"),
    ("rows: 1e26\ncols: 6\npitch: 0.025\nradius: 0.0094\n", "rows must be"),
    ("rows: 1.0e+26\ncols: 6\npitch: 0.025\nradius: 0.0094\n", "rows must be"),
    ("rows: 6\ncols: 6\npitch: 1.0e+308\nradius: 0.0094\n", "pitch must be a length"),
    ("rows: 6\ncols: 6\npitch: .nan\nradius: 0.0094\n", "pitch must be a length"),
    ("rows: !!python/object/apply:os.system [ls]\ncols: 6\npitch: 0.02\nradius: 0.005\n", "not valid YAML"),
    ("rows: !custom 6\ncols: 6\npitch: 0.02\nradius: 0.005\n", "not valid YAML"),
    ("a: &a [*a]\n", "recursive alias"),
    ("[" * 5000 + "]" * 5000, "nested too deeply|not valid YAML|expected a mapping"),
    ("rows: [6\n", "not valid YAML.*line"),
    ("- 1\n- 2\n", "expected a mapping"),
    ("just text\n", "expected a mapping"),
    ("rows: [1, 2, 3]\ncols: 6\npitch: 0.02\nradius: 0.005\n", "a list of 3"),
])
def test_bad_yaml_is_refused_at_load_time(tmp_path, text, match):
    p = tmp_path / "t.yaml"
    p.write_text(text)
    _refused(p, match)


def test_encodings(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_bytes(GOOD.encode("utf-16"))
    _refused(p, "UTF-16 text: save it as UTF-8")
    p.write_bytes(GOOD.encode("utf-16-le"))
    _refused(p, "UTF-16/32 or binary")
    p.write_bytes(b"rows: 6\ncols: \xff\n")
    _refused(p, "not UTF-8 text")
    p.write_bytes(("\ufeff" + GOOD).encode("utf-8"))
    assert load_target(p).rows == 6                    # a UTF-8 BOM is fine


def test_fifo_devices_directories_links_never_block(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    _refused(fifo, "FIFO")
    _refused("/dev/zero", "character device")
    _refused(tmp_path, "directory")
    _refused(tmp_path / "missing.yaml", "does not exist")
    (tmp_path / "dangling.yaml").symlink_to(tmp_path / "nowhere")
    _refused(tmp_path / "dangling.yaml", "broken symbolic link")
    good = tmp_path / "good.yaml"
    good.write_text(GOOD)
    (tmp_path / "link.yaml").symlink_to(good)
    assert load_target(tmp_path / "link.yaml").cols == 6
    (tmp_path / "empty.yaml").write_text("")
    _refused(tmp_path / "empty.yaml", "empty")
    big = tmp_path / "big.yaml"
    big.write_text(GOOD + "#" * (2 << 20))
    _refused(big, "bytes, more than")


def _png_header(w, h):
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    chunk = struct.pack(">I", 13) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk


def test_image_bombs_are_refused_from_the_header(tmp_path):
    p = tmp_path / "bomb.png"
    p.write_bytes(_png_header(1_000_000, 1_000_000) + b"\0" * 100)
    with pytest.raises(InvalidImageError, match="claims 1000000 x 1000000.*decompression bomb"):
        read_image_file(p)
    # a 50000 x 50000 PNG whose first 2000 rows are there (the whole bomb is in the bench)
    comp = zlib.compressobj(9)
    row = b"\0" * 50001
    idat = b"".join(comp.compress(row) for _ in range(2000)) + comp.flush()
    body = _png_header(50000, 50000) + struct.pack(">I", len(idat)) + b"IDAT" + idat + \
        struct.pack(">I", zlib.crc32(b"IDAT" + idat)) + struct.pack(">I", 0) + b"IEND" + \
        struct.pack(">I", zlib.crc32(b"IEND"))
    p.write_bytes(body)
    with pytest.raises(InvalidImageError, match="50000 x 50000"):
        read_image_file(p)


def test_bad_image_files_are_one_line(tmp_path):
    import cv2

    cases = {}
    (tmp_path / "zero.png").write_bytes(b"")
    cases["zero.png"] = "empty"
    cases["."] = "directory"
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    cases["junk.png"] = "cannot read"
    os.mkfifo(tmp_path / "fifo.png")
    cases["fifo.png"] = "FIFO"
    pages = [np.full((8, 8), v, np.uint8) for v in (10, 200)]
    assert cv2.imwritemulti(str(tmp_path / "multi.tiff"), pages)
    cases["multi.tiff"] = "TIFF of 2 pages"
    for name, match in cases.items():
        with pytest.raises(InvalidImageError, match=match) as err:
            read_image_file(tmp_path / name)
        assert "\n" not in str(err.value)
    with pytest.raises(InvalidImageError, match="character device"):
        read_image_file("/dev/zero")
    img = np.arange(64, dtype=np.uint8).reshape(8, 8)
    cv2.imwrite(str(tmp_path / "ok.png"), img)
    (tmp_path / "link.png").symlink_to(tmp_path / "ok.png")
    np.testing.assert_array_equal(read_image_file(tmp_path / "link.png"), img)
    cv2.imwrite(str(tmp_path / "one.tiff"), img)
    np.testing.assert_array_equal(read_image_file(tmp_path / "one.tiff"), img)
