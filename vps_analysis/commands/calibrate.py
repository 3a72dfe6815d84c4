"""``vps_analysis calibrate IMAGES... --target T.yaml --out camera.yaml``: camera intrinsics
and plumb_bob distortion from circle-grid photos, with our centroids, identification (partial
views allowed) and tilt/distortion compensation (:mod:`vps_centroid.calibrate`)."""
from __future__ import annotations

import sys
from pathlib import Path

from vps_centroid.calibrate import CalibrationOptions, ImageCalibration, calibrate, write_camera_yaml
from vps_centroid.errors import InvalidImageError
from vps_centroid.extract import ESTIMATORS
from vps_centroid.image import read_image_file
from vps_centroid.target import load_target

from ..cli import CliError, write_json

NAME = "calibrate"
HELP = "calibrate a camera (K, plumb_bob D) from circle-grid photos; writes camera_calibration_parsers YAML"


def add_arguments(p) -> None:
    p.add_argument("images", nargs="+", metavar="IMAGE", help="photos of the circle grid, all one size")
    p.add_argument("--target", metavar="T.yaml", help="target file (rows, cols, pitch, radius, polarity)")
    p.add_argument("--out", metavar="camera.yaml", required=True,
                   help="where to write the calibration (the YAML ROS camera drivers load)")
    p.add_argument("--camera-name", default="camera", help="camera_name in the YAML")
    p.add_argument("--estimator", choices=ESTIMATORS, default="weighted")
    p.add_argument("--polarity", choices=("bright", "dark", "auto"), help="default: the target's")
    p.add_argument("--no-compensate", action="store_true",
                   help="do not remove the tilt and distorted-blob centroid offsets")
    p.add_argument("--k3", action="store_true", help="fit k3 too (default: k3 = 0)")
    p.add_argument("--json", metavar="F", help="write the result as JSON to F ('-' for stdout)")


def run(args) -> int:
    target = load_target(args.target)
    opts = CalibrationOptions(estimator=args.estimator, polarity=args.polarity,
                              compensate=not args.no_compensate, fix_k3=not args.k3)
    images, names, unreadable = [], [], []
    for path in args.images:
        try:
            img = read_image_file(path)
        except InvalidImageError as exc:
            why = "no such file" if not Path(path).exists() else str(exc)
            unreadable.append(ImageCalibration(path, False, why, 0))
            continue
        images.append(img)
        names.append(path)
    print(f"calibrating from {len(images)} images ({len(unreadable)} unreadable)", file=sys.stderr)
    res = calibrate(images, target, opts, names=names) if images else None
    order = {p: k for k, p in enumerate(args.images)}
    per = sorted(list(res.images if res is not None else ()) + unreadable, key=lambda im: order[im.name])
    out = res.to_dict() if res is not None else {"images_used": 0, "rms_px": None, "camera": None, "std": {}}
    out["images"] = [im.to_dict() for im in per]
    out["target"] = target.to_dict()
    out["estimator"] = args.estimator
    out["compensated"] = not args.no_compensate
    if res:
        write_camera_yaml(args.out, res.camera, camera_name=args.camera_name)
        out["yaml"] = args.out
    write_json(args.json, out)
    if args.json != "-":
        for im in per:
            state = f"used, rms {im.rms_px:.3f} px" if im.used else f"not used: {im.reason}"
            print(f"{im.name}: {im.features} circles, {state}")
    if not res:
        raise CliError(f"no calibration: {res.reason if res is not None else 'no readable images'}")
    if args.json != "-":
        c, s = res.camera, res.std
        print(f"{res.images_used}/{len(args.images)} images used, rms {res.rms_px:.4f} px")
        print(f"fx {c.fx:.3f} +- {s['fx']:.3f}  fy {c.fy:.3f} +- {s['fy']:.3f}  "
              f"cx {c.cx:.3f} +- {s['cx']:.3f}  cy {c.cy:.3f} +- {s['cy']:.3f} px")
        print("D (k1 k2 p1 p2 k3) " + " ".join(f"{v:+.5f}" for v in c.dist)
              + "  +- " + " ".join(f"{s[n]:.5f}" for n in ("k1", "k2", "p1", "p2", "k3")))
        print(f"wrote {args.out}")
    return 0
