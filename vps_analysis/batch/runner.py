"""Drive a batch on Dask: probe each recording, submit what is not finished, write each
result as it completes, then the fleet table.

Schedulers: ``local`` (a :class:`distributed.LocalCluster` of worker *processes*, one thread
each, sized to the machine, each with a memory limit), an address (``tcp://HOST:8786``: an
existing cluster; its workers must have this package installed and be able to open the
recordings' URLs), or ``synchronous`` (every task in this process, in order, when it is
submitted: for a debugger, and the serial reference the tests compare against).
"""
from __future__ import annotations

import concurrent.futures
import os
import sys
import time
from collections import deque
from dataclasses import dataclass, field

from vps_centroid.errors import ParameterError

from .store import ResultStore
from .tasks import ANALYSES, analyse, analysis_namespace, one_line, options_key, probe

#: Dask priority of each analysis (higher starts first): the longest tasks first, so the short
#: ones fill the workers at the end instead of one long gap diagnosis running alone (a gap
#: diagnosis took 4-6x a report in bench/bench_batch.py: 16-24 s against 3-6 s)
_PRIORITY = {"gap": 2, "pose": 1, "report": 0}

#: Dask configuration of the LocalCluster's workers (``config/dask_workers.yaml`` holds the same
#: for ``dask worker`` processes of your own cluster: ``DASK_CONFIG=config/dask_workers.yaml``)
WORKER_DASK_CONFIG = {
    # the statistical profiler samples the running task's stack every 10 ms: CPU and GIL taken
    # from our Python-heavy tasks (the dashboard's profile page is empty without it)
    "distributed.worker.profile.enabled": False,
    # Dask's nanny starts each worker with MALLOC_TRIM_THRESHOLD_=65536, which also turns off
    # glibc's dynamic mmap threshold: every array above 128 kB is then a fresh mmap, faulted in
    # page by page. On a gap task (160 x 120, 300 frames, one process, load 3-8): 1.0 M minor
    # page faults and 3.0-3.6 s system CPU against 28-70 k and 0.1-0.4 s without it, +19 % CPU
    # in all; peak RSS stays that of the serial run (bench/bench_batch.py). None unsets it.
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}

__all__ = ["BatchSummary", "run_batch", "find_recordings", "local_cluster_size"]


@dataclass
class BatchSummary:
    """What a batch did: counts per outcome, the failures (``url``, ``analysis``, one-line
    ``error``), the per-recording probes and the paths written."""

    recordings: int = 0
    tasks: int = 0
    done: int = 0
    skipped: int = 0
    failed: int = 0
    failures: list = field(default_factory=list)
    probes: list = field(default_factory=list)
    seconds: float = 0.0
    scheduler: str = ""
    table: str = ""
    page: str = ""
    task_seconds: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def find_recordings(inputs) -> list[str]:
    """Recordings named by ``inputs`` (paths or fsspec URLs): a ``.mcap`` file or a rosbag2
    directory (one with ``metadata.yaml``) is itself; another directory is searched
    recursively for both. Sorted within each directory; duplicates removed."""
    import fsspec

    out = []
    for item in inputs:
        item = str(item)
        fs, path = fsspec.core.url_to_fs(item)
        local = "://" not in item or item.startswith("file://")

        def url(p, fs=fs, local=local):
            return p if local else fs.unstrip_protocol(p)
        if not fs.exists(path):
            raise ParameterError(f"no recording or directory {item!r}")
        if not fs.isdir(path) or fs.exists(f"{path.rstrip('/')}/metadata.yaml"):
            out.append(item)
            continue
        found = set()
        for p in fs.find(path, withdirs=False):
            if p.endswith("/metadata.yaml"):
                found.add(p[: -len("/metadata.yaml")])
        for p in fs.find(path, withdirs=False):
            if p.endswith(".mcap") and not any(p.startswith(d + "/") for d in found):
                found.add(p)
        out.extend(url(p) for p in sorted(found))
    seen, uniq = set(), []
    for u in out:
        if u not in seen:
            seen.add(u)
            uniq.append(u)
    return uniq


