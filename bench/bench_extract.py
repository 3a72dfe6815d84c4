"""Benchmark: the quantization sweep and full-frame extraction, beside OpenCV's
SimpleBlobDetector measured in the same run on the same renders.

Prints: sweep time (49 radii x 441 offsets x 3 estimators; target <= 10 s), the
SimpleBlobDetector's centroid error at R = 20 on the sweep's renders, and the time per
VGA frame with 36 circles for our weighted extractor and the detector (ratio >= 5).

``--track`` (or ``--only-track``): the live node's work in one process, no DDS: tracked
extraction (:class:`vps_centroid.track.FeatureTracker`) + identification + pose
(:class:`vps_centroid.pose.PoseTracker`) on simulated camera_sync frames (gray noise, line
jitter, sync wobble, vibration) of the 6 x 6 target, weighted estimator, at VGA and 1080p:
frames/s by wall clock and CPU ms per frame, beside the same work with a full search on every
frame (``full_search_every`` 1) and OpenCV's SimpleBlobDetector on the same frames, in the same
run. Targets: 1,000 VGA and 300 1080p frames/s. Timed after a warm-up over the 60 frames
and after the quantization prefetch thread has computed the tables next to their keys (start-up
work of a few seconds; while it runs it holds the GIL part of the time, which the frames'
thread pays for): the steady state. CPU per frame is printed for the process and for the
frames' thread alone.

    .venv/bin/python bench/bench_extract.py --only-track [--frames 600]
"""
import argparse
import sys
import time

import cv2
import numpy as np

from vps_analysis.quantization import quantization_study
from vps_centroid.extract import ExtractOptions, extract
from vps_centroid.sim.render import disc_coverage_stack, render_discs


def blob_detector():
    """OpenCV's SimpleBlobDetector as people use it: default parameters (thresholds 50..220
    in steps of 10, inertia and convexity filters on), bright blobs, area up to 5000 px^2."""
    p = cv2.SimpleBlobDetector_Params()
    p.blobColor = 255
    p.maxArea = 5000
    return cv2.SimpleBlobDetector_create(p)


def bare_blob_detector():
    """The same with its shape filters off (its fastest configuration)."""
    p = cv2.SimpleBlobDetector_Params()
    p.blobColor = 255
    p.maxArea = 5000
    p.filterByCircularity = p.filterByInertia = p.filterByConvexity = False
    return cv2.SimpleBlobDetector_create(p)


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def _wait_prefetch(timeout_s: float) -> bool:
    """vps_centroid.quantization.wait_prefetch (the same poll on a tree that lacks it)."""
    from vps_centroid import quantization

    wait = getattr(quantization, "wait_prefetch", None)
    if wait is not None:
        return wait(timeout_s)
    end = time.monotonic() + timeout_s
    while quantization._queued and time.monotonic() < end:
        time.sleep(0.01)
    return not quantization._queued


