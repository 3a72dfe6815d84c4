"""The compiled kernels (vps_centroid._kernels) give the numpy/OpenCV code's numbers to the last bit.

Their sums are sums of whole numbers (exact in any order) and their few float operations
are numpy's, in numpy's order, so equality is exact: no tolerance.
"""
import importlib
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path
from unittest import mock

import cv2
import numpy as np
import pytest

from vps_centroid import _kernels
from vps_centroid.sim.render import render_discs

ex = importlib.import_module("vps_centroid.extract")
ROOT = Path(__file__).resolve().parents[2]


def _fields(f):
    return (f.xy, f.area, f.bbox, f.mean_intensity, f.hollow, f.local_levels)


def _declined(*_args):
    return (False, None, None, None, None, None)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("estimator", ["binary", "weighted"])
def test_measure_kernel_equals_the_numpy_path(dtype, estimator):
    rng = np.random.default_rng(7)
    top = float(np.iinfo(dtype).max)
    ran = {True: 0, False: 0}
    real = _kernels.measure_level

    def spy(*args):
        out = real(*args)
        ran[bool(out[0])] += 1
        return out

    for trial in range(12):
        n = int(rng.integers(3, 30))
        r = float(rng.uniform(3, 18))
        # some circles close together (the kernel declines: numpy masks the neighbour out),
        # some at the border (windows clipped, of different sizes)
        xy = rng.uniform(r - 3, [640 - r + 3, 480 - r + 3], (n, 2))
        bright = trial % 3 != 2
        fg, bg = (0.85 * top, 0.12 * top) if bright else (0.1 * top, 0.8 * top)
        img = render_discs((480, 640), xy, r, foreground=fg, background=bg, dtype=np.float64)
        img = np.clip(np.rint(img + rng.normal(0, 0.01 * top, img.shape)), 0, top).astype(dtype)
        for thr in ("auto", 0.5 * (fg + bg) + 0.37):
            opts = ex.ExtractOptions(estimator=estimator, polarity="bright" if bright else "dark", threshold=thr,
                                     background="level", reject_border=bool(trial % 2))
            with mock.patch.object(_kernels, "measure_level", spy):
                a = ex.extract(img, opts)
            with mock.patch.object(_kernels, "measure_level", _declined):
                b = ex.extract(img, opts)
            assert len(a) == len(b) and a.rejected == b.rejected
            for u, v in zip(_fields(a), _fields(b)):
                assert np.array_equal(u, v, equal_nan=True)
    assert ran[True] >= 10 and ran[False] >= 1          # both paths were compared


def _own_levels_cv2(gray, box, t, bright):
    """The medians by cv2.erode / cv2.dilate / np.median (the code the kernel replaced)."""
    h, w = gray.shape
    x, y, bw, bh = (int(v) for v in box)
    pad = 6
    x0, y0, x1, y1 = max(x - pad, 0), max(y - pad, 0), min(x + bw + pad, w), min(y + bh + pad, h)
    sub = gray[y0:y1, x0:x1]
    past = ((sub >= t) if bright else (sub <= t)).astype(np.uint8)
    own = np.zeros(past.shape, np.uint8)
    own[y - y0:y - y0 + bh, x - x0:x - x0 + bw] = past[y - y0:y - y0 + bh, x - x0:x - x0 + bw]
    k3, k5 = np.ones((3, 3), np.uint8), np.ones((5, 5), np.uint8)
    inner = cv2.erode(own, k3)
    if inner.sum() < 3:
        inner = own
    others = cv2.dilate(((past > 0) & (own == 0)).view(np.uint8), k3)
    ring = (cv2.dilate(own, k5) == 0) & (others == 0)
    if ring.sum() < 8:
        return None
    return float(np.median(sub[ring])), float(np.median(sub[inner > 0]))


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_own_levels_kernel_equals_erode_dilate_and_median(dtype):
    rng = np.random.default_rng(1)
    scale = 1 if dtype == np.uint8 else 257
    checked = 0
    for trial in range(60):
        xy = rng.uniform(0, [120, 90], (int(rng.integers(1, 8)), 2))
        img = render_discs((90, 120), xy, float(rng.uniform(2, 12)), foreground=200, background=40, dtype=np.float64)
        img = np.clip(np.rint(img + rng.normal(0, 15, img.shape) + rng.uniform(-60, 60)), 0, 255) * scale
        img = img.astype(dtype)
        bright = trial % 3 != 0
        if not bright:
            img = (255 * scale - img).astype(dtype)
        t = float(rng.uniform(80, 160)) * scale
        contours, _ = cv2.findContours(((img >= t) if bright else (img <= t)).astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_NONE)
        for c in contours:
            box = np.array(cv2.boundingRect(c), np.int64)
            want = _own_levels_cv2(img, box, t, bright)
            plate, circle, ok = _kernels.own_levels(img, box, 6, math.ceil(t) if bright else math.floor(t), bright)
            assert ok == (want is not None)
            if want is not None:
                assert (plate, circle) == want
                checked += 1
    assert checked > 300


