"""Real targets and real photos, ours beside OpenCV in one run.

1. robot_cal_tools test_set_10x10 (15 photos, 10 x 10 dark dots with an origin dot, a
   white card on a dark carpet; data/robot_cal_tools): dots identified per photo, then
   calibration RMS, fx, fy against the set's own camera_intr_calibrated.yaml (542.324,
   543.515): ours (no option given) vs OpenCV ``findCirclesGrid`` (symmetric, 10 x 10) +
   ``calibrateCamera`` (plumb_bob, k3 fixed, as ours);
2. 12 rendered views of an OpenCV asymmetric grid (patternSize (5, 11)) with known K and D
   (3 partly outside the image): views used and fx error, ours vs OpenCV's asymmetric
   ``findCirclesGrid`` + ``calibrateCamera``;
3. time per 640x480 photo of extract + identify vs ``findCirclesGrid`` on the same photos
   (same process, interleaved, after an untimed pass of each; the machine's load and the
   threads each side uses are printed);
4. the BoofCV fiducial movie (630 frames): frames identified.

Run: .venv/bin/python bench/bench_real.py [--json out.json] [--skip-movie] [--profile N] [--repeats N]
[--opencv-threads N]
Prints tables; numbers, not pass/fail. ``--profile N``: after the timing, where the time of
extract + identify goes on each photo set (cProfile, the N functions with the most time of
their own; cProfile's own overhead inflates every figure, so read it as shares).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

from vps_centroid.calibrate import calibrate
from vps_centroid.camera import CameraModel
from vps_centroid.extract import extract
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.identify import identify
from vps_centroid.target import Target, load_target

REPO = Path(__file__).resolve().parents[1]
RCT = REPO / "data" / "robot_cal_tools" / "test_set_10x10"
TRUE_CAM = CameraModel(640, 480, 600.0, 600.0, 322.3, 236.8, (-0.25, 0.08, 0.0005, -0.0003, 0.0))
ASYM = Target(11, 5, 0.017, 0.0055, "dark", grid="asymmetric")
VIEWS = [(0.42, 0, (1, 0, 0), 0, 0.0, 0.0), (0.40, 35, (1, 0, 0), 5, 0.0, 0.01),
         (0.40, 35, (-1, 0, 0), -5, 0.0, -0.01), (0.40, 35, (0, 1, 0), 3, 0.02, 0.0),
         (0.40, 35, (0, -1, 0), -3, -0.02, 0.0), (0.45, 50, (1, 1, 0), 10, 0.0, 0.0),
         (0.45, 50, (1, -1, 0), -10, 0.0, 0.0), (0.38, 55, (0, 1, 0), 0, 0.0, 0.0),
         (0.33, 20, (1, 0.5, 0), 0, 0.09, 0.06), (0.33, 20, (-1, 0.5, 0), 0, -0.09, -0.06),
         (0.36, 25, (0.3, 1, 0), 0, 0.10, -0.02), (0.50, 40, (1, 0.2, 0), 25, -0.03, 0.04)]


def opencv_calibrate(images, pattern, objp, flags_grid, size):
    found, obj, img = [], [], []
    for im in images:
        ok, centres = cv2.findCirclesGrid(im, pattern, flags=flags_grid)
        found.append(bool(ok))
        if ok:
            obj.append(objp.astype(np.float32))
            img.append(centres.astype(np.float32))
    if len(obj) < 3:
        return found, None
    rms, k, d, _, _ = cv2.calibrateCamera(obj, img, size, None, None, flags=cv2.CALIB_FIX_K3)
    return found, (float(rms), float(k[0, 0]), float(k[1, 1]), d.ravel())


def bench_rct(out: dict) -> list:
    paths = sorted(RCT.glob("images/*.png"), key=lambda p: int(p.stem))
    images = [cv2.imread(str(p)) for p in paths]
    target = load_target(REPO / "config" / "target_robot_cal_tools_10x10.yaml")
    own = yaml.safe_load((RCT / "camera_intr_calibrated.yaml").read_text())["intrinsics"]
    ours_n = [len(identify(extract(im, polarity="dark"), target, image_size=(640, 480))) for im in images]
    res = calibrate(images, target, names=[str(p) for p in paths])
    r, c = np.divmod(np.arange(100), 10)
    objp = np.stack([c * 0.0254, r * 0.0254, np.zeros(100)], axis=1)
    found, cv = opencv_calibrate(images, (10, 10), objp, cv2.CALIB_CB_SYMMETRIC_GRID, (640, 480))
    print(f"\n1. robot_cal_tools test_set_10x10 (15 photos); the set's own fx {own['fx']}, fy {own['fy']}")
    print("   features per photo, ours (origin dot a marker, of 99):", " ".join(map(str, ours_n)))
    print("   grid found per photo, OpenCV (all 100 dots):          ", " ".join("100" if f else "0" for f in found))
    print(f"   {'':8s} {'views':>6s} {'rms px':>8s} {'fx':>9s} {'fy':>9s} {'fx err':>8s} {'fy err':>8s}")
    rows = [("ours", res.images_used, res.rms_px, res.camera.fx, res.camera.fy)]
    if cv is not None:
        rows.append(("OpenCV", sum(found), cv[0], cv[1], cv[2]))
    for name, n, rms, fx, fy in rows:
        print(f"   {name:8s} {n:>4d}/15 {rms:8.4f} {fx:9.3f} {fy:9.3f} {100 * (fx / own['fx'] - 1):+7.3f}% "
              f"{100 * (fy / own['fy'] - 1):+7.3f}%")
    out["robot_cal_tools"] = {"ours_features": ours_n, "opencv_found": found,
                              "rows": [dict(zip(("method", "views", "rms_px", "fx", "fy"), r)) for r in rows],
                              "reference": own}
    return images


def bench_asym(out: dict) -> None:
    from vps_centroid.sim.scene import render_target
    views = []
    for d, tilt, axis, roll, ox, oy in VIEWS:
        rot = rotation_about((0, 0, 1), np.deg2rad(roll))
        if tilt:
            rot = rot @ rotation_about(axis, np.deg2rad(tilt))
        views.append(render_target(TRUE_CAM, ASYM, Pose(rot, np.array([ox, oy, d])), supersample=4).image)
    res = calibrate(views, ASYM)
    i, j = np.divmod(np.arange(ASYM.count), ASYM.cols)
    objp = np.stack([(2 * j + i % 2) * ASYM.pitch_m, i * ASYM.pitch_m, np.zeros(ASYM.count)], axis=1)
    found, cv = opencv_calibrate(views, (ASYM.cols, ASYM.rows), objp, cv2.CALIB_CB_ASYMMETRIC_GRID, (640, 480))
    print("\n2. rendered asymmetric grid (5 x 11, OpenCV's layout), 12 views, true fx 600, k1 -0.25")
    print(f"   {'':8s} {'views':>6s} {'rms px':>8s} {'fx err':>9s} {'k1 err':>8s}")
    rows = [("ours", res.images_used, res.rms_px, res.camera.fx, res.camera.dist[0])]
    if cv is not None:
        rows.append(("OpenCV", sum(found), cv[0], cv[1], float(cv[3][0])))
    for name, n, rms, fx, k1 in rows:
        print(f"   {name:8s} {n:>4d}/12 {rms:8.4f} {100 * (fx / 600 - 1):+8.4f}% {k1 + 0.25:+8.5f}")
    out["asymmetric"] = {"rows": [dict(zip(("method", "views", "rms_px", "fx", "k1"), r)) for r in rows]}


def _time_set(name, images, target, pattern, flags, out: dict, repeats: int = 2) -> None:
    """extract + identify against findCirclesGrid on the same photos, interleaved photo by
    photo after one untimed pass of each over the set (numba's kernels loaded, OpenCV's thread
    pool started): CPU time (process time: all threads of the process) and wall time, median
    over the set ``repeats`` times and the mean of each photo's fastest (the least disturbed
    figure on a loaded machine), and the features each finds."""
    for im in images:
        h, w = im.shape[:2]
        identify(extract(im, polarity="dark"), target, image_size=(w, h))
        cv2.findCirclesGrid(im, pattern, flags=flags)
    ours, cv, ours_w, cv_w, n_ours, n_cv = [], [], [], [], [], []
    for rep in range(repeats):
        for im in images:
            h, w = im.shape[:2]
            c0, t0 = time.process_time(), time.perf_counter()
            ident = identify(extract(im, polarity="dark"), target, image_size=(w, h))
            c1, t1 = time.process_time(), time.perf_counter()
            ok, centres = cv2.findCirclesGrid(im, pattern, flags=flags)
            c2, t2 = time.process_time(), time.perf_counter()
            ours.append(c1 - c0)
            cv.append(c2 - c1)
            ours_w.append(t1 - t0)
            cv_w.append(t2 - t1)
            if rep == 0:
                n_ours.append(len(ident))
                n_cv.append(len(centres) if ok and centres is not None else 0)
    a, b = float(np.median(ours)), float(np.median(cv))
    aw, bw = float(np.median(ours_w)), float(np.median(cv_w))
    # the least disturbed estimate on a loaded machine: each photo's fastest of its repeats, the mean of those
    least = [float(np.mean(np.min(np.reshape(v, (repeats, len(images))), axis=0))) for v in (ours, cv, ours_w, cv_w)]
    print(f"   {name}: extract + identify {1000 * a:.1f} ms CPU ({1000 * aw:.1f} wall), findCirclesGrid "
          f"{1000 * b:.1f} ms CPU ({1000 * bw:.1f} wall): ours / OpenCV = {a / b:.2f} (CPU), {aw / bw:.2f} (wall); "
          f"features found: ours {sum(n_ours)}, OpenCV {sum(n_cv)} over {len(images)} photos")
    print(f"   {'':{len(name)}s}  each photo's fastest of {repeats}, mean: ours {1000 * least[0]:.1f} ms CPU "
          f"({1000 * least[2]:.1f} wall), findCirclesGrid {1000 * least[1]:.1f} ms CPU ({1000 * least[3]:.1f} wall): "
          f"{least[0] / least[1]:.2f} (CPU), {least[2] / least[3]:.2f} (wall)")
    out.setdefault("time", {})[name] = {"ours_cpu_s": a, "opencv_cpu_s": b, "ratio_cpu": a / b, "ours_wall_s": aw,
                                        "opencv_wall_s": bw, "ratio_wall": aw / bw, "features_ours": n_ours,
                                        "features_opencv": n_cv,
                                        "fastest_mean_s": dict(zip(("ours_cpu", "opencv_cpu", "ours_wall",
                                                                    "opencv_wall"), least))}


def bench_time(images, out: dict, repeats: int = 2) -> None:
    load = os.getloadavg()[0]
    threads = cv2.getNumThreads()
    print(f"\n3. time per photo (median of each set {repeats} times, load average {load:.1f} on {os.cpu_count()} "
          f"cores)\n   threads: OpenCV {threads} on both sides (cv2.getNumThreads(): findCirclesGrid's and our "
          f"OpenCV calls); our compiled kernels 1 (numba, no parallel loops); CPU = all threads of the process")
    _time_set("robot_cal_tools 640x480", images, load_target(REPO / "config" / "target_robot_cal_tools_10x10.yaml"),
              (10, 10), cv2.CALIB_CB_SYMMETRIC_GRID, out, repeats)
    hexa = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            for p in sorted((REPO / "data" / "boofcv" / "circle_hexagonal_calib").glob("*.jpg"))]
    if hexa:
        # BoofCV's 24 x 28 hexagonal grid is OpenCV's asymmetric grid of 14 x 24 (every other row shifted)
        _time_set(f"BoofCV hexagonal {hexa[0].shape[1]}x{hexa[0].shape[0]}", hexa,
                  load_target(REPO / "config" / "target_boofcv_hexagonal.yaml"), (14, 24),
                  cv2.CALIB_CB_ASYMMETRIC_GRID, out, repeats)
    out["time"]["load"] = load
    out["time"]["opencv_threads"] = threads


def _profile_sets(images, n_top: int) -> None:
    """cProfile of extract + identify over each photo set (once, after one warm-up pass)."""
    import cProfile
    import pstats

    sets = [("robot_cal_tools", images, load_target(REPO / "config" / "target_robot_cal_tools_10x10.yaml"))]
    hexa = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            for p in sorted((REPO / "data" / "boofcv" / "circle_hexagonal_calib").glob("*.jpg"))]
    if hexa:
        sets.append(("BoofCV hexagonal", hexa, load_target(REPO / "config" / "target_boofcv_hexagonal.yaml")))
    for name, ims, target in sets:
        def run(ims=ims, target=target):
            for im in ims:
                h, w = im.shape[:2]
                identify(extract(im, polarity="dark"), target, image_size=(w, h))
        run()
        prof = cProfile.Profile()
        prof.enable()
        run()
        prof.disable()
        print(f"\n   profile, {name} ({len(ims)} photos; totals over the set):")
        pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(n_top)


def bench_movie(out: dict) -> None:
    target = load_target(REPO / "config" / "target_boofcv_10x8.yaml")
    cap = cv2.VideoCapture(str(REPO / "data" / "boofcv" / "fiducial_circle_regular" / "movie.mp4"))
    n, fails, counts, how = 0, [], [], {}
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        ident = identify(extract(frame, polarity="dark"), target, image_size=(frame.shape[1], frame.shape[0]))
        if not ident:
            fails.append((n, ident.reason))
        counts.append(len(ident))
        how[ident.resolved_by] = how.get(ident.resolved_by, 0) + 1
        n += 1
    print(f"\n4. BoofCV fiducial movie: {n - len(fails)} of {n} frames identified; circles per frame: min "
          f"{min(counts)}, median {np.median(counts):.0f}; resolved by {how}")
    for f in fails[:10]:
        print(f"   frame {f[0]}: {f[1]}")
    out["movie"] = {"frames": n, "identified": n - len(fails), "failures": fails, "resolved_by": how}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="F", help="write the numbers as JSON")
    ap.add_argument("--skip-movie", action="store_true", help="leave out the 630-frame movie")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="after the timing, print the N functions with the most time of extract + identify "
                         "on each photo set (cProfile)")
    ap.add_argument("--repeats", type=int, default=2, metavar="N",
                    help="timed passes over each photo set (default 2; the median over all is printed)")
    ap.add_argument("--opencv-threads", type=int, default=None, metavar="N",
                    help="cv2.setNumThreads(N) for the whole run, both sides (default: OpenCV's own, all cores; "
                         "the live node sets 1, its opencv_threads parameter)")
    args = ap.parse_args(argv)
    if args.profile < 0:
        print("ERROR: --profile must be a count >= 0", file=sys.stderr)
        return 2
    if args.repeats < 1:
        print("ERROR: --repeats must be a count >= 1", file=sys.stderr)
        return 2
    if args.opencv_threads is not None:
        if args.opencv_threads < 1:
            print("ERROR: --opencv-threads must be a count >= 1", file=sys.stderr)
            return 2
        cv2.setNumThreads(args.opencv_threads)
    out: dict = {}
    images = bench_rct(out)
    bench_asym(out)
    bench_time(images, out, args.repeats)
    if args.profile:
        _profile_sets(images, args.profile)
    if not args.skip_movie:
        bench_movie(out)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
