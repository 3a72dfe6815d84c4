"""``vps_analysis pose RECORDING --target T.yaml``: per-frame and block-averaged poses of the
target from a recording, with the same code the live node uses
(:class:`vps_centroid.pose.PoseTracker`: extract, identify, pose with tilt and distortion
compensation, block averaging with an effective-sample-size covariance).

Poses are the target frame in the camera optical frame; covariances are 6 x 6 in the order
of geometry_msgs/PoseWithCovariance (x, y, z m; rotations about the camera's x, y, z rad).
Times are seconds from the recording's first frame.
"""
from __future__ import annotations

import math
import sys

from ..cli import CliError, add_estimator_argument, require_path, write_json
from ._recording import add_salvage_option, print_notes, salvage_of

NAME = "pose"
HELP = "per-frame and block-averaged target poses (with covariances) from a recording"


def add_arguments(p) -> None:
    p.add_argument("recording", metavar="RECORDING", help=".mcap file or rosbag2 directory")
    p.add_argument("--target", metavar="T.yaml", help="target file (default: the packaged 6 x 6)")
    add_estimator_argument(p, default="weighted")
    p.add_argument("--polarity", choices=("bright", "dark", "auto"), help="default: the target's")
    p.add_argument("--image-topic", help="image topic (default: the recording's sensor_msgs/msg/Image)")
    p.add_argument("--camera-info-topic", help="CameraInfo topic (default: found by type)")
    p.add_argument("--camera", metavar="camera.yaml",
                   help="use this calibration (camera_calibration_parsers YAML) instead of CameraInfo")
    p.add_argument("--block-size", type=int, default=32, help="frames per averaged pose (section 3.2.2's M)")
    p.add_argument("--sigma-px", type=float, help="centroid noise std (px); default: from the residuals")
    p.add_argument("--common-shift-sigma-px", type=float, default=0.0,
                   help="std of a whole-image shift per frame (sync, vibration) to include in the "
                        "per-frame covariance (px; default 0: residuals cannot see it)")
    p.add_argument("--no-compensate", action="store_true", help="no tilt/distortion centroid correction")
    p.add_argument("--max-frames", type=int, help="stop after this many frames")
    p.add_argument("--json", metavar="F", help="write the poses as JSON to F ('-' for stdout)")
    add_salvage_option(p)


def _frame_dict(t, step) -> dict:
    e = step.estimate
    d = {"t": t, "features": int(len(step.identification)), "resolved_by": step.identification.resolved_by}
    if e:
        d.update(position=e.position_m.tolist(), orientation=e.quaternion.tolist(),
                 reprojection_rms_px=e.reprojection_rms_px, covariance=e.covariance.tolist(),
                 sigma_px=e.sigma_px, block_restarted=step.block_restarted)
    else:
        d.update(position=None, orientation=None, reprojection_rms_px=None, covariance=None, reason=e.reason)
    return d


def decimals_for(uncertainty_mm: float) -> int:
    """Decimals (in mm) that show two significant digits of ``uncertainty_mm``: 0.02 mm
    gives 3 (0.001 mm); a zero or unknown uncertainty gives 4 (0.1 um)."""
    if not (uncertainty_mm > 0 and math.isfinite(uncertainty_mm)):
        return 4
    return max(0, min(6, math.floor(-math.log10(uncertainty_mm)) + 2))


#: a per-frame std this many times below (or above) the frame-to-frame scatter gets a warning
STD_MISMATCH = 3.0


def summary_lines(frames: list[dict], averaged: list[dict], block_size: int,
                  estimator: str) -> tuple[list[str], list[str]]:
    """(lines, warnings): positions with a precision matching their uncertainty; the
    frame-to-frame scatter, the per-frame covariance and the block covariance side by
    side; a warning when the per-frame std does not describe the scatter (issue 4: the
    per-frame covariance comes from one frame's residuals)."""
    import numpy as np

    with_pose = [f for f in frames if f["position"] is not None]
    lines = [f"{len(frames)} frames, {len(with_pose)} with a pose, {len(averaged)} averaged blocks of "
             f"{block_size} ({estimator} centroids)"]
    warn: list[str] = []
    if not with_pose:
        return lines, warn
    pos = np.array([f["position"] for f in with_pose]) * 1e3                       # mm
    rms = np.array([f["reprojection_rms_px"] for f in with_pose])
    per_frame = np.sqrt(np.median([np.diag(f["covariance"])[:3] for f in with_pose], axis=0)) * 1e3
    scatter = pos.std(axis=0, ddof=1) if len(pos) > 1 else np.full(3, np.nan)
    known = scatter[np.isfinite(scatter) & (scatter > 0)]
    unc = float(known.min()) if known.size else float(per_frame.min())
    d = decimals_for(unc)
    fmt = lambda v: "n/a" if not np.isfinite(v) else f"{v + 0.0:.{d}f}"  # noqa: E731
    row = lambda label, vals: f"  {label:<34}" + " ".join(f"{fmt(v):>{d + 5}}" for v in vals)  # noqa: E731
    mean = ", ".join(fmt(v) for v in pos.mean(axis=0))
    lines.append(f"mean position x, y, z: {mean} mm (target origin in the camera optical frame; "
                 f"{10.0 ** -d:g} mm resolution for a {unc:.2g} mm uncertainty)")
    lines.append(f"{'std of the position (mm)':<36}" + " ".join(f"{k:>{d + 5}}" for k in "xyz"))
    lines.append(row("frame-to-frame scatter", scatter))
    lines.append(row("reported per frame (median)", per_frame))
    if averaged:
        blk = np.sqrt(np.median([np.diag(a["covariance"])[:3] for a in averaged], axis=0)) * 1e3
        naive = np.sqrt(np.median([np.diag(a["naive_covariance"])[:3] for a in averaged], axis=0)) * 1e3
        lines.append(row(f"reported per block of {block_size} (median)", blk))
        lines.append(row("  naive: block scatter / sqrt(M)", naive))
        if len(averaged) >= 3:
            bm = np.array([a["position"] for a in averaged]) * 1e3
            lines.append(row(f"scatter of the {len(averaged)} block means", bm.std(axis=0, ddof=1)))
    lines.append(f"median reprojection rms {np.median(rms):.4f} px")
    ok = np.isfinite(scatter) & (scatter > 0) & (per_frame > 0)
    if ok.any() and len(pos) >= 10:
        ratio = scatter[ok] / per_frame[ok]
        hi, lo = float(ratio.max()), float(ratio.min())
        if hi > STD_MISMATCH:
            warn.append(f"the reported per-frame std is up to {hi:.0f}x below the frame-to-frame scatter: "
                         "motion shared by all circles (sync wobble, vibration, drift) leaves no residual, "
                         "so the per-frame covariance cannot see it; use the block covariance, or give "
                         "--common-shift-sigma-px")
        if lo < 1.0 / STD_MISMATCH:
            why = ("the binary estimator's residual is mostly its fixed quantization error, the same in "
                   "every frame" if estimator == "binary" else "the residual is mostly a fixed error, the "
                   "same in every frame")
            warn.append(f"the reported per-frame std is up to {1 / lo:.0f}x above the frame-to-frame "
                        f"scatter: {why}; it is the error of one frame's pose, not its repeatability")
    return lines, warn


