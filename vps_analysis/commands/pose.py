"""``vps_analysis pose RECORDING --target T.yaml``: per-frame and block-averaged poses of the
target from a recording, with the same code the live node uses
(:class:`vps_centroid.pose.PoseTracker`: extract, identify, pose with tilt and distortion
compensation, block averaging with an effective-sample-size covariance).

Poses are the target frame in the camera optical frame; covariances are 6 x 6 in the order
of geometry_msgs/PoseWithCovariance (x, y, z m; rotations about the camera's x, y, z rad).
Times are seconds from the recording's first frame.
"""
from __future__ import annotations

import sys

import numpy as np

from vps_centroid.calibrate import read_camera_yaml
from vps_centroid.errors import ParameterError
from vps_centroid.extract import ESTIMATORS, ExtractOptions, extract
from vps_centroid.pose import PoseOptions, PoseTracker
from vps_centroid.target import load_target

from ..cli import CliError, write_json

NAME = "pose"
HELP = "per-frame and block-averaged target poses (with covariances) from a recording"


def add_arguments(p) -> None:
    p.add_argument("recording", metavar="RECORDING", help=".mcap file or rosbag2 directory")
    p.add_argument("--target", metavar="T.yaml", help="target file (default: the packaged 6 x 6)")
    p.add_argument("--estimator", choices=ESTIMATORS, default="weighted")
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


def poses_of_recording(args, *, progress: bool = True) -> dict:
    """The poses of ``args.recording`` with this command's options: the ``--json`` dict. Used by
    ``run`` and ``batch``."""
    from ..bag import open_bag

    if args.block_size < 3:
        raise ParameterError(f"--block-size must be >= 3, got {args.block_size}")
    target = load_target(args.target)
    bag = open_bag(args.recording)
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
           "frame": "target in the camera optical frame (x right, y down, z forward); m, rad"}
    return out


def run(args) -> int:
    out = poses_of_recording(args)
    frames, averaged = out["frames"], out["averaged"]
    with_pose = [f for f in frames if f["position"] is not None]
    write_json(args.json, out)
    if args.json != "-":
        print(f"{len(frames)} frames, {len(with_pose)} with a pose, {len(averaged)} averaged blocks of "
              f"{args.block_size}")
        if with_pose:
            pos = np.array([f["position"] for f in with_pose])
            rms = np.array([f["reprojection_rms_px"] for f in with_pose])
            sd = np.sqrt(np.median([np.diag(f["covariance"])[:3] for f in with_pose], axis=0))
            print(f"mean position {np.round(pos.mean(axis=0), 5).tolist()} m, frame-to-frame std "
                  f"{np.round(pos.std(axis=0) * 1e3, 4).tolist()} mm, reported per-frame std "
                  f"{np.round(sd * 1e3, 4).tolist()} mm, median reprojection rms {np.median(rms):.4f} px")
        reasons = {}
        for f in frames:
            if f.get("reason"):
                reasons[f["reason"]] = reasons.get(f["reason"], 0) + 1
        for r, c in sorted(reasons.items(), key=lambda kv: -kv[1]):
            print(f"no pose in {c} frames: {r}")
    if not with_pose:
        raise CliError(f"no frame gave a pose (first reason: {frames[0].get('reason')})")
    return 0
