"""Analysis speed and memory: streamed re-extraction of a VGA image recording and the
statistics of a centroid series, each beside a peer measured in the same run.

1. Images: a recording of ``--frames`` (default 25,000) VGA frames of a 6 x 6 target
   (radius 15 px, gray noise, 16 distinct frames cycled) is written by a child process;
   this process then streams it through :func:`vps_analysis.series.series_from_recording`
   (tracked binary re-extraction) and reports frames/s and peak RSS (target, issue 14: >= 1,500
   frames/s, <= 300 MB). Then the same recording split over ``--workers`` processes
   (``series_from_recording(workers=N)``, in a child process so that its peak RSS, the
   largest of it and its workers, is its own), with its frames/s, that RSS and whether its
   table equals the serial one bit for bit; then again with another thread running in that
   process (its children spawned, not forked). Peer: full ``extract`` on every frame
   (``exact=True``) over the first 2,000 frames.
2. Series: a 25,000-frame, 36-feature centroid series through :func:`vps_analysis.stats.analyse`
   (everything section 3.2.2 computes; target <= 1 s). Peer: the naive per-feature loop of
   statsmodels ``acf`` + allantools ``oadev`` + ``acorr_ljungbox`` alone.

Run: .venv/bin/python bench/bench_analysis.py [--frames 25000] [--keep DIR] [--workers 2]
Prints numbers and ratios, no pass/fail.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_recording(path: str, n: int) -> None:
    from vps_analysis.bag import BagWriter, image_msg
    from vps_centroid.sim.render import render_discs

    rng = np.random.default_rng(0)
    r, c = np.divmod(np.arange(36), 6)
    centres = np.stack([100 + 85 * c, 40 + 80 * r], axis=1) + rng.uniform(-0.5, 0.5, (36, 2))
    pool = []
    for _ in range(16):
        g = render_discs((480, 640), centres + rng.normal(0, 0.02, 2), 15.0, foreground=220, background=30,
                         dtype=np.float64)
        pool.append(np.clip(np.rint(g + rng.normal(0, 1.0, g.shape)), 0, 255).astype(np.uint8))
    with BagWriter(path) as bag:
        bag.add_topic("/camera/image_raw", "sensor_msgs/msg/Image")
        for i in range(n):
            t = 10**18 + i * 66_666_667
            bag.write("/camera/image_raw", t, image_msg(pool[i % 16], t))


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cpu_s() -> float:
    """CPU seconds of this process and its waited-for children (user + system)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def split_run(path: str, workers: int, out: str, thread: bool = False) -> None:
    """The split re-extraction (child process): times it, saves its table to ``out`` (.npz)
    and prints one JSON line (frames, seconds, peak RSS of this process and of its workers).
    ``thread``: with another thread running here (as quantization's prefetch thread may be),
    so that the children are spawned, not forked."""
    import threading

    from vps_analysis.series import _start_method, series_from_recording
    from vps_centroid import _kernels

    _kernels.warm_up()                      # as the serial run's tracker does before it is timed
    stop = threading.Event()
    if thread:
        threading.Thread(target=stop.wait, daemon=True).start()
    method = _start_method()
    c, t = cpu_s(), time.perf_counter()
    fs = series_from_recording(path, estimator="binary", progress=False, workers=workers)
    dt, cpu = time.perf_counter() - t, cpu_s() - c
    stop.set()
    np.savez(out, x=fs.x, y=fs.y, area=fs.area, ids=fs.ids, stamps=fs.stamps_ns)
    print(json.dumps({"frames": fs.n_frames, "seconds": dt, "anchors": fs.anchors, "rss_mb": rss_mb(), "method": method, "cpu_s": cpu,
                      "workers_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0}))


def bench_images(n: int, keep: str | None, workers: int) -> None:
    from vps_analysis.series import series_from_recording

    d = Path(keep or tempfile.mkdtemp(prefix="bench_analysis_"))
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"vga_{n}.mcap"
    if not path.exists():
        t = time.perf_counter()
        subprocess.run([sys.executable, __file__, "--write", str(path), "--frames", str(n)], check=True)
        print(f"wrote {n} VGA frames ({path.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t:.1f} s")
    from vps_analysis.bag import open_bag
    t = time.perf_counter()
    k = sum(1 for _ in open_bag(path).images())
    rdt = time.perf_counter() - t
    print(f"  peer, reading and decoding the images only: {k / rdt:.0f} frames/s")
    rss0 = rss_mb()
    c, t = cpu_s(), time.perf_counter()
    fs = series_from_recording(path, estimator="binary", progress=False)
    dt, cpu = time.perf_counter() - t, cpu_s() - c
    fps = fs.n_frames / dt
    print(f"images, tracked binary re-extraction: {fs.n_frames} frames in {dt:.1f} s = {fps:.0f} frames/s "
          f"(target >= 1,500); CPU {1e3 * cpu / fs.n_frames:.2f} ms/frame; anchors {fs.anchors}; peak RSS "
          f"{rss_mb():.0f} MB (before: {rss0:.0f} MB; target <= 300)")
    for thread in (False, True):
        out = str(d / "split_table.npz")
        res = subprocess.run([sys.executable, __file__, "--split", str(path), "--workers", str(workers), "--out", out]
                             + (["--thread"] if thread else []), check=True, capture_output=True, text=True)
        r = json.loads(res.stdout.strip().splitlines()[-1])
        tab = np.load(out)
        equal = (np.array_equal(tab["x"], fs.x, equal_nan=True) and np.array_equal(tab["y"], fs.y, equal_nan=True)
                 and np.array_equal(tab["area"], fs.area, equal_nan=True) and np.array_equal(tab["ids"], fs.ids)
                 and np.array_equal(tab["stamps"], fs.stamps_ns))
        os.unlink(out)
        sfps = r["frames"] / r["seconds"]
        how = f"{r.get('method', '?')}" + (", beside a running thread" if thread else "")
        print(f"images, split over {workers} processes ({how}): {r['frames']} frames in {r['seconds']:.1f} s = "
              f"{sfps:.0f} frames/s (target >= 1,500); split / serial {sfps / fps:.2f}x; CPU, all processes "
              f"{1e3 * r['cpu_s'] / r['frames']:.2f} ms/frame (on 2 free cores at most "
              f"{2 * r['frames'] / r['cpu_s']:.0f} frames/s); anchors {r['anchors']}; "
              f"peak RSS, max over processes {max(r['rss_mb'], r['workers_rss_mb']):.0f} MB (parent "
              f"{r['rss_mb']:.0f}, largest worker {r['workers_rss_mb']:.0f}; target <= 300); table equal to the "
              f"serial one bit for bit: {equal}")
    m = min(2000, n)
    t = time.perf_counter()
    ex = series_from_recording(path, estimator="binary", exact=True, max_frames=m, progress=False)
    pdt = time.perf_counter() - t
    pfps = ex.n_frames / pdt
    same = np.nanmax(np.abs(ex.x - fs.x[:m]))
    print(f"  peer, full extract every frame: {pfps:.0f} frames/s; tracked / full = {fps / pfps:.2f}x; "
          f"max |x difference| {same:.2e} px")
    for est in ("weighted", "ellipse"):
        t = time.perf_counter()
        e = series_from_recording(path, estimator=est, max_frames=m, progress=False)
        print(f"  {est}: {e.n_frames / (time.perf_counter() - t):.0f} frames/s")
    if not keep:
        path.unlink()


def bench_series() -> None:
    import allantools
    from statsmodels.stats.diagnostic import acorr_ljungbox
    from statsmodels.tsa.stattools import acf

    from vps_analysis.stats import analyse, timebase_from_stamps

    rng = np.random.default_rng(1)
    n, f = 25_000, 36
    t = np.arange(n)
    cm = 0.01 * np.sin(2 * np.pi * t / 75)
    x = cm[:, None] + rng.normal(0, 0.015, (n, f))
    y = rng.normal(0, 0.01, (n, f))
    a = rng.normal(700, 1.0, (n, f))
    tb = timebase_from_stamps(t * 66_666_667)
    analyse(x[:2000], y[:2000], a[:2000], timebase_from_stamps(t[:2000] * 66_666_667))  # warm imports
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        analyse(x, y, a, tb)
        best = min(best, time.perf_counter() - t0)
    t0 = time.perf_counter()
    analyse(x[:, :1], y[:, :1], a[:, :1], tb)
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    for v in (x, y, a):
        for k in range(f):
            acf(v[:, k], nlags=500, fft=True)
            allantools.oadev(v[:, k], rate=15.0, data_type="freq", taus="octave")
    acorr_ljungbox(x.mean(axis=1), lags=[20])
    peer = time.perf_counter() - t0
    print(f"series, 25,000 frames x 36 features, full section 3.2.2 analysis: {best:.2f} s (target <= 1 s); "
          f"one feature: {one:.2f} s")
    print(f"  peer, per-feature statsmodels acf + allantools oadev + one acorr_ljungbox only: {peer:.2f} s; "
          f"ours / peer = {best / peer:.2f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=25_000)
    p.add_argument("--keep", metavar="DIR", help="keep (and reuse) the recording in DIR")
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="processes of the split re-extraction (default: 2, or the CPUs if fewer)")
    p.add_argument("--write", metavar="FILE", help=argparse.SUPPRESS)
    p.add_argument("--split", metavar="FILE", help=argparse.SUPPRESS)
    p.add_argument("--out", metavar="FILE", help=argparse.SUPPRESS)
    p.add_argument("--thread", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.frames < 1 or args.workers < 1:
        p.error("--frames and --workers must be >= 1")
    if args.write:
        write_recording(args.write, args.frames)
        return 0
    if args.split:
        split_run(args.split, args.workers, args.out, args.thread)
        return 0
    bench_images(args.frames, args.keep, args.workers)  # first: its peak RSS is the streaming one
    bench_series()
    return 0


if __name__ == "__main__":
    sys.exit(main())