def poses_of_recording(args, *, progress: bool = True) -> dict:
    """The poses of ``args.recording`` with this command's options: the ``--json`` dict. Used by
    ``run`` and ``batch``."""
    require_path(args.recording)
    if args.block_size < 3:
        raise CliError(f"--block-size must be >= 3, got {args.block_size}")
    from vps_centroid.calibrate import read_camera_yaml
    from vps_centroid.extract import ExtractOptions, extract
    from vps_centroid.pose import PoseOptions, PoseTracker
    from vps_centroid.target import load_target

    from ..bag import open_bag

    target = load_target(args.target)
    bag = open_bag(args.recording, salvage=salvage_of(args))
    camera = read_camera_yaml(args.camera) if args.camera else bag.camera_info(args.camera_info_topic)
    ex = ExtractOptions(estimator=args.estimator, polarity=args.polarity or target.polarity)
    popts = PoseOptions(sigma_px=args.sigma_px, compensate_tilt=not args.no_compensate,
                        compensate_distortion=not args.no_compensate,
                        common_shift_sigma_px=args.common_shift_sigma_px)
    tracker = PoseTracker(target, camera, popts, block_size=args.block_size)
    frames, averaged = [], []
    t0 = None
    try:
        from tqdm import tqdm
        it = tqdm(bag.images(args.image_topic), desc="pose", unit="frame", file=sys.stderr,
                  disable=None if progress else True)
    except ImportError:                                      # pragma: no cover
        it = bag.images(args.image_topic)
    for n, fr in enumerate(it):
        if args.max_frames is not None and n >= args.max_frames:
            break
        if (fr.image.shape[1], fr.image.shape[0]) != (camera.width, camera.height):
            raise CliError(f"frame {n} is {fr.image.shape[1]}x{fr.image.shape[0]} but the camera is "
                           f"{camera.width}x{camera.height}")
        t0 = fr.stamp_ns if t0 is None else t0
        t = (fr.stamp_ns - t0) * 1e-9
        step = tracker.process(extract(fr.image, ex), stamp_s=t)
        frames.append(_frame_dict(t, step))
        if step.averaged is not None:
            averaged.append(step.averaged.to_dict())
    if not frames:
        raise CliError(f"{args.recording}: no image frames")
    out = {"recording": str(args.recording), "target": target.to_dict(), "estimator": args.estimator,
           "block_size": args.block_size, "camera": camera.to_dict(), "frames": frames, "averaged": averaged,
           "covariance_order": ["x", "y", "z", "rot_x", "rot_y", "rot_z"],
           "frame": "target in the camera optical frame (x right, y down, z forward); m, rad",
           "notes": print_notes(bag), "skipped_chunks": bag.skipped}
    return out


def run(args) -> int:
    out = poses_of_recording(args)
    frames, averaged = out["frames"], out["averaged"]
    with_pose = [f for f in frames if f["position"] is not None]
    write_json(args.json, out)
    if args.json != "-":
        lines, warn = summary_lines(frames, averaged, args.block_size, args.estimator)
        print("\n".join(lines))
        for w in warn:
            print(f"WARNING: {w}", file=sys.stderr)
        reasons = {}
        for f in frames:
            if f.get("reason"):
                reasons[f["reason"]] = reasons.get(f["reason"], 0) + 1
        for r, c in sorted(reasons.items(), key=lambda kv: -kv[1]):
            print(f"no pose in {c} frames: {r}")
    if not with_pose:
        raise CliError(f"no frame gave a pose (first reason: {frames[0].get('reason')})")
    return 0
