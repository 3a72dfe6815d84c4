"""``vps_analysis batch`` against a serial run, in one run: 8 recordings x report + gap.

Serial: the same task functions one after the other in this process (``--scheduler
synchronous``, which is also the reference the batch must equal). Batch: a LocalCluster of 2
worker processes (``--workers``), counted from cluster start to the table written. Prints both
times, their ratio (target >= 1.7 on 2 cores), the peak RSS of each worker process and of the
serial process, the cost per recording and analysis, and the load average (``os.getloadavg``)
before and after: on a shared machine the wall-clock ratio is a lower bound when the load is
below the core count; above it, CPU shares per process distort it, so the tasks' own CPU times
are also summed and scheduled longest-first on the workers (the speedup on an idle machine,
without worker start-up).

    .venv/bin/python bench/bench_batch.py [--recordings 8] [--frames 300] [--workers 2] [--json F]
"""
import argparse
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test" / "batch"))
from recordings import make_recording  # noqa: E402


def _load() -> str:
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def _records(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out / "results").glob("*/*.json"))]


def main(argv=None) -> int:
    import pyarrow.parquet as pq

    from vps_analysis.batch import run_batch

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=8)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--gap-options", default="--replicas 4")
    ap.add_argument("--report-options", default="")
    ap.add_argument("--no-report-pages", action="store_true", help="report: statistics only, no page/figures")
    ap.add_argument("--keep", metavar="DIR", help="work here and keep it (default: a temporary directory)")
    ap.add_argument("--json", metavar="F")
    args = ap.parse_args(argv)
    root = Path(args.keep or tempfile.mkdtemp(prefix="bench_batch_"))
    recs = root / "recordings"
    recs.mkdir(parents=True, exist_ok=True)
    for i in range(args.recordings):
        p = recs / f"rec{i}.mcap"
        if not p.exists():
            make_recording(p, frames=args.frames, seed=i, preset="camera_sync",
                           effects=[f"line_jitter:sigma_px={0.03 + 0.01 * i:.2f}"])
    for d in ("serial", "batch"):
        shutil.rmtree(root / d, ignore_errors=True)
    opts = {"report": args.report_options, "gap": args.gap_options}
    common = dict(analyses=("report", "gap"), options=opts, progress=False, dashboard=False,
                  report_pages=not args.no_report_pages)
    load0 = _load()
    t0 = time.perf_counter()
    s = run_batch([str(recs)], root / "serial", scheduler="synchronous", **common)
    t_serial = time.perf_counter() - t0
    rss_serial = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    load1 = _load()
    t0 = time.perf_counter()
    b = run_batch([str(recs)], root / "batch", scheduler="local", workers=args.workers, **common)
    t_batch = time.perf_counter() - t0
    load2 = _load()
    same = pq.read_table(root / "serial" / "fleet.parquet").equals(pq.read_table(root / "batch" / "fleet.parquet"))
    peaks, cpu_batch = {}, {}
    for r in _records(root / "batch"):
        peaks[r["pid"]] = max(peaks.get(r["pid"], 0.0), r.get("peak_rss_mb") or 0.0)
        cpu_batch[r["pid"]] = cpu_batch.get(r["pid"], 0.0) + r["cpu_s"]
    cpu_serial = [r["cpu_s"] for r in _records(root / "serial")]
    # the same tasks on an idle machine: longest first onto the least loaded of N workers
    lanes = [0.0] * args.workers
    for c in sorted(cpu_serial, reverse=True):
        lanes[lanes.index(min(lanes))] += c
    idle_ratio = sum(cpu_serial) / max(lanes)
    per = {a: sum(v) / len(v) for a, v in s.task_seconds.items()}
    res = {"recordings": args.recordings, "frames": args.frames, "image": "160x120 mono8", "workers": args.workers,
           "serial_s": t_serial, "batch_s": t_batch, "speedup": t_serial / t_batch, "tables_equal": same,
           "failed": [s.failed, b.failed], "serial_seconds_per_recording": per,
           "peak_rss_mb_per_worker": sorted(peaks.values()), "peak_rss_mb_serial_process": rss_serial,
           "task_cpu_s_serial": sum(cpu_serial), "task_cpu_s_batch": sum(cpu_batch.values()),
           "idle_machine_ratio_from_cpu": idle_ratio,
           "load_before_serial": load0, "load_before_batch": load1, "load_after": load2, "cpus": os.cpu_count()}
    print(f"{args.recordings} recordings x report{'' if args.no_report_pages else ' (with pages)'} + gap "
          f"({args.frames} frames 160x120, gap {args.gap_options!r})")
    print(f"serial {t_serial:.1f} s   batch ({args.workers} workers) {t_batch:.1f} s   "
          f"speedup {t_serial / t_batch:.2f}x (target >= 1.7)   tables equal: {same}")
    print("serial cost per recording: " + ", ".join(f"{a} {v:.1f} s" for a, v in per.items()))
    print(f"task CPU: serial {sum(cpu_serial):.1f} s, batch {sum(cpu_batch.values()):.1f} s; the same tasks "
          f"longest-first on {args.workers} idle cores: {idle_ratio:.2f}x (the speedup without other load)")
    print(f"peak RSS per worker: {', '.join(f'{v:.0f} MB' for v in sorted(peaks.values()))}; "
          f"serial process {rss_serial:.0f} MB")
    print(f"{load0} (before serial), {load1} (before batch), {load2} (after) on {os.cpu_count()} CPUs: "
          "under load the speedup is a lower bound")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    if not args.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 0 if same and not (s.failed or b.failed) else 1


if __name__ == "__main__":
    sys.exit(main())