def local_cluster_size(workers: int | None = None, memory_limit: str | None = None):
    """(workers, memory limit per worker in bytes) of the default LocalCluster: one worker per
    usable core, fewer when that would leave a worker less than 1.5 GB; the limit is 80 % of the
    machine's memory shared equally (a worker past it is restarted by its nanny)."""
    import psutil
    from dask.utils import parse_bytes

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    total = psutil.virtual_memory().total
    n = workers or max(1, min(cores, int(total // int(1.5e9))))
    if n < 1:
        raise ParameterError(f"--workers must be >= 1, got {n}")
    limit = parse_bytes(memory_limit) if memory_limit else int(0.8 * total / n)
    return n, limit


class _InProcess:
    """``synchronous``: a task runs in this process when it is submitted."""

    def submit(self, fn, *args, **_kw):
        f = concurrent.futures.Future()
        try:
            f.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller like a Dask future's
            f.set_exception(exc)
        return f


class _Done:
    """as_completed for already-finished futures (with ``add``)."""

    def __init__(self, futures):
        self._q = deque(futures)

    def add(self, f):
        self._q.append(f)

    def __iter__(self):
        while self._q:
            yield self._q.popleft()


def _outcome(fut):
    try:
        return fut.result(), None
    except Exception as exc:  # noqa: BLE001 - a worker lost, a task killed for memory, ...
        return None, one_line(exc)


def _connect(scheduler: str, workers, memory_limit, dashboard: bool):
    """(client-like, as_completed, description, closer)."""
    if scheduler == "synchronous":
        return _InProcess(), _Done, "synchronous (in this process)", lambda: None
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ParameterError("batch needs Dask: pip install 'vps_centroid[batch]' (dask[distributed], "
                             "pyarrow, fsspec)") from None
    import logging

    has_dashboard = False
    if scheduler == "local":
        n, limit = local_cluster_size(workers, memory_limit)
        import importlib.util

        # the dashboard needs bokeh; on 127.0.0.1 (a free port) like the scheduler and workers
        dash = "127.0.0.1:0" if dashboard and importlib.util.find_spec("bokeh") else None
        has_dashboard = dash is not None
        import dask

        with dask.config.set(WORKER_DASK_CONFIG):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit=limit,
                                   host="127.0.0.1", dashboard_address=dash, silence_logs=logging.ERROR)
        client = Client(cluster)
        desc = f"LocalCluster of {n} worker processes, {limit / 1e9:.1f} GB each"

        def close():
            client.close()
            cluster.close()
    elif "://" in scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise ParameterError(f"cannot reach the Dask scheduler {scheduler}: {one_line(exc)}") from None
        info = client.scheduler_info()
        desc = f"cluster {scheduler} ({len(info.get('workers', {}))} workers)"
        has_dashboard = "dashboard" in info.get("services", {})
        close = client.close
    else:
        raise ParameterError(f"--scheduler must be local, synchronous or an address like tcp://HOST:8786, "
                             f"got {scheduler!r}")
    link = getattr(client, "dashboard_link", None) if dashboard else None
    if link and has_dashboard:
        desc += f"; dashboard {link}"
    return client, as_completed, desc, close


def run_batch(inputs, out, *, analyses=("report",), options=None, scheduler: str = "local",
              workers: int | None = None, memory_limit: str | None = None, id_pattern: str | None = None,
              progress: bool | None = None, dashboard: bool = True, page: bool = True,
              report_pages: bool = True, log=None) -> BatchSummary:
    """Run ``analyses`` over the recordings named by ``inputs``; results, table and page in ``out``.

    Parameters
    ----------
    inputs : list of str, recordings or directories (paths or fsspec URLs)
    out : str or Path, output directory (local to this process)
    analyses : sequence of ``report``, ``gap``, ``pose``
    options : dict, optional, ``{analysis: "options as on that command's line"}``
    scheduler : ``local`` | ``synchronous`` | ``tcp://HOST:PORT``
    workers, memory_limit : the LocalCluster's size (``local`` only); default: the machine's
    id_pattern : regex with named groups ``camera``/``robot``/``start`` searched in each path
    page : write the fleet page ``out/fleet.html``
    report_pages : the report task makes each recording's page and figures (the fleet page links
        them); False: statistics only, about 3x cheaper
    progress : a progress bar on stderr (default: when stderr is a terminal)
    log : callable(str) for one-line messages (default: print to stderr)
    """
    from pathlib import Path

    from .table import write_table

    log = log or (lambda s: print(f"batch: {s}", file=sys.stderr))
    analyses = tuple(analyses)
    bad = [a for a in analyses if a not in ANALYSES]
    if bad or not analyses:
        raise ParameterError(f"--do takes {', '.join(ANALYSES)} (comma-separated), got {','.join(analyses)!r}")
    options = {k: v for k, v in (options or {}).items() if v}
    for a, o in options.items():                     # every option given is checked, asked for or not
        analysis_namespace(a, o)
    keys = {a: options_key(a, analysis_namespace(a, options.get(a, "")), pages=report_pages) for a in analyses}
    if not (scheduler in ("local", "synchronous") or "://" in scheduler):
        raise ParameterError(f"--scheduler must be local, synchronous or an address like tcp://HOST:8786, "
                             f"got {scheduler!r}")
    if id_pattern:
        import re
        try:
            re.compile(id_pattern)
        except re.error as exc:
            raise ParameterError(f"--id-pattern {id_pattern!r} is not a regular expression: {exc}") from None
    urls = find_recordings(inputs)
    if not urls:
        raise ParameterError(f"no recordings (.mcap files or rosbag2 directories) in {list(map(str, inputs))}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = ResultStore(out)
    t0 = time.perf_counter()
    client, as_completed, desc, close = _connect(scheduler, workers, memory_limit, dashboard)
    summary = BatchSummary(recordings=len(urls), tasks=len(urls) * len(analyses), scheduler=desc)
    log(f"{len(urls)} recording(s) x {', '.join(analyses)} on {desc}")
    from tqdm import tqdm

    bar = tqdm(total=summary.tasks, desc="batch", unit="task", file=sys.stderr,
               disable=(not sys.stderr.isatty()) if progress is None else not progress)
    probes: dict[str, dict] = {}
    records: dict[tuple, dict] = {}
    try:
        what = {}
        futs = []
        for u in urls:
            f = client.submit(probe, u, pure=False)
            what[f] = ("probe", u, None)
            futs.append(f)
        ac = as_completed(futs)
        for f in ac:
            kind, u, name = what.pop(f)
            res, err = _outcome(f)
            del f
            if kind == "probe":
                res = res if res is not None else {"url": u, "status": "failed", "error": err}
                probes[u] = res
                if res["status"] != "done":
                    for a in analyses:
                        records[(u, a)] = {"url": u, "analysis": a, "status": "failed", "error": res["error"]}
                        summary.failed += 1
                        summary.failures.append({"url": u, "analysis": a, "error": res["error"]})
                    bar.update(len(analyses))
                    continue
                for a in analyses:
                    old = store.finished(res["sha256"], a, keys[a])
                    if old is not None:
                        records[(u, a)] = old
                        summary.skipped += 1
                        bar.update(1)
                        continue
                    g = client.submit(analyse, u, a, options.get(a, ""), res["sha256"], report_pages, pure=False,
                                      priority=_PRIORITY.get(a, 0))
                    what[g] = ("analyse", u, a)
                    ac.add(g)
                continue
            if res is None:                       # the task itself was lost (worker died, memory)
                res = {"url": u, "analysis": name, "status": "failed", "error": err}
            res["url"] = u
            if res["status"] == "done":
                summary.done += 1
                summary.task_seconds.setdefault(name, []).append(res.get("seconds"))
            else:
                summary.failed += 1
                summary.failures.append({"url": u, "analysis": name, "error": res["error"]})
                log(f"FAILED {u} ({name}): {res['error']}")
            if res.get("sha256") and res.get("options_key"):
                store.put(res)
            res.pop("files", None)
            records[(u, name)] = res
            bar.update(1)
    finally:
        bar.close()
        close()
    summary.probes = [probes.get(u, {"url": u}) for u in urls]
    summary.table = str(write_table(urls, probes, records, analyses, out / "fleet.parquet", id_pattern=id_pattern,
                                    store=store, keys=keys))
    if page:
        from .fleet import write_fleet_page
        summary.page = str(write_fleet_page(out / "fleet.parquet", out / "fleet.html"))
    summary.seconds = time.perf_counter() - t0
    return summary
