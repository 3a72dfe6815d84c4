"""Images in, validated: one place that turns what users and ROS hand us into a 2-D array.

Convention used everywhere in the package: pixel (x, y) with x the column and y the row,
origin at the *centre* of the top-left pixel, so pixel (i, j) covers
[j - 0.5, j + 0.5] x [i - 0.5, i + 0.5].
"""
from __future__ import annotations

import numpy as np

from .errors import InvalidImageError

__all__ = ["to_gray", "image_from_buffer", "ENCODINGS", "read_image_file", "image_header_size", "MAX_IMAGE_PIXELS",
           "MAX_IMAGE_FILE_BYTES"]

#: encoding -> (channels, dtype) accepted from sensor_msgs/Image.
ENCODINGS = {
    "mono8": (1, np.uint8),
    "mono16": (1, np.uint16),
    "8UC1": (1, np.uint8),
    "16UC1": (1, np.uint16),
    "rgb8": (3, np.uint8),
    "bgr8": (3, np.uint8),
}


def _gray_from_colour(image: np.ndarray, encoding: str) -> np.ndarray:
    # ITU-R BT.601 luma, as cv2.cvtColor does, without caring which OpenCV is installed:
    # rint(c0 w0 + c1 w1 + c2 w2) in float32, channel by channel (contiguous planes; the same
    # float32 operations in the same order as on the interleaved image: equal for all 2^24 colours)
    weights = (0.299, 0.587, 0.114) if encoding == "rgb8" else (0.114, 0.587, 0.299)
    gray = None
    for k, wk in enumerate(weights):
        plane = image[..., k].astype(np.float32)
        plane *= np.float32(wk)
        if gray is None:
            gray = plane
        else:
            gray += plane
    np.rint(gray, out=gray)
    return np.clip(gray, 0, 255, out=gray).astype(np.uint8)


def to_gray(image, *, encoding: str | None = None) -> np.ndarray:
    """Validate an image and return it as a 2-D uint8 or uint16 array.

    Parameters
    ----------
    image : (H, W) uint8/uint16, or (H, W, 3) uint8
        A gray image, or a colour one (``encoding`` ``rgb8`` or ``bgr8``; ``bgr8``, as
        OpenCV reads files, when not given).
    encoding : str, optional
        ``mono8``, ``mono16``, ``rgb8`` or ``bgr8``.

    Raises
    ------
    InvalidImageError
        Naming what is wrong: not an array, empty, wrong number of dimensions, wrong
        dtype, NaN values.
    """
    if image is None:
        raise InvalidImageError("image is None")
    arr = np.asarray(image)
    if arr.dtype == object:
        raise InvalidImageError("image is not a numeric array")
    if arr.size == 0:
        raise InvalidImageError(f"image is empty (shape {arr.shape})")
    if np.issubdtype(arr.dtype, np.floating):
        if np.isnan(arr).any():
            raise InvalidImageError("image contains NaN values (and float images are not supported)")
        raise InvalidImageError(f"image dtype {arr.dtype} not supported: expected uint8 or uint16")
    if arr.dtype not in (np.uint8, np.uint16):
        raise InvalidImageError(f"image dtype {arr.dtype} not supported: expected uint8 or uint16")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim == 3:
        if arr.shape[2] != 3 or arr.dtype != np.uint8:
            raise InvalidImageError(
                f"colour image must be (H, W, 3) uint8, got shape {arr.shape} dtype {arr.dtype}")
        enc = encoding or "bgr8"
        if enc not in ("rgb8", "bgr8"):
            raise InvalidImageError(f"3-channel image with encoding {enc!r}: expected rgb8 or bgr8")
        return _gray_from_colour(arr, enc)
    if arr.ndim != 2:
        raise InvalidImageError(f"image must be 2-D (H, W) or (H, W, 3), got shape {arr.shape}")
    if encoding in ("rgb8", "bgr8"):
        raise InvalidImageError(f"encoding {encoding!r} needs 3 channels, got shape {arr.shape}")
    return arr