def test_outlines_equal_opencv_box_area_and_length():
    rng = np.random.default_rng(3)
    img = np.zeros((200, 300), np.uint8)
    for _ in range(40):
        cv2.ellipse(img, (int(rng.integers(10, 290)), int(rng.integers(10, 190))),
                    (int(rng.integers(1, 15)), int(rng.integers(1, 15))), float(rng.uniform(0, 180)), 0, 360, 255, -1)
    img[rng.random(img.shape) < 0.01] = 255                   # single pixels, spurs
    contours, _ = cv2.findContours(img, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    lens = np.array([len(c) for c in contours], np.int64)
    rects, areas, lengths = _kernels.outlines(np.concatenate(contours).reshape(-1, 2), lens)
    assert np.array_equal(rects, [cv2.boundingRect(c) for c in contours])
    assert np.array_equal(areas, [cv2.contourArea(c) for c in contours])
    assert np.array_equal(lengths, [cv2.arcLength(c, True) for c in contours])


def _run_kernels(pkg_parent: Path, env: dict) -> subprocess.CompletedProcess:
    code = ("import numpy as np\n"
            "from vps_centroid import _kernels\n"
            "r, a, l = _kernels.outlines(np.array([[0, 0], [2, 0], [2, 2], [0, 2]], np.int32), np.array([4]))\n"
            "assert r.tolist() == [[0, 0, 3, 3]] and a.tolist() == [4.0] and l.tolist() == [8.0], (r, a, l)\n"
            "print(_kernels.outlines._cache.__class__.__name__, _kernels.outlines._can_compile)\n")
    return subprocess.run([sys.executable, "-W", "error", "-c", code], cwd=pkg_parent, env=env,
                          capture_output=True, text=True, timeout=300)


def test_kernels_run_without_warnings_where_no_cache_can_be_written(tmp_path):
    """An install whose package folder and home cannot hold numba's cache (here: both paths
    are files, which defeats even root) still runs the kernels, compiled in memory, and no
    warning is raised (``-W error``, as pytest's filterwarnings = error)."""
    copy = tmp_path / "site"
    shutil.copytree(ROOT / "vps_centroid", copy / "vps_centroid",
                    ignore=shutil.ignore_patterns("__pycache__", "ros", "data"))
    (copy / "vps_centroid" / "__pycache__").write_text("not a folder\n")
    home = tmp_path / "home"
    home.write_text("not a folder\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(copy), HOME=str(home), XDG_CACHE_HOME=str(home), PYTHONDONTWRITEBYTECODE="1")
    out = _run_kernels(copy, env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[0] == "NullCache"               # compiled in memory: no cache at all
    assert out.stderr == ""
    # with NUMBA_CACHE_DIR the same install caches there
    cache = tmp_path / "numba_cache"
    env["NUMBA_CACHE_DIR"] = str(cache)
    out = _run_kernels(copy, env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[0] == "FunctionCache" and out.stderr == ""
    assert any(p.suffix == ".nbi" for p in cache.rglob("*"))
