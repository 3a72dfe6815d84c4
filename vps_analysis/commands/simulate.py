"""``vps_analysis simulate``: a simulated recording (rosbag2-compatible MCAP) of a preset.

Topics written (all stamped with the frame's acquisition time; frame_id ``camera``):

``/camera/image_raw``            sensor_msgs/msg/Image, mono8 (or mono16 with ``--encoding``)
``/camera/camera_info``          sensor_msgs/msg/CameraInfo, the camera *model* (plumb_bob);
                                 a ``lens_distortion`` effect is the true lens and is not in it
``/ground_truth/centroids``      sensor_msgs/msg/PointCloud2 in the package's centroid layout
                                 (``vps_analysis.bag.messages``): per visible feature ``id``,
                                 ``x``, ``y`` the true projection of the circle's centre in raw
                                 pixels (through the true lens), ``area`` the projected circle's
                                 area (px^2), ``x_corrected``, ``y_corrected`` the ideal pinhole
                                 projection (pixels of K, no distortion). Electronic image shifts
                                 are not in it (they move the image, not the target).
``/ground_truth/pose``           geometry_msgs/msg/PoseStamped, target frame in the camera
                                 optical frame (m, quaternion)
``/ground_truth/image_shift``    geometry_msgs/msg/Vector3Stamped, ``x``, ``y``: the whole-frame
                                 shift (px) the motion effects applied to this image (sync
                                 wobble, drift, dropout, vibration; line jitter is per line and
                                 not included), ``z`` = 0
``/ground_truth/config``         std_msgs/msg/String, once, first: JSON of the preset, effects
                                 with all parameters, seed, scene and this topic list

The analysis and the gap diagnosis never read ``/ground_truth/*``. ``vps_analysis effects``
lists every effect's parameters with units, ranges and defaults.
Same arguments and seed: byte-identical images.
"""
from __future__ import annotations

import json
import sys

import numpy as np

from vps_centroid.errors import ParameterError
from vps_centroid.sim.build import SceneOptions, build_effects, check_fits
from vps_centroid.sim.build import build_scene as build_scene_from_options
from vps_centroid.sim.effects import EFFECTS
from vps_centroid.sim.presets import PRESETS
from vps_centroid.sim.scene import Scene
from vps_centroid.sim.simulator import Simulator

from ..cli import CliError, write_json

NAME = "simulate"
HELP = "write a simulated recording (MCAP) of a preset video configuration, with ground truth"
DESCRIPTION = __doc__

TOPIC_IMAGE = "/camera/image_raw"
TOPIC_INFO = "/camera/camera_info"
TOPIC_TRUTH = "/ground_truth/centroids"
TOPIC_POSE = "/ground_truth/pose"
TOPIC_SHIFT = "/ground_truth/image_shift"
TOPIC_CONFIG = "/ground_truth/config"
#: log time of the first frame (ns); frame n is at START_NS + n / fps
START_NS = 1_000_000_000


