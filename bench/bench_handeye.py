"""Hand-eye on rendered sequences: accuracy against the known transforms, and the reported
covariance against the scatter over seeds; OpenCV's five closed forms beside ours on the same
detections.

Each seed: 20 random wrist poses keeping the 6 x 6 target in view (0.4-0.6 m, tilt <= 25 deg,
roll <= 15 deg), rendered by the simulator with gray noise of 1 gray level, weighted
centroids with tilt compensation, then ``calibrate_hand_eye``. The poses change with the seed,
so the scatter holds every error the covariance claims to describe.

Run: nice -n 10 .venv/bin/python bench/bench_handeye.py [--seeds 20] [--supersample 16] [--json F]
Prints per seed errors and the variance ratios; numbers, not pass/fail.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from vps_centroid.camera import CameraModel
from vps_centroid.geometry import Pose, rotation_about
from vps_centroid.handeye import CLOSED_FORMS, calibrate_hand_eye, inverse, pose_error, view_from_image
from vps_centroid.sim.effects import GrayNoise
from vps_centroid.sim.robot import render_sequence, viewing_poses
from vps_centroid.target import load_target

CAMERA = CameraModel(640, 480, 800.0, 800.0, 319.5, 239.5)
WRIST_T_CAMERA = Pose(rotation_about((0.2, 0.3, 1.0), math.radians(80.0)), [0.03, -0.05, 0.12])
BASE_T_TARGET = Pose(rotation_about((1.0, 0.0, 0.1), math.radians(170.0)), [0.7, 0.1, 0.05])


def one_seed(seed: int, *, n_poses: int = 20, supersample: int = 16, sigma_gray: float = 1.0, mount="wrist"):
    """(result, 12 errors: X dt m, X drot rad, Y dt, Y drot; per closed form its 12 errors)."""
    target = load_target()
    cams = viewing_poses(n_poses, seed)
    if mount == "wrist":
        robot = [BASE_T_TARGET.compose(inverse(t)).compose(inverse(WRIST_T_CAMERA)) for t in cams]
    else:   # X = base_T_camera, Y = wrist_T_target: base_T_wrist = X T Y^-1
        robot = [WRIST_T_CAMERA.compose(t).compose(inverse(BASE_T_TARGET)) for t in cams]
    frames = render_sequence(CAMERA, target, cams, effects=[GrayNoise(sigma_gray=sigma_gray)], seed=seed,
                             supersample=supersample)
    views = [view_from_image(str(k), b, f.image, target, CAMERA) for k, (f, b) in enumerate(zip(frames, robot))]
    res = calibrate_hand_eye(views, target.points(), CAMERA, mount=mount)
    err = np.concatenate([*pose_error(WRIST_T_CAMERA, res.x), *pose_error(BASE_T_TARGET, res.y)])
    forms = {}
    for c in res.closed_forms:
        if c.x is not None:
            forms[c.method] = np.concatenate([*pose_error(WRIST_T_CAMERA, c.x), *pose_error(BASE_T_TARGET, c.y)])
    return res, err, forms


def _norms(e):
    return (1e3 * np.linalg.norm(e[0:3]), math.degrees(np.linalg.norm(e[3:6])),
            1e3 * np.linalg.norm(e[6:9]), math.degrees(np.linalg.norm(e[9:12])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0, help="seeds first..first+seeds-1 (to split a run)")
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--supersample", type=int, default=16)
    ap.add_argument("--mount", choices=("wrist", "static"), default="wrist")
    ap.add_argument("--json", metavar="F")
    a = ap.parse_args(argv)
    errs, covs, forms_all, rows = [], [], {m: [] for m in CLOSED_FORMS}, []
    t0 = time.perf_counter()
    for s in range(a.first_seed, a.first_seed + a.seeds):
        res, e, forms = one_seed(s, n_poses=a.poses, supersample=a.supersample, mount=a.mount)
        errs.append(e)
        covs.append(res.covariance)
        for m, fe in forms.items():
            forms_all[m].append(fe)
        xt, xr, yt, yr = _norms(e)
        rows.append({"seed": s, "errors": e.tolist(), "variances": np.diag(res.covariance).tolist(),
                     "used": res.used, "rms_px": res.rms_px, "x_mm": xt, "x_deg": xr, "y_mm": yt,
                     "y_deg": yr, "closed_forms_rms_px": {c.method: c.rms_px for c in res.closed_forms}})
        print(f"seed {s:2d}: {res.used} images, RMS {res.rms_px:.4f} px; X {xt:.4f} mm {xr:.5f} deg; "
              f"Y {yt:.4f} mm {yr:.5f} deg  ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    errs, covs = np.array(errs), np.array(covs)
    var = np.diagonal(covs, 0, 1, 2)
    ratio = np.mean(errs ** 2, axis=0) / np.mean(var, axis=0)
    pooled = float(np.mean(errs ** 2 / var))
    mahal = float(np.mean([e @ np.linalg.solve(c, e) for e, c in zip(errs, covs)]) / 12)
    names = [f"{w} {a}" for w in ("X", "Y") for a in ("tx", "ty", "tz", "rx", "ry", "rz")]
    print("\nobserved / reported variance per parameter (seeds: %d)" % a.seeds)
    for n, r in zip(names, ratio):
        print(f"  {n}: {r:.2f}")
    print(f"pooled over the 12: {pooled:.3f}; mean Mahalanobis / 12: {mahal:.3f}")
    worst = np.max(np.array([_norms(e) for e in errs]), axis=0)
    print(f"largest error over seeds: X {worst[0]:.4f} mm {worst[1]:.5f} deg, Y {worst[2]:.4f} mm {worst[3]:.5f} deg")
    print("\nmethod       X mm (median, max)   X deg            Y mm             Y deg")
    table = {}
    for m, fe in [("ours", list(errs))] + list(forms_all.items()):
        if not fe:
            continue
        n = np.array([_norms(e) for e in fe])
        med, mx = np.median(n, axis=0), np.max(n, axis=0)
        table[m] = {"median": med.tolist(), "max": mx.tolist()}
        print(f"{m:11s} " + "  ".join(f"{med[k]:.4f},{mx[k]:.4f}" for k in range(4)))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"seeds": rows, "variance_ratio": dict(zip(names, ratio.tolist())), "pooled": pooled,
                       "mahalanobis_per_dof": mahal, "errors_norms": table, "supersample": a.supersample,
                       "mount": a.mount}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
