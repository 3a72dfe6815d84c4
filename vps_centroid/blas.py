"""One BLAS thread for our processes (threadpoolctl).

numpy's OpenBLAS starts one thread per core. Our per-frame work is many small products, which
gain nothing from a second thread, while OpenBLAS's idle threads spin-wait on the core that the
node's own threads (DDS, the worker, OpenCV) need; the gap diagnosis's larger products showed
that spinning on this project's loaded 2-core machine (session notes). For the tracked frame it
is inside the run-to-run scatter: `bench/bench_extract.py --only-track`, quiet, VGA 241-381
frames/s with either setting over 7 runs. What it settles for sure: a different thread count
sums large products in another order, so a serial run and Dask's workers (whose nanny starts
them with one BLAS thread) gave results differing in the last bits; with one thread everywhere
they are identical (test/batch).

Without threadpoolctl (an old install) both functions leave the process as it is.
"""
from __future__ import annotations

import contextlib

__all__ = ["pin_one_blas_thread", "one_blas_thread"]


def pin_one_blas_thread():
    """One BLAS thread for the rest of this process (a node's or a benchmark's start); returns
    threadpoolctl's limiter (``restore_original_limits()`` undoes it) or None."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:                              # pragma: no cover - threadpoolctl missing
        return None
    return threadpool_limits(limits=1, user_api="blas")


@contextlib.contextmanager
def one_blas_thread():
    """One BLAS thread inside the body, the process's own setting restored after it."""
    lim = pin_one_blas_thread()
    try:
        yield
    finally:
        if lim is not None:
            lim.restore_original_limits()