def add_arguments(p) -> None:
    p.add_argument("--preset", default="ideal", help=f"one of {', '.join(PRESETS)} (default ideal)")
    p.add_argument("--effect", action="append", default=[], metavar="NAME:param=value[,param=value]",
                   help="add an effect, or change the preset's effect of that name; NAME:off removes it. "
                        f"Names: {', '.join(sorted(EFFECTS))}; `vps_analysis effects` lists every "
                        "parameter with its unit, range and default")
    p.add_argument("--frames", type=int, required=True, help="number of images")
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--target", metavar="T.yaml", help="target file (default: the packaged 6 x 6)")
    p.add_argument("--radius", type=float, default=15.0, metavar="PX",
                   help="circle radius in the image (px) at --distance, front-on (sets the focal length)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--fps", type=float, default=15.0, help="frame rate (Hz, default 15 as in the paper)")
    p.add_argument("--distance", type=float, default=0.5, help="target distance (m)")
    p.add_argument("--tilt-deg", type=float, default=0.0, help="target tilt (deg)")
    p.add_argument("--tilt-axis", choices=("x", "y"), default="y", help="target-frame axis of the tilt")
    p.add_argument("--offset-px", default="0,0", metavar="DX,DY",
                   help="image offset of the target (px): its sub-pixel placement")
    p.add_argument("--stage-step-mm", type=float, default=None,
                   help="move the target along camera x by this step (a translation stage, section 3.3)")
    p.add_argument("--frames-per-step", type=int, default=50)
    p.add_argument("--plate-level", type=float, default=None, help="8-bit gray of the plate")
    p.add_argument("--circle-level", type=float, default=None, help="8-bit gray of the circles")
    p.add_argument("--blur-px", type=float, default=0.0, metavar="SIGMA",
                   help="optical blur: Gaussian PSF sigma (px) on the irradiance before the pixels sample it "
                        "(default 0: sharp; the presets are tuned sharp)")
    p.add_argument("--encoding", choices=("mono8", "mono16"), default="mono8")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    p.add_argument("--no-truth", action="store_true", help="leave out the /ground_truth topics")
    p.add_argument("--out", required=True, metavar="FILE.mcap")
    p.add_argument("--json", metavar="F", help="write a summary as JSON ('-' for stdout)")


def _check_parameters(name: str, params: dict) -> None:
    """One line naming the valid parameters (with units) when ``params`` has unknown ones."""
    from dataclasses import fields

    from .effects import parameter_names

    bad = sorted(set(params) - {f.name for f in fields(EFFECTS[name])})
    if bad:
        raise ParameterError(f"effect {name} has no parameter {', '.join(bad)}; its parameters: "
                             f"{parameter_names(EFFECTS[name])} (see: vps_analysis effects {name})")


def build_scene(args) -> Scene:
    """The scene of the command-line options (:func:`vps_centroid.sim.build.build_scene`)."""
    try:
        dx, dy = (float(v) for v in str(args.offset_px).split(","))
    except ValueError:
        raise ParameterError(f"--offset-px must be DX,DY in px, got {args.offset_px!r}") from None
    return build_scene_from_options(SceneOptions(
        target_file=args.target, radius_px=args.radius, width=args.width, height=args.height,
        distance_m=args.distance, tilt_deg=args.tilt_deg, tilt_axis=args.tilt_axis, offset_px=(dx, dy),
        stage_step_mm=args.stage_step_mm, frames_per_step=args.frames_per_step, frames=args.frames, fps=args.fps,
        plate_level=args.plate_level, circle_level=args.circle_level, encoding=args.encoding,
        blur_px=args.blur_px))


def config_dict(args, sim: Simulator, preset: str) -> dict:
    s = sim.scene
    return {
        "generator": "vps_analysis simulate",
        "preset": preset,
        "seed": sim.seed,
        "frames": int(args.frames),
        "effects": [e.to_dict() for e in sim.effects],
        "camera_model": s.camera.to_dict(),
        "true_camera": sim.true_camera.to_dict(),
        "target": s.target.to_dict(),
        "fps": s.fps,
        "levels_8bit": list(s.levels),
        # written only when there is a blur, so recordings without one (bags/) keep their bytes
        **({"blur_sigma_px": s.blur_sigma_px} if s.blur_sigma_px else {}),
        "encoding": args.encoding,
        "start_ns": START_NS,
        "topics": {TOPIC_IMAGE: "sensor_msgs/msg/Image", TOPIC_INFO: "sensor_msgs/msg/CameraInfo",
                   TOPIC_TRUTH: "sensor_msgs/msg/PointCloud2 (id, x, y, area, x_corrected, y_corrected)",
                   TOPIC_POSE: "geometry_msgs/msg/PoseStamped",
                   TOPIC_SHIFT: "geometry_msgs/msg/Vector3Stamped (x, y px)"},
    }


