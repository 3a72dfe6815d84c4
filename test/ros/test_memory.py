"""The node's allocator settings (vps_centroid/ros/memory.py): glibc's mmap threshold fixed
above the camera's frame, so larger temporaries are mapped and given back on free."""
import ctypes
import ctypes.util

import numpy as np
import pytest

from vps_centroid.ros import memory


class _MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                "fsmblks", "uordblks", "fordblks", "keepcost")]


def _mallinfo():
    try:
        f = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallinfo2
    except (OSError, AttributeError):
        pytest.skip("not glibc >= 2.33")
    f.restype = _MallInfo2
    return f()


def test_threshold_for_frame():
    assert memory.threshold_for_frame(0) == 4 << 20
    assert memory.threshold_for_frame(640 * 480) == 4 << 20                 # VGA mono8: the floor
    assert memory.threshold_for_frame(1920 * 1080 * 2) == int(1.25 * 1920 * 1080 * 2)   # 1080p mono16
    assert memory.threshold_for_frame(10 ** 9) == 32 << 20                  # glibc's bound


def test_blocks_above_the_threshold_are_mapped_and_frames_are_not():
    t = memory.fix_mmap_threshold(1920 * 1080)
    if t == 0:
        pytest.skip("not glibc")
    assert t == memory.threshold_for_frame(1920 * 1080)
    assert memory.fix_mmap_threshold(0) == t                                # never lowered
    base = _mallinfo().hblkhd
    frame = np.empty(1920 * 1080, np.uint8)                                 # a 1080p frame: heap
    assert _mallinfo().hblkhd - base < frame.nbytes
    # a large temporary: mapped. Larger than all the heap's free space: glibc serves a request
    # from a free heap block that fits before it maps (earlier tests leave such blocks)
    big = np.empty(max(2 * t, _mallinfo().fordblks + t), np.uint8)
    assert _mallinfo().hblkhd - base >= big.nbytes
    del big
    assert _mallinfo().hblkhd - base < t                                    # and given back on free
    del frame


_FAULTS_SCRIPT = """
import resource, sys
import numpy as np
from vps_centroid.ros import memory

def faults_per_frame(frames=30):
    np.ones(1920 * 1080, np.uint8)                 # the first one may fault its pages in
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(frames):
        np.ones(1920 * 1080, np.uint8)             # a 1080p frame's buffer, written, then freed
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / frames

if memory.fix_mmap_threshold(1920 * 1080) == 0:
    print("skip"); sys.exit()
kept = faults_per_frame()
memory._c_library()[1](memory.M_TRIM_THRESHOLD, 128 * 1024)    # glibc's default: the defect
print(kept, faults_per_frame())
"""


def test_a_freed_frame_stays_on_the_heap_and_the_next_one_does_not_fault_its_pages_in():
    """With the mmap threshold fixed, glibc's trim threshold is its 128 KiB default unless set:
    each freed frame at the heap's top was given back and the next one faulted its 2 MB in
    again (512 faults of 4 KiB pages: 1.4 ms per 1080p message taken, measured). In a fresh
    interpreter, so that the frame is at the heap's top (earlier tests leave free blocks inside)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _FAULTS_SCRIPT], capture_output=True, text=True, timeout=120,
                         check=True).stdout.split()
    if out == ["skip"]:
        pytest.skip("not glibc")
    kept, given_back = (float(v) for v in out)
    pages = 1920 * 1080 / 4096
    # here (4 KiB pages) 0 against 474 a frame; with transparent huge pages always on, fewer either way
    assert kept < 0.1 * pages and given_back > kept, (kept, given_back)
