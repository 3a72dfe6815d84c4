"""Images in, validated: one place that turns what users and ROS hand us into a 2-D array.

Convention used everywhere in the package: pixel (x, y) with x the column and y the row,
origin at the *centre* of the top-left pixel, so pixel (i, j) covers
[j - 0.5, j + 0.5] x [i - 0.5, i + 0.5].
"""
from __future__ import annotations

import numpy as np

from .errors import InvalidImageError

__all__ = ["to_gray", "image_from_buffer", "ENCODINGS"]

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
    # ITU-R BT.601 luma, as cv2.cvtColor does, without caring which OpenCV is installed.
    weights = (0.299, 0.587, 0.114) if encoding == "rgb8" else (0.114, 0.587, 0.299)
    gray = image[..., 0] * weights[0] + image[..., 1] * weights[1] + image[..., 2] * weights[2]
    return np.clip(np.rint(gray), 0, 255).astype(np.uint8)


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
        return _gray_from_colour(arr.astype(np.float32), enc)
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
