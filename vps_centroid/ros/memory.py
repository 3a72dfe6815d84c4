"""Keep a long-running node's C heap from growing with the rare large inputs it meets.

A node that meets images of many sizes (a camera's mode changes; the fuzz campaign's
malformed frames of up to 1280 x 960 RGB and their float copies of up to 30 MB) leaves glibc's
heap holding the freed buffers of the largest ones: glibc's mmap threshold is dynamic, it rises
to the size of each large block freed (up to 32 MB), so after one 30 MB temporary every later
block below 30 MB comes from the heap, which keeps it once freed and fragments around it. Two
remedies, both through ``ctypes`` (no library exposes glibc's allocator; both are no-ops where
the C library is not glibc):

* :func:`fix_mmap_threshold`: a fixed threshold, so blocks above it are mapped and given back
  on free. Not lower than the camera's frame: a mapped block costs fresh page faults each time,
  measured here (2 cores, VM) 1.8 ms per 2 MB copy against 0.08 ms from the heap, which would
  be most of a tracked 1080p frame's budget. :func:`threshold_for_frame` gives
  max(4 MiB, 1.25 x the frame's bytes), raised by the node when a larger frame gives a pose.
  With the threshold fixed, glibc's trim threshold stays at its 128 KiB default (its dynamic
  rule, 2 x the mmap threshold, is off too), so freeing a frame at the top of the heap gave the
  pages back to the system and the next frame's buffer faulted them in again: a 1080p Image
  deserialized in 1.43 ms with 327 minor faults, 0.33 ms with none once the trim threshold is
  set to 2 x the mmap threshold as glibc's own rule would (2 cores, VM, load 6). What stays
  free at the top is given back by :func:`release_free_memory`.
* :func:`release_free_memory`: ``malloc_trim(0)`` on the diagnostics timer.

Measured with bench/bench_fuzz.py's node campaign (3,000 random and malformed images with
valid frames between, RSS after / before): glibc's dynamic threshold +13.7 % (188 -> 213 MB);
fixed at 1 MiB +7.8 % (but 1080p frames would pay the page faults); fixed at 4.5 MiB +3.1 %
(182 -> 187 MB).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import time

M_MMAP_THRESHOLD = -3          # glibc <malloc.h>; setting it disables the dynamic threshold
M_TRIM_THRESHOLD = -1          # glibc <malloc.h>: free memory at the heap's top kept up to this
MIN_MMAP_THRESHOLD = 4 << 20   # bytes: above a 1080p mono8 frame (2 MB) and VGA's float copies (2.5 MB)
MAX_MMAP_THRESHOLD = 32 << 20  # glibc's own upper bound for the threshold (64-bit: 4 * 1024 * 1024 * sizeof(long))

_libc = None
_last = 0.0
_threshold = 0


def _c_library():
    global _libc
    if _libc is None:
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            _libc = (lib.malloc_trim, lib.mallopt)
        except (OSError, AttributeError):
            _libc = False
    return _libc


def threshold_for_frame(frame_bytes: int) -> int:
    """The mmap threshold for a camera whose frames are ``frame_bytes`` long: frames (and
    what is their size) stay on the heap, larger temporaries are mapped."""
    want = max(MIN_MMAP_THRESHOLD, int(1.25 * max(0, int(frame_bytes))))
    return min(MAX_MMAP_THRESHOLD, want)


def fix_mmap_threshold(frame_bytes: int = 0) -> int:
    """Fix glibc's mmap threshold at :func:`threshold_for_frame` ``(frame_bytes)``, never
    lowering one already set; returns the threshold in force (0 where not glibc)."""
    global _threshold
    lib = _c_library()
    want = threshold_for_frame(frame_bytes)
    if not lib or want <= _threshold:
        return _threshold if lib else 0
    if lib[1](M_MMAP_THRESHOLD, want) == 1:
        _threshold = want
        lib[1](M_TRIM_THRESHOLD, 2 * want)     # glibc's dynamic rule: frames freed stay on the heap
    return _threshold


def release_free_memory(min_interval_s: float = 5.0) -> bool:
    """``malloc_trim(0)`` at most once per ``min_interval_s`` (it walks the heap: about a
    millisecond for a few hundred MB); True when it ran and released something."""
    global _last
    now = time.monotonic()
    if now - _last < min_interval_s:
        return False
    _last = now
    lib = _c_library()
    return bool(lib[0](0)) if lib else False
