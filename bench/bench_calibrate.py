"""Calibration accuracy: ours (weighted centroids, identification, tilt/distortion
compensation) beside OpenCV's findCirclesGrid + calibrateCamera on the same images, in one run.

1. 12 rendered views of a 10 x 8 dark-circle target with known K and D (some tilted up to
   55 deg, some partly outside the image);
2. the 6 real BoofCV photos (data/boofcv/circle_regular_calib), when present.

Run: .venv/bin/python bench/bench_calibrate.py [--supersample 16]
Prints one table per data set; numbers, not pass/fail.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from vps_centroid.calibrate import CalibrationOptions, calibrate
from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.target import Target, load_target

REPO = Path(__file__).resolve().parents[1]
TRUE_CAM = CameraModel(640, 480, 600.0, 600.0, 322.3, 236.8, (-0.25, 0.08, 0.0005, -0.0003, 0.0))
TARGET = Target(rows=8, cols=10, pitch_m=0.025, radius_m=0.0075, polarity="dark")

# (distance m, tilt deg, tilt axis in the target plane, roll deg, offset x, y m)
VIEWS = [
    (0.42, 0, (1, 0, 0), 0, 0.0, 0.0),
    (0.40, 35, (1, 0, 0), 5, 0.0, 0.01),
    (0.40, 35, (-1, 0, 0), -5, 0.0, -0.01),
    (0.40, 35, (0, 1, 0), 3, 0.02, 0.0),
    (0.40, 35, (0, -1, 0), -3, -0.02, 0.0),
    (0.45, 50, (1, 1, 0), 10, 0.0, 0.0),
    (0.45, 50, (1, -1, 0), -10, 0.0, 0.0),
    (0.38, 55, (0, 1, 0), 0, 0.0, 0.0),
    (0.33, 20, (1, 0.5, 0), 0, 0.09, 0.06),      # partly outside the image (bottom right)
    (0.33, 20, (-1, 0.5, 0), 0, -0.09, -0.06),   # partly outside (top left)
    (0.36, 25, (0.3, 1, 0), 0, 0.10, -0.02),     # partly outside (right)
    (0.50, 40, (1, 0.2, 0), 25, -0.03, 0.04),
]


def view_pose(d, tilt, axis, roll, ox, oy) -> Pose:
    r = rotation_about((0, 0, 1), np.deg2rad(roll))
    if tilt:
        r = r @ rotation_about(axis, np.deg2rad(tilt))
    return Pose(r, np.array([ox, oy, d]))


def rendered_views(supersample: int = 8):
    from vps_centroid.sim.scene import render_target
    return [render_target(TRUE_CAM, TARGET, view_pose(*v), supersample=supersample).image for v in VIEWS]


def opencv_calibrate(images, target: Target):
    """findCirclesGrid (symmetric, default blob detector) + calibrateCamera (k3 fixed)."""
    obj = target.points().astype(np.float32)
    found, objs, imgs = [], [], []
    for im in images:
        g = im if im.ndim == 2 else cv2.cvtColor(im, cv2.COLOR_BGR2GRAY)
        if target.polarity == "bright":
            g = 255 - g
        ok, c = cv2.findCirclesGrid(g, (target.cols, target.rows), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        found.append(bool(ok))
        if ok:
            objs.append(obj)
            imgs.append(c)
    if len(objs) < 3:
        return found, None
    size = (images[0].shape[1], images[0].shape[0])
    rms, k, d, _, _ = cv2.calibrateCamera(objs, imgs, size, None, None, flags=cv2.CALIB_FIX_K3)
    return found, (rms, k, d.ravel())


def _row(name, used, n, rms, k, d, truth=None):
    s = f"{name:34s} {used:>2d}/{n:<2d} rms {rms:7.4f} px  fx {k[0]:9.3f} fy {k[1]:9.3f} cx {k[2]:8.3f} " \
        f"cy {k[3]:8.3f}  k1 {d[0]:+.5f} k2 {d[1]:+.5f}"
    if truth is not None:
        s += (f"  | dfx {100 * (k[0] / truth.fx - 1):+.4f} % dfy {100 * (k[1] / truth.fy - 1):+.4f} % "
              f"dk1 {d[0] - truth.dist[0]:+.5f}")
    return s


def report(images, target, truth=None, title=""):
    print(f"\n== {title}")
    for est in ("weighted", "binary", "ellipse"):
        for comp in (True, False):
            t0 = time.perf_counter()
            r = calibrate(images, target, CalibrationOptions(estimator=est, compensate=comp))
            dt = time.perf_counter() - t0
            if not r:
                print(f"ours {est} comp={comp}: {r.reason}")
                continue
            c = r.camera
            print(_row(f"ours {est:8s} compensate={comp!s:5}", r.images_used, len(images), r.rms_px,
                       (c.fx, c.fy, c.cx, c.cy), c.dist, truth) + f"  ({dt:.1f} s)")
    found, cal = opencv_calibrate(images, target)
    if cal is None:
        print(f"OpenCV findCirclesGrid found {sum(found)}/{len(images)}: too few to calibrate")
    else:
        rms, k, d = cal
        print(_row("OpenCV findCirclesGrid+calibrate", sum(found), len(images), rms,
                   (k[0, 0], k[1, 1], k[0, 2], k[1, 2]), d, truth))
    print("OpenCV found the grid in images:", [i for i, f in enumerate(found) if f])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--supersample", type=int, default=8)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    views = rendered_views(args.supersample)
    print(f"rendered {len(views)} views in {time.perf_counter() - t0:.1f} s; true camera {TRUE_CAM}")
    report(views, TARGET, TRUE_CAM, "12 rendered views, known K and D")
    photos = sorted((REPO / "data" / "boofcv" / "circle_regular_calib").glob("image*.jpg"))
    if photos:
        imgs = [cv2.imread(str(p)) for p in photos]
        report(imgs, load_target(REPO / "config" / "target_boofcv_10x8.yaml"), None,
               f"{len(imgs)} BoofCV photos (Sony DSC-HX5V, 640x480 JPEG)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
