"""The work of one batch task, run on a Dask worker (or in-process with ``synchronous``).

Two kinds of task, both pure functions of their arguments that never raise for a bad
recording (they return a record with ``status`` ``failed`` and a one-line ``error``):

- :func:`probe`: content hash (SHA-256, streamed in 1 MiB pieces through fsspec) and identity
  metadata of one recording; the client decides from it what is already finished.
- :func:`analyse`: one analysis (``report``, ``gap``, ``pose``) of one recording, through the
  same library functions as the commands of those names, with the same options and defaults
  (the options are parsed by the command's own argument parser).

Recordings are fsspec URLs or local paths. The readers need a local path, so a non-local URL
(``s3://``, ``gs://``, ``http://``, ...) is copied to a worker-local temporary file in 1 MiB
pieces first and removed after the task.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import shlex
import tempfile
import time
import traceback
import warnings
from pathlib import Path

__all__ = ["ANALYSES", "RESULT_VERSION", "analysis_namespace", "options_key", "probe", "analyse",
           "is_local", "one_line"]

#: analyses a batch can run, in the order they are scheduled
ANALYSES = ("report", "gap", "pose")
#: bumped when a result's content changes, so older results are not taken as finished
RESULT_VERSION = 1
_PIECE = 1 << 20
#: options that say where output goes, not what is computed
_NOT_OPTIONS = {"recording", "out", "json", "report", "title", "summary", "_run"}


def one_line(exc: BaseException) -> str:
    """``Type: message`` on one line (the first line of the message)."""
    msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def is_local(url: str) -> bool:
    """True for a plain path or a ``file://`` URL."""
    return "://" not in str(url) or str(url).startswith("file://")


def _local_path(url: str) -> str:
    return str(url)[len("file://"):] if str(url).startswith("file://") else str(url)


def analysis_namespace(name: str, options: str = "", recording: str = "RECORDING", out: str = "") -> argparse.Namespace:
    """The argparse Namespace the command ``name`` would get for ``RECORDING OPTIONS``.

    ``options`` : str, the command's own options as on its command line, e.g. ``"--replicas 4"``.
    Raises ParameterError (from the parser's message) for options the command does not take.
    """
    from vps_centroid.errors import ParameterError

    from ..commands import gap, pose, report

    mod = {"report": report, "gap": gap, "pose": pose}.get(name)
    if mod is None:
        raise ParameterError(f"unknown analysis {name!r}; known: {', '.join(ANALYSES)}")

    class _Parser(argparse.ArgumentParser):
        def error(self, message):
            raise ParameterError(f"options of {name}: {message}")

    p = _Parser(prog=f"vps_analysis {name}", add_help=False)
    mod.add_arguments(p)
    argv = [recording] + shlex.split(options or "")
    if name == "report":
        argv += ["--out", out or "."]
    return p.parse_args(argv)


