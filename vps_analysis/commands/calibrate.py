"""``vps_analysis calibrate IMAGES... --target T.yaml --out camera.yaml``: camera intrinsics
and distortion (plumb_bob or rational_polynomial) from circle-grid photos (rectangular,
asymmetric or hexagonal grids), with our centroids, identification (partial views allowed)
and tilt/distortion compensation (:mod:`vps_centroid.calibrate`).

Exit status 0 with a calibration (warnings, when the views are weak, on stderr), 1 when the
sanity check refuses the fit (the reason in words; nothing written), 2 on bad input."""
from __future__ import annotations

import sys
from pathlib import Path

from vps_centroid.calibrate import MODELS, CalibrationOptions, ImageCalibration, calibrate, write_camera_yaml
from vps_centroid.errors import InvalidImageError
from vps_centroid.extract import ESTIMATORS
from vps_centroid.image import read_image_file
from vps_centroid.target import load_target

from ..cli import CliError, write_json

NAME = "calibrate"
HELP = "calibrate a camera (K, distortion) from circle-grid photos; writes camera_calibration_parsers YAML"


def add_arguments(p) -> None:
    p.add_argument("images", nargs="+", metavar="IMAGE", help="photos of the circle grid, all one size")
    p.add_argument("--target", metavar="T.yaml",
                   help="target file (rows, cols, pitch, radius, polarity, grid, markers)")
    p.add_argument("--out", metavar="camera.yaml", required=True,
                   help="where to write the calibration (the YAML ROS camera drivers load)")
    p.add_argument("--camera-name", default="camera", help="camera_name in the YAML")
    p.add_argument("--estimator", choices=ESTIMATORS, default="weighted")
    p.add_argument("--polarity", choices=("bright", "dark", "auto"), help="default: the target's")
    p.add_argument("--threshold", default="auto",
                   help="gray level for every image, or 'auto' (midway, from each circle's neighbourhood)")
    p.add_argument("--model", choices=MODELS, default="plumb_bob", help="distortion model")
    p.add_argument("--no-compensate", action="store_true",
                   help="do not remove the tilt and distorted-blob centroid offsets")
    k3 = p.add_mutually_exclusive_group()
    k3.add_argument("--k3", action="store_true", help="fit k3 (default for rational_polynomial)")
    k3.add_argument("--fix-k3", action="store_true", help="keep k3 = 0 (default for plumb_bob)")
    p.add_argument("--fix-tangential", action="store_true", help="keep p1 = p2 = 0")
    p.add_argument("--max-rms", type=float, default=CalibrationOptions.max_rms_px, metavar="PX",
                   help="refuse a fit whose residual RMS is above this (default %(default)s px)")
    p.add_argument("--plots", metavar="DIR",
                   help="write coverage.png (where the points fell, per view) and residuals.png (per view)")
    p.add_argument("--json", metavar="F", help="write the result as JSON to F ('-' for stdout)")


def _threshold(text: str):
    if text == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"--threshold must be 'auto' or a gray level, got {text!r}") from None
    if not value >= 0:
        raise CliError(f"--threshold must be a gray level >= 0, got {text!r}")
    return value


def run(args) -> int:
    target = load_target(args.target)
    fix_k3 = args.fix_k3 or (args.model == "plumb_bob" and not args.k3)
    if not args.max_rms > 0:
        raise CliError(f"--max-rms must be > 0 px, got {args.max_rms!r}")
    opts = CalibrationOptions(estimator=args.estimator, polarity=args.polarity, threshold=_threshold(args.threshold),
                              compensate=not args.no_compensate, fix_k3=fix_k3, model=args.model,
                              fix_tangential=args.fix_tangential, max_rms_px=args.max_rms)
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
    if res is not None and res.camera is not None and args.plots:
        out["plots"] = [str(p) for p in write_plots(res, Path(args.plots))]
    write_json(args.json, out)
    if args.json != "-":
        for im in per:
            state = f"used, rms {im.rms_px:.3f} px" if im.used else f"not used: {im.reason}"
            how = " (placed by the other views' calibration)" if im.resolved_by == "calibration" else ""
            print(f"{im.name}: {im.features} circles, {state}{how}")
    if res is None or res.camera is None:
        raise CliError(f"no calibration: {res.reason if res is not None else 'no readable images'}")
    if args.json != "-":
        c, s = res.camera, res.std
        print(f"{res.images_used}/{len(args.images)} images used, rms {res.rms_px:.4f} px, "
              f"points cover {100 * res.coverage:.0f} % of the image")
        print(f"fx {c.fx:.3f} +- {s['fx']:.3f}  fy {c.fy:.3f} +- {s['fy']:.3f}  "
              f"cx {c.cx:.3f} +- {s['cx']:.3f}  cy {c.cy:.3f} +- {s['cy']:.3f} px")
        names_d = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")[: len(c.dist)]
        print(f"D ({' '.join(names_d)}) " + " ".join(f"{v:+.5f}" for v in c.dist)
              + "  +- " + " ".join(f"{s.get(n, float('nan')):.5f}" for n in names_d))
        if res:
            print(f"wrote {args.out}")
    for w in res.warnings:
        print(f"WARNING: {w}", file=sys.stderr)
    if res.refused:
        print(f"ERROR: calibration refused: {res.reason}", file=sys.stderr)
        return 1
    return 0


def write_plots(res, out_dir: Path) -> list:
    """coverage.png: every view's points over the image frame; residuals.png: each view's
    RMS and its residual vectors (scaled)."""
    from ..plotting import new_figure, plt, save_figure
    cam = res.camera
    used = [im for im in res.images if im.used and im.image_xy is not None]
    fig, ax = new_figure(7.0, 7.0 * cam.height / cam.width + 0.6)
    for im in used:
        ax.plot(im.image_xy[:, 0], im.image_xy[:, 1], ".", ms=3, label=Path(im.name).name)
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_title(f"where the points fell ({len(used)} views; {100 * res.coverage:.0f} % of 16 x 12 cells)")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px)")
    if len(used) <= 20:
        ax.legend(fontsize=6, ncol=2, loc="upper right")
    paths = [save_figure(fig, out_dir / "coverage.png")]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11.0, 4.5), dpi=110)
    a1.bar(range(len(used)), [im.rms_px for im in used])
    a1.axhline(res.rms_px, color="k", lw=0.8, ls="--", label=f"overall {res.rms_px:.3f} px")
    a1.set_xticks(range(len(used)), [Path(im.name).stem for im in used], rotation=90, fontsize=6)
    a1.set_ylabel("residual RMS (px)")
    a1.set_title("per view")
    a1.legend(fontsize=7)
    scale = 0.1 * min(cam.width, cam.height) / max(max(float(abs(im.residual_px).max()) for im in used), 1e-9)
    for im in used:
        a2.quiver(im.image_xy[:, 0], im.image_xy[:, 1], im.residual_px[:, 0] * scale, -im.residual_px[:, 1] * scale,
                  angles="xy", scale_units="xy", scale=1, width=0.002)
    a2.set_xlim(-0.5, cam.width - 0.5)
    a2.set_ylim(cam.height - 0.5, -0.5)
    a2.set_aspect("equal")
    a2.set_title(f"residuals x {scale:.0f}")
    paths.append(save_figure(fig, out_dir / "residuals.png"))
    return paths
