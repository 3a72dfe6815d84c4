"""Fleet analysis on Dask: many recordings, one table, a fleet page (``vps_analysis batch``).

>>> from vps_analysis.batch import run_batch                        # doctest: +SKIP
>>> run_batch(["recordings/"], "out/", analyses=("report", "gap"))  # doctest: +SKIP

Modules: :mod:`.tasks` (what one task does, on a worker), :mod:`.results` (the compact
results), :mod:`.store` (finished results, for resuming), :mod:`.runner` (the Dask driver),
:mod:`.table` (the Parquet table), :mod:`.fleet` (the fleet page). Dask, pyarrow and fsspec
are the ``batch`` extra: ``pip install 'vps_centroid[batch]'``.
"""
from .runner import BatchSummary, find_recordings, run_batch

__all__ = ["run_batch", "find_recordings", "BatchSummary"]