def image_from_buffer(data, *, width: int, height: int, encoding: str, step: int | None = None,
                      is_bigendian: bool = False) -> np.ndarray:
    """Turn a raw buffer (sensor_msgs/Image layout) into a 2-D gray array, without copying
    more than needed.

    Raises
    ------
    InvalidImageError
        Unknown encoding, zero size, a step shorter than a row, or a buffer shorter than
        ``step * height``.
    """
    if encoding not in ENCODINGS:
        raise InvalidImageError(f"unknown encoding {encoding!r}: expected one of {sorted(ENCODINGS)}")
    channels, dtype = ENCODINGS[encoding]
    if width <= 0 or height <= 0:
        raise InvalidImageError(f"image size {width}x{height} is empty")
    itemsize = np.dtype(dtype).itemsize
    row_bytes = width * channels * itemsize
    step = row_bytes if not step else int(step)
    if step < row_bytes:
        raise InvalidImageError(f"step {step} shorter than a row of {width} px {encoding} ({row_bytes} bytes)")
    buf = memoryview(data).cast("B") if not isinstance(data, np.ndarray) else data.reshape(-1).view(np.uint8)
    need = step * height
    if len(buf) < need:
        raise InvalidImageError(
            f"buffer of {len(buf)} bytes too short for {width}x{height} {encoding} with step {step} ({need} bytes)")
    rows = np.frombuffer(buf, dtype=np.uint8, count=need).reshape(height, step)[:, :row_bytes]
    arr = rows.view(np.dtype(dtype).newbyteorder(">" if is_bigendian else "<") if itemsize > 1 else dtype)
    arr = arr.reshape(height, width, channels) if channels > 1 else arr.reshape(height, width)
    if itemsize > 1 and is_bigendian:
        arr = arr.astype(dtype)
    return to_gray(arr, encoding=encoding if channels == 3 else None)


# ---- image files -------------------------------------------------------------------
#: largest image file read (bytes) and largest image decoded (width x height, pixels):
#: 40 Mpx is above any camera the package is for (8K is 33 Mpx); a PNG that claims more
#: is refused from its header, before any pixel is decoded
MAX_IMAGE_FILE_BYTES = 1 << 29
MAX_IMAGE_PIXELS = 40_000_000


def _tiff_info(data: bytes):
    """(width, height, pages) from a TIFF header; None when it cannot be parsed."""
    import struct

    if data[:4] not in (b"II*\x00", b"MM\x00*"):
        return None
    e = "<" if data[:2] == b"II" else ">"
    try:
        off = struct.unpack_from(e + "I", data, 4)[0]
        width = height = None
        pages = 0
        seen = set()
        while off and off not in seen and pages < 10_000:
            seen.add(off)
            n = struct.unpack_from(e + "H", data, off)[0]
            for k in range(n):
                tag, typ, _count, val = struct.unpack_from(e + "HHI4s", data, off + 2 + 12 * k)
                if pages == 0 and tag in (256, 257):
                    v = struct.unpack_from(e + ("H" if typ == 3 else "I"), val)[0]
                    width, height = (v, height) if tag == 256 else (width, v)
            pages += 1
            off = struct.unpack_from(e + "I", data, off + 2 + 12 * n)[0]
        return width, height, pages
    except struct.error:
        return None


def image_header_size(data: bytes):
    """(width, height, pages) claimed by a PNG, JPEG, TIFF or BMP header, read without
    decoding; None for other formats (OpenCV's own pixel limit then applies)."""
    import struct

    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        w, h = struct.unpack(">II", data[16:24])
        return w, h, 1
    if data[:2] == b"\xff\xd8":
        pos = 2
        while pos + 4 <= len(data):
            if data[pos] != 0xFF:
                return None
            marker = data[pos + 1]
            if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                pos += 2
                continue
            seg = struct.unpack(">H", data[pos + 2:pos + 4])[0]
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC) and pos + 9 <= len(data):
                h, w = struct.unpack(">HH", data[pos + 5:pos + 9])
                return w, h, 1
            pos += 2 + seg
        return None
    if data[:2] == b"BM" and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h), 1
    return _tiff_info(data)


