"""Give the C allocator's free heap back to the system, for a node that runs for days.

A node that meets images of many sizes (a camera's mode changes; the fuzz campaign's
malformed frames) leaves glibc's heap holding the freed buffers of the largest ones: its
mmap threshold rises after the first large free, so later large arrays come from the heap,
which malloc keeps once freed. Measured with bench/bench_fuzz.py (1,000 images, then RSS):
+24 % without trimming, +8 % after ``malloc_trim(0)``. No library exposes it, hence ctypes;
it is a no-op where the C library is not glibc.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import time

_libc = None
_last = 0.0


def _trim_function():
    global _libc
    if _libc is None:
        try:
            _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _libc = False
    return _libc


def release_free_memory(min_interval_s: float = 5.0) -> bool:
    """``malloc_trim(0)`` at most once per ``min_interval_s`` (it walks the heap: about a
    millisecond for a few hundred MB); True when it ran and released something."""
    global _last
    now = time.monotonic()
    if now - _last < min_interval_s:
        return False
    _last = now
    trim = _trim_function()
    return bool(trim(0)) if trim else False