def track_bench(n_frames: int) -> None:
    """In-process extract + track + pose, frames/s (see the module docstring)."""
    from vps_centroid.pose import PoseTracker
    from vps_centroid.sim import Scene, Simulator
    from vps_centroid.sim.presets import preset_effects
    from vps_centroid.track import FeatureTracker, TrackOptions

    for name, (h, w) in (("VGA", (480, 640)), ("1080p", (1080, 1920))):
        scene = Scene.stationary(radius_px=15.0 * h / 480, width=w, height=h)
        frames = [f.image for f in Simulator(scene, preset_effects("camera_sync"), seed=1).run(60)]
        res, pre = {}, {}
        for every in (30, 1):
            ft = FeatureTracker(ExtractOptions(estimator="weighted"), TrackOptions(full_every=every))
            pt = PoseTracker(scene.target, scene.camera, block_size=25, reidentify_every=every)
            for img in frames:                              # warm-up: tables, caches
                pt.process(ft.update(img), searched=ft.last_full)
            # the quantization tables next to the frames' keys, which the prefetch thread computes
            # at start (it holds the GIL part of the time: timed with it, the frames' thread pays)
            t_pre = time.perf_counter()
            drained = _wait_prefetch(60.0)
            pre[every] = (time.perf_counter() - t_pre, drained)
            n = n_frames if every > 1 else max(60, n_frames // 10)
            poses = 0
            c0, w0, m0 = time.process_time(), time.perf_counter(), time.thread_time()
            for i in range(n):
                f = ft.update(frames[i % len(frames)])
                step = pt.process(f, searched=ft.last_full)
                poses += bool(step.estimate)
                if not step.estimate:
                    ft.reset()
            wall, cpu, main = time.perf_counter() - w0, time.process_time() - c0, time.thread_time() - m0
            res[every] = (n / wall, cpu / n * 1e3, poses, n, ft.full_searches, len(f), main / n * 1e3)
        (fps, cpu, poses, n, full, nf, main), (fps1, cpu1, *_rest) = res[30], res[1]
        # the peer on the same frames: OpenCV's SimpleBlobDetector (detection only, no pose)
        det = blob_detector()
        m = max(60, n_frames // 10)
        found = len(det.detect(frames[0]))
        c0 = time.process_time()
        for i in range(m):
            det.detect(frames[i % len(frames)])
        cpu_sbd = (time.process_time() - c0) / m * 1e3
        target = 1000 if name == "VGA" else 300
        print(f"{name} {w}x{h}, 36 circles, weighted: tracked {fps:.0f} frames/s wall, {cpu:.2f} ms CPU/frame "
              f"({main:.2f} ms of it on the frames' thread; after the warm-up and {pre[30][0]:.1f} s for the "
              f"prefetch thread's tables{'' if pre[30][1] else ' (not done)'}; target >= {target}/s; {poses}/{n} poses, "
              f"{full} full searches, {nf} features); full search "
              f"every frame {fps1:.0f} frames/s, {cpu1:.2f} ms CPU/frame: tracking {cpu1 / cpu:.1f}x less CPU; "
              f"SimpleBlobDetector on the same frames {1e3 / cpu_sbd:.0f} frames/s CPU, {cpu_sbd:.2f} ms CPU/frame "
              f"({found} found): ours (extract + track + pose) / detector {cpu_sbd / cpu:.1f}x faster",
              flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", action="store_true", help="also the in-process extract + track + pose bench")
    ap.add_argument("--only-track", action="store_true", help="only that bench")
    ap.add_argument("--frames", type=int, default=600, help="frames per tracked measurement (default 600)")
    ap.add_argument("--blas-per-core", action="store_true",
                    help="numpy's default BLAS threads (one per core) instead of one, as the node runs")
    args = ap.parse_args()
    if args.frames < 10:
        print("ERROR: --frames must be >= 10", file=sys.stderr)
        return 2
    if not args.blas_per_core:
        from vps_centroid.blas import pin_one_blas_thread
        pin_one_blas_thread()                        # as every node does (vps_centroid/ros/spin.py)
    print("BLAS threads:", "numpy's default" if args.blas_per_core else "one (as the node)")
    if args.track or args.only_track:
        track_bench(args.frames)
        if args.only_track:
            return 0
    t = time.perf_counter()
    q = quantization_study(np.arange(2, 51))
    sweep_s = time.perf_counter() - t
    print(f"quantization sweep 49 radii x 441 offsets x 3 estimators: {sweep_s:.2f} s (target <= 10 s)")
    for e in q.std_x:
        print(f"  {e:<8} std at R=20: {q.at(e, 20)[0]:.6f} px")

    # SimpleBlobDetector on the same R = 20 renders
    det = blob_detector()
    off = np.linspace(-0.5, 0.5, 21)
    dx, dy = np.meshgrid(off, off)
    size = 45
    c0 = (size - 1) / 2
    centres = np.stack([c0 + dx.ravel(), c0 + dy.ravel()], axis=1)
    for mode in ("pathre16", "exact"):
        stack = np.rint(disc_coverage_stack(centres, 20.0, (size, size), mode=mode) * 255).astype(np.uint8)
        err = []
        for img, c in zip(stack, centres):
            kp = det.detect(np.pad(img, 10))
            err.append(np.array(kp[0].pt) - 10 - c)
        err = np.array(err)
        print(f"  SimpleBlobDetector std at R=20 on the same {mode} renders: {np.std(err[:, 0]):.6f} px")

    # full VGA frame, 36 circles of R = 15
    rng = np.random.default_rng(0)
    r, c = np.divmod(np.arange(36), 6)
    truth = np.stack([100 + c * 85, 40 + r * 80], axis=1) + rng.uniform(-0.5, 0.5, (36, 2))
    frame = render_discs((480, 640), truth, 15.0, foreground=220, background=30)
    frame = np.clip(frame + rng.normal(0, 1.0, frame.shape), 0, 255).astype(np.uint8)
    opts = ExtractOptions(estimator="weighted")
    n_ours = len(extract(frame, opts))
    n_sbd = len(det.detect(frame))
    ours = best_of(lambda: extract(frame, opts), 300)
    sbd = best_of(lambda: det.detect(frame), 100)
    print(f"VGA frame, 36 circles: ours (weighted) {ours[1] * 1e3:.3f} ms median ({n_ours} found), "
          f"SimpleBlobDetector {sbd[1] * 1e3:.3f} ms median ({n_sbd} found)")
    print(f"  speed ratio SimpleBlobDetector / ours: {sbd[1] / ours[1]:.1f}x (target >= 5x)")
    for est in ("binary", "ellipse"):
        o = best_of(lambda est=est: extract(frame, opts, estimator=est), 100)
        print(f"  ours ({est}) {o[1] * 1e3:.3f} ms median: ratio {sbd[1] / o[1]:.1f}x")
    bare = bare_blob_detector()
    b = best_of(lambda: bare.detect(frame), 100)
    print(f"  SimpleBlobDetector without its shape filters: {b[1] * 1e3:.3f} ms median: "
          f"ratio to ours (weighted) {b[1] / ours[1]:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
