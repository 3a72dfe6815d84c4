"""Seeded adversarial inputs for the robustness tests and ``bench/bench_fuzz.py``: images
that are not the target (random discs, noise) and malformed image buffers.

Every generator takes an explicit ``numpy.random.Generator``; the same seed gives the
same input, so every fuzz outcome can be replayed.
"""
from __future__ import annotations

import cv2
import numpy as np

from .render import render_discs

__all__ = ["random_discs_image", "noise_image", "garbage_image_fields"]


def random_discs_image(rng: np.random.Generator, shape=(480, 640)) -> np.ndarray:
    """4-60 bright discs at random places, of one random radius or each its own (4-25 px),
    random levels: what a chance lattice is made of."""
    h, w = shape
    n = int(rng.integers(4, 60))
    r = rng.uniform(4, 25) if rng.random() < 0.5 else rng.uniform(4, 25, n)
    xy = rng.uniform([30, 30], [w - 30, h - 30], (n, 2))
    return render_discs((h, w), xy, r, foreground=rng.uniform(150, 255), background=rng.uniform(0, 60))


def noise_image(rng: np.random.Generator, shape=(480, 640)) -> np.ndarray:
    """Uniform white noise, or Gaussian noise blurred by 1-6 px (blobby), stretched to 0-255."""
    h, w = shape
    if rng.random() < 1 / 3:
        return rng.integers(0, 256, (h, w), dtype=np.uint8)
    img = cv2.GaussianBlur(rng.normal(128, 60, (h, w)).astype(np.float32), (0, 0), float(rng.uniform(1, 6)))
    img = (img - img.min()) / (float(np.ptp(img)) + 1e-9) * 255
    return img.astype(np.uint8)


def garbage_image_fields(rng: np.random.Generator, *, max_side: int = 8000) -> dict:
    """Fields of a sensor_msgs/Image that is wrong in one random way: size, step,
    encoding, endianness, data length or content (a dict: width, height, encoding, step,
    is_bigendian, data bytes)."""
    kinds = ("huge", "zero", "short_data", "long_data", "bad_step", "encoding", "bigendian", "noise",
             "flat", "checker", "one_px", "stripe")
    kind = kinds[int(rng.integers(len(kinds)))]
    w, h = int(rng.integers(1, 1280)), int(rng.integers(1, 960))
    enc = str(rng.choice(["mono8", "mono16", "rgb8", "bgr8"]))
    bpp = {"mono8": 1, "mono16": 2, "rgb8": 3, "bgr8": 3}[enc]
    step = w * bpp
    data = None
    if kind == "huge":
        w, h = int(rng.integers(4000, max_side)), int(rng.integers(3000, max_side))
        step = w * bpp
        data = b""
    elif kind == "zero":
        w, h = (0, h) if rng.random() < 0.5 else (w, 0)
        step = w * bpp
        data = b""
    elif kind == "short_data":
        data = rng.integers(0, 256, max(0, step * h - int(rng.integers(1, step * h + 1))), dtype=np.uint8).tobytes()
    elif kind == "long_data":
        data = rng.integers(0, 256, step * h + int(rng.integers(1, 5000)), dtype=np.uint8).tobytes()
    elif kind == "bad_step":
        step = int(rng.integers(0, max(step, 1)))
    elif kind == "encoding":
        enc = str(rng.choice(["yuv422", "plumb_bob", "", "32FC1", "mono8\x00", "bayer_rggb8", "🙂"]))
    elif kind == "bigendian":
        enc = "mono16"
        step = w * 2
    elif kind == "one_px":
        w = h = 1
        step = bpp
    if data is None:
        if kind == "flat":
            data = bytes([int(rng.integers(256))]) * (step * h)
        elif kind == "checker" and enc == "mono8":
            img = ((np.add.outer(np.arange(h), np.arange(w)) % 2) * 255).astype(np.uint8)
            data = img.tobytes()
        elif kind == "stripe" and enc == "mono8":
            img = np.zeros((h, w), np.uint8)
            img[:, ::2] = 255
            data = img.tobytes()
        else:
            data = rng.integers(0, 256, step * h, dtype=np.uint8).tobytes()
    return {"kind": kind, "width": w, "height": h, "encoding": enc, "step": step,
            "is_bigendian": int(kind == "bigendian" or rng.random() < 0.05), "data": data}