def options_key(name: str, ns: argparse.Namespace, *, pages: bool = True) -> str:
    """Hash of everything in ``ns`` that changes what the analysis computes (not where it
    writes, not which recording), with the result format's version (and, for the report,
    whether its page and figures are made)."""
    opts = {k: v for k, v in sorted(vars(ns).items()) if k not in _NOT_OPTIONS}
    if name == "report":
        opts["_pages"] = bool(pages)
    text = json.dumps({"analysis": name, "options": opts, "version": RESULT_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@contextlib.contextmanager
def _opened_locally(url: str):
    """A local path of the recording: the path itself, or a temporary copy of a remote URL."""
    if is_local(url):
        yield _local_path(url)
        return
    import fsspec

    fs, path = fsspec.core.url_to_fs(url)
    with tempfile.TemporaryDirectory(prefix="vps_batch_") as tmp:
        if fs.isdir(path):                        # a rosbag2 directory: its files, flat
            for f in fs.ls(path, detail=False):
                _copy(fs, f, Path(tmp) / Path(f).name)
            yield tmp
        else:
            dst = Path(tmp) / Path(path).name
            _copy(fs, path, dst)
            yield str(dst)


def _copy(fs, src: str, dst: Path) -> None:
    with fs.open(src, "rb") as fi, open(dst, "wb") as fo:
        while piece := fi.read(_PIECE):
            fo.write(piece)


def _files_of(url: str):
    """(fs, [file paths]) of a recording: the file, or a rosbag2 directory's files in name order."""
    import fsspec

    fs, path = fsspec.core.url_to_fs(url)
    if not fs.exists(path):
        from vps_centroid.errors import RecordingError
        raise RecordingError(f"recording {url} does not exist")
    if fs.isdir(path):
        return fs, sorted(f for f in fs.ls(path, detail=False) if not fs.isdir(f))
    return fs, [path]


def _failed(kind: dict, exc: BaseException) -> dict:
    from vps_centroid.errors import VpsError

    kind.update(status="failed", error=one_line(exc))
    if not isinstance(exc, (VpsError, OSError, ValueError)):
        kind["traceback"] = traceback.format_exc(limit=-3)
    return kind


def probe(url: str) -> dict:
    """Content hash and identity of one recording (never raises for a bad one).

    Returns ``{"url", "status": "done"|"failed", "sha256", "bytes", "start_ns", "duration_ns",
    "custom_data", "frame_id", "error"}``; ``start_ns`` is the rosbag2 starting time (log time of
    the first message) from the recording's metadata record or summary, None when it has neither.
    """
    rec = {"url": str(url), "status": "done"}
    try:
        fs, files = _files_of(url)
        h = hashlib.sha256()
        size = 0
        for f in files:
            with fs.open(f, "rb") as fi:
                while piece := fi.read(_PIECE):
                    h.update(piece)
                    size += len(piece)
        rec.update(sha256=h.hexdigest(), bytes=size)
        rec.update(_identity(fs, files))
    except Exception as exc:  # noqa: BLE001 - a bad recording fails alone, with its reason
        return _failed(rec, exc)
    return rec


def _identity(fs, files) -> dict:
    """rosbag2 metadata (``custom_data``, starting time, duration) of the first MCAP file; what
    cannot be read is None (identity never fails a recording: the analyses say what is wrong)."""
    import yaml

    out = {"start_ns": None, "duration_ns": None, "custom_data": {}}
    mcaps = [f for f in files if str(f).endswith(".mcap")]
    if not mcaps:
        return out
    try:
        from mcap.reader import make_reader

        with fs.open(mcaps[0], "rb") as f, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = make_reader(f)
            for m in reader.iter_metadata():
                if m.name == "rosbag2" and "serialized_metadata" in m.metadata:
                    meta = yaml.safe_load(m.metadata["serialized_metadata"]) or {}
                    info = meta.get("rosbag2_bagfile_information", meta)
                    out["start_ns"] = int(info.get("starting_time", {}).get("nanoseconds_since_epoch") or 0) or None
                    out["duration_ns"] = info.get("duration", {}).get("nanoseconds")
                    out["custom_data"] = {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}
            if out["start_ns"] is None:
                st = reader.get_summary().statistics
                out["start_ns"] = int(st.message_start_time)
                out["duration_ns"] = int(st.message_end_time - st.message_start_time)
    except Exception:  # noqa: BLE001 - no summary or metadata: identity from the path only
        pass
    return out


def analyse(url: str, name: str, options: str, sha256: str, pages: bool = True) -> dict:
    """One analysis of one recording (never raises for a bad one).

    Returns ``{"url", "analysis", "sha256", "options_key", "status": "done"|"failed", "error",
    "seconds", "cpu_s", "warnings": [str], "result": dict, "files": {name: bytes}, "pid", "peak_rss_mb"}``
    (``peak_rss_mb``: the worker process's peak so far, Linux ``ru_maxrss``). ``result`` is the
    compact result the table reads (:mod:`vps_analysis.batch.results`); ``files`` are the report's
    summary.json, page and figures (report only; ``pages=False``: summary.json and the gray-noise
    figure, no page), returned as bytes so that a worker on another machine needs
    no access to the client's output directory.
    """
    from vps_centroid.blas import one_blas_thread

    from . import results

    t0, c0 = time.perf_counter(), time.process_time()
    rec = {"url": str(url), "analysis": name, "sha256": sha256, "status": "done", "warnings": [], "files": {}}
    try:
        rec["options_key"] = options_key(name, analysis_namespace(name, options), pages=pages)
        with warnings.catch_warnings(record=True) as caught, _opened_locally(url) as local, \
                tempfile.TemporaryDirectory(prefix="vps_batch_out_") as tmp, one_blas_thread():
            warnings.simplefilter("always")
            ns = analysis_namespace(name, options, recording=local, out=tmp)
            if name == "report":
                from ..commands.report import build_report

                _, _, _, _, data = build_report(ns, pages=pages)
                rec["result"] = results.compact_report(data)
                rec["files"] = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}
            elif name == "gap":
                from ..commands.gap import diagnose_recording

                out, _, _ = diagnose_recording(ns, progress=False)
                rec["result"] = results.compact_gap(out)
            else:
                from ..commands.pose import poses_of_recording

                rec["result"] = results.compact_pose(poses_of_recording(ns, progress=False))
            rec["warnings"] = sorted({str(w.message).splitlines()[0] for w in caught})
    except Exception as exc:  # noqa: BLE001 - a bad recording fails alone, with its reason
        _failed(rec, exc)
    rec["seconds"] = time.perf_counter() - t0
    rec["cpu_s"] = time.process_time() - c0
    rec["pid"] = os.getpid()
    rec["peak_rss_mb"] = _peak_rss_mb()
    return rec


def _peak_rss_mb() -> float | None:
    """Peak resident memory of this process so far (MB), None where ``resource`` is missing."""
    try:
        import resource
    except ImportError:                              # pragma: no cover - not on Windows
        return None
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