def write_recording(sim: Simulator, n_frames: int, path, *, truth: bool = True, compression: str | None = "zstd",
                    config: dict | None = None, progress: bool = False) -> dict:
    """Run ``sim`` for ``n_frames`` and write the MCAP (topics in the module docstring).

    Returns a summary dict (frames, bytes, topics)."""
    from vps_analysis.bag import BagWriter, camera_info_msg, image_msg, pointcloud2, pose_stamped
    from vps_analysis.bag.messages import header, typestore

    types = typestore().types
    s = sim.scene
    K = s.camera
    period_ns = 1e9 / s.fps
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_frames, unit="frame", file=sys.stderr, disable=None, desc="simulate")
    with BagWriter(path, compression=None if compression in (None, "none") else compression) as bag:
        bag.add_topic(TOPIC_IMAGE, "sensor_msgs/msg/Image")
        bag.add_topic(TOPIC_INFO, "sensor_msgs/msg/CameraInfo")
        if truth:
            bag.add_topic(TOPIC_CONFIG, "std_msgs/msg/String")
            bag.add_topic(TOPIC_TRUTH, "sensor_msgs/msg/PointCloud2")
            bag.add_topic(TOPIC_POSE, "geometry_msgs/msg/PoseStamped")
            bag.add_topic(TOPIC_SHIFT, "geometry_msgs/msg/Vector3Stamped")
            bag.write(TOPIC_CONFIG, START_NS, types["std_msgs/msg/String"](data=json.dumps(config or {})))
        ids = s.target.ids
        pinhole_cache: dict[int, np.ndarray] = {}
        v3 = types["geometry_msgs/msg/Vector3"]
        v3s = types["geometry_msgs/msg/Vector3Stamped"]
        for frame in sim.run(n_frames):
            t = START_NS + int(round(frame.index * period_ns))
            bag.write(TOPIC_IMAGE, t, image_msg(frame.image, t))
            bag.write(TOPIC_INFO, t, camera_info_msg(K, t))
            if truth:
                vis = frame.visible
                key = id(frame.pose)
                if key not in pinhole_cache:
                    pc = frame.pose.apply(s.target.points())
                    pinhole_cache.clear()
                    pinhole_cache[key] = np.stack([K.fx * pc[:, 0] / pc[:, 2] + K.cx,
                                                   K.fy * pc[:, 1] / pc[:, 2] + K.cy], axis=1)
                pin = pinhole_cache[key]
                bag.write(TOPIC_TRUTH, t, pointcloud2(ids[vis], frame.centres_px[vis], frame.areas_px2[vis],
                                                      pin[vis], stamp_ns=t))
                bag.write(TOPIC_POSE, t, pose_stamped(frame.pose, t))
                bag.write(TOPIC_SHIFT, t, v3s(header=header(t, "camera"),
                                              vector=v3(x=float(frame.shift_px[0]), y=float(frame.shift_px[1]),
                                                        z=0.0)))
            if bar is not None:
                bar.update(1)
        topics = bag.topics
    if bar is not None:
        bar.close()
    from pathlib import Path
    return {"out": str(path), "frames": int(n_frames), "bytes": Path(path).stat().st_size, "topics": topics}


def run(args) -> int:
    if args.preset not in PRESETS:
        raise CliError(f"unknown preset {args.preset!r}; known: {', '.join(PRESETS)}")
    if args.frames < 1:
        raise CliError(f"--frames must be >= 1, got {args.frames}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    effects = build_effects(args.preset, args.effect, _check_parameters)
    scene = build_scene(args)
    sim = Simulator(scene, effects, seed=args.seed)
    check_fits(sim)
    summary = write_recording(sim, args.frames, args.out, truth=not args.no_truth, compression=args.compression,
                              config=config_dict(args, sim, args.preset), progress=args.frames >= 200)
    summary.update(preset=args.preset, seed=sim.seed, effects=[e.to_dict() for e in effects])
    print(f"wrote {summary['out']}: {args.frames} frames of preset {args.preset} "
          f"({', '.join(e.name for e in effects) or 'no effects'}), seed {sim.seed}, "
          f"{summary['bytes'] / 1e6:.2f} MB")
    write_json(args.json, summary)
    return 0