def read_image_file(path, *, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """Read an image file (PNG, JPEG, TIFF, BMP, PGM, ... as OpenCV reads them) safely.

    A directory, FIFO, device, broken link, empty file or one over
    :data:`MAX_IMAGE_FILE_BYTES` is refused before it is opened; the size its header
    claims is checked before decoding (decompression bombs: a 1 kB PNG can claim
    1e6 x 1e6 pixels); a multi-page TIFF is refused (one image per file). Returns the
    array as ``cv2.IMREAD_UNCHANGED`` gives it, with an alpha channel dropped.

    Raises
    ------
    InvalidImageError
        One line naming the file and the fault.
    """
    import cv2

    from .safeio import read_bytes

    data = read_bytes(path, "image file", InvalidImageError, max_bytes=MAX_IMAGE_FILE_BYTES)
    name = f"image file {str(path)!r}"
    info = image_header_size(data)
    if info is not None:
        w, h, pages = info
        if w is not None and h is not None:
            if w <= 0 or h <= 0:
                raise InvalidImageError(f"{name} claims an empty image ({w} x {h})")
            if w * h > max_pixels:
                raise InvalidImageError(f"{name} claims {w} x {h} = {w * h:.3g} pixels, more than the "
                                        f"{max_pixels:.3g} read (a decompression bomb?)")
        if pages > 1:
            raise InvalidImageError(f"{name} is a TIFF of {pages} pages: give one image per file")
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
        raise InvalidImageError(f"cannot decode {name}: OpenCV refused it ({lines[-1][:120] if lines else exc})"
                                ) from None
    if img is None:
        raise InvalidImageError(f"cannot read {name} as an image: not a format OpenCV reads, or damaged")
    if img.size and img.shape[0] * img.shape[1] > max_pixels:
        raise InvalidImageError(f"{name} is {img.shape[1]} x {img.shape[0]} pixels, more than {max_pixels:.3g}")
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    return img


# ---- compressed images (sensor_msgs/CompressedImage) --------------------------------------
#: the formats of sensor_msgs/CompressedImage the package decodes (image_transport's
#: ``compressed`` plugin writes e.g. ``mono8; jpeg compressed mono8``; plain ``jpeg``/``png``
#: are what most drivers write)
COMPRESSED_FORMATS = ("jpeg", "png")


def image_from_compressed(data, fmt: str = "", *, max_pixels: int = MAX_IMAGE_PIXELS) -> np.ndarray:
    """A ``sensor_msgs/CompressedImage`` payload (JPEG or PNG) -> 2-D gray uint8/uint16,
    decoded by OpenCV (``cv2.imdecode``, unchanged depth; colour to luma as for bgr8).

    The size the header claims is checked before decoding (as for image files).

    Raises
    ------
    InvalidImageError
        Empty data, a format other than JPEG/PNG, a damaged stream, or too many pixels.
    """
    import cv2

    buf = np.frombuffer(memoryview(data).cast("B") if not isinstance(data, np.ndarray) else data, np.uint8)
    if buf.size == 0:
        raise InvalidImageError("empty compressed image (no data)")
    f = str(fmt).lower()
    head = bytes(buf[:8])
    kind = "png" if head == b"\x89PNG\r\n\x1a\n" else "jpeg" if head[:2] == b"\xff\xd8" else ""
    if not kind:
        raise InvalidImageError(f"compressed image of format {str(fmt)[:60]!r} is neither JPEG nor PNG "
                                f"(its first bytes {head[:4].hex()})")
    if f and "jpeg" not in f and "jpg" not in f and "png" not in f:
        raise InvalidImageError(f"compressed image format {str(fmt)[:60]!r}: the package decodes {COMPRESSED_FORMATS}")
    info = image_header_size(bytes(buf[:65536]))
    if info is not None and info[0] is not None and info[1] is not None and info[0] * info[1] > max_pixels:
        raise InvalidImageError(f"compressed image claims {info[0]} x {info[1]} pixels, more than {max_pixels:.3g}")
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
        raise InvalidImageError(f"cannot decode the {kind} image: OpenCV refused it ({lines[-1][:120] if lines else exc})"
                                ) from None
    if img is None or img.size == 0:
        raise InvalidImageError(f"cannot decode the {kind} image: damaged or truncated")
    if img.ndim == 3:
        img = img[..., :3] if img.shape[2] >= 3 else img[..., 0]
    if img.ndim == 3 and img.dtype != np.uint8:
        raise InvalidImageError(f"a {img.dtype} colour {kind} image: the package reads 16-bit images as mono only")
    return to_gray(img, encoding="bgr8" if img.ndim == 3 else None)
