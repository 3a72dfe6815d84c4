"""``vps_analysis handeye DATA``: hand-eye calibration of a wrist camera (or a static camera
seeing a target on the wrist) from photos with robot poses, or from a recording with a
robot pose topic (:mod:`vps_centroid.handeye`).

DATA is
- a folder in robot_cal_tools' layout: ``cal_data.yaml`` listing ``{pose: poses/N.yaml,
  image: images/N.png}``, each pose ``x, y, z, qx, qy, qz, qw`` (base_T_wrist); the
  intrinsics from ``--camera`` or the folder's ``camera_intr_calibrated.yaml`` /
  ``camera_intr.yaml``; the target from ``--target`` or the folder's ``target.yaml``
  (rows, cols, spacing; dot radius a quarter of the spacing);
- or an ``.mcap`` recording (or rosbag2 folder) with images, CameraInfo and the robot's
  ``geometry_msgs/PoseStamped`` on ``--robot-topic`` (base_T_wrist), interpolated to every
  image stamp.

Output: both transforms with their standard deviations, the chain's reprojection RMS per
image and overall beside OpenCV's five closed forms on the same detections, the robot's
pose error the camera implies per image, and the rejected images with their reasons.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..cli import CliError, write_json

# choices as vps_centroid.extract.ESTIMATORS, .handeye.MOUNTS and .CLOSED_FORMS (checked by a test):
# written out so that listing and --help import nothing heavy (the CLI starts lazily)
ESTIMATOR_CHOICES = ("binary", "weighted", "ellipse")
MOUNT_CHOICES = ("wrist", "static")
CLOSED_FORM_CHOICES = ("tsai", "park", "horaud", "andreff", "daniilidis")

NAME = "handeye"
HELP = "hand-eye calibration (camera on the wrist, or static) from photos + robot poses or a recording"
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    p.add_argument("data", metavar="DATA", help="cal_data.yaml folder, or .mcap recording / rosbag2 folder")
    p.add_argument("--mount", choices=MOUNT_CHOICES, default="wrist",
                   help="wrist: camera on the wrist, target fixed (default); static: camera fixed, target on the wrist")
    p.add_argument("--target", metavar="T.yaml", help="target file (default: the folder's target.yaml, else 6 x 6)")
    p.add_argument("--camera", metavar="camera.yaml",
                   help="intrinsics: camera_calibration_parsers YAML or robot_cal_tools' intrinsics file")
    p.add_argument("--detector", choices=("ours", "opencv"), default="ours",
                   help="ours: the package's extraction; opencv: cv2.findCirclesGrid (marked square grids)")
    p.add_argument("--threshold", default="auto", help="extraction threshold: auto or a gray level")
    p.add_argument("--estimator", choices=ESTIMATOR_CHOICES, default="weighted")
    p.add_argument("--start", choices=("best",) + CLOSED_FORM_CHOICES, default="best",
                   help="closed form the refinement starts from (best: the smallest chain RMS)")
    p.add_argument("--reject-factor", type=float, default=4.0,
                   help="reject an image whose chain RMS exceeds this x the median (and --reject-floor-px)")
    p.add_argument("--reject-floor-px", type=float, default=1.0)
    p.add_argument("--robot-topic", default="/robot/tool_pose",
                   help="recording: robot base_T_wrist, PoseStamped, or TF (/tf with --tf-frames)")
    p.add_argument("--tf-frames", metavar="BASE,WRIST", help="recording: with a TF --robot-topic, the chain's frames")
    p.add_argument("--image-topic", help="recording: image topic (default: found by type)")
    p.add_argument("--every", type=int, default=1, help="recording: use every N-th image")
    p.add_argument("--moving-mm", type=float, default=0.001,
                   help="recording: an image whose robot poses either side differ by more is left out (moving)")
    p.add_argument("--moving-deg", type=float, default=0.001)
    p.add_argument("--no-compensate", action="store_true", help="no tilt/distortion centroid correction")
    p.add_argument("--json", metavar="F", help="write the result as JSON to F ('-' for stdout)")
    p.add_argument("--plot", metavar="F.png", help="per-image chain RMS, ours and the closed forms")


def _threshold(text):
    if text == "auto":
        return "auto"
    try:
        v = float(text)
    except ValueError:
        raise CliError(f"--threshold must be 'auto' or a gray level, got {text!r}") from None
    return v


def _folder_target(folder: Path, arg):
    from vps_centroid.target import Marker, Target, load_target

    if arg:
        return load_target(arg)
    f = folder / "target.yaml"
    if f.is_file():
        import yaml
        try:
            tf = yaml.safe_load(f.read_text())["target_finder"]
            spacing = float(tf["spacing"])
            colour = tf.get("circle_detector_params", {}).get("circleColor", 0)
            # robot_cal_tools' modified circle grid: the double-size origin dot is a marker
            # (as in config/target_robot_cal_tools_10x10.yaml), never a feature
            return Target(int(tf["rows"]), int(tf["cols"]), spacing, spacing / 4,
                          "dark" if int(colour) == 0 else "bright",
                          markers=(Marker(int(tf["rows"]) - 1, 0, spacing / 2),))
        except (KeyError, TypeError, ValueError, yaml.YAMLError) as exc:
            raise CliError(f"{f}: not a robot_cal_tools target file ({exc}); give --target") from None
    return load_target(None)


def _folder_views(args, popts, ex):
    import cv2
    import numpy as np

    from vps_centroid.handeye import View, view_from_image, view_from_points

    from ..handeye_data import detect, load_cal_data, load_intrinsics

    folder = Path(args.data)
    entries = load_cal_data(folder)
    target = _folder_target(folder, args.target)
    if not entries:
        raise CliError(f"{folder}/cal_data.yaml lists no images")
    first = cv2.imread(str(entries[0].image_path), cv2.IMREAD_UNCHANGED)
    if first is None:
        raise CliError(f"cannot read image {entries[0].image_path}")
    h, w = first.shape[:2]
    cam_file = args.camera or next((folder / n for n in ("camera_intr_calibrated.yaml", "camera_intr.yaml")
                                    if (folder / n).is_file()), None)
    if cam_file is None:
        raise CliError(f"no intrinsics: give --camera (none in {folder})")
    camera = load_intrinsics(cam_file, width=w, height=h)
    square_marked = target.rows == target.cols and (folder / "target.yaml").is_file()
    views = []
    for e in _progress(entries, "detect"):
        img = cv2.imread(str(e.image_path), cv2.IMREAD_UNCHANGED)
        if img is None:
            views.append(View(e.name, e.robot_pose, np.zeros(0, np.int64), np.zeros((0, 2)), None,
                              f"cannot read {e.image_path}"))
            continue
        if img.ndim == 3 and img.shape[2] == 4:
            img = img[..., :3]
        if square_marked or args.detector == "opencv":
            d = detect(img, target, detector=args.detector, threshold=ex.threshold)
            if isinstance(d, str):
                views.append(View(e.name, e.robot_pose, np.zeros(0, np.int64), np.zeros((0, 2)), None, d))
            else:
                views.append(view_from_points(e.name, e.robot_pose, d[0], d[1], target, camera, popts))
        else:
            views.append(view_from_image(e.name, e.robot_pose, img, target, camera, extract_options=ex,
                                         pose_options=popts))
    return views, target, camera, str(cam_file)


def _recording_views(args, popts, ex):
    import numpy as np

    from vps_centroid.handeye import View, interpolate_pose, pose_error, view_from_image
    from vps_centroid.target import load_target

    from ..bag import open_bag

    target = load_target(args.target)
    bag = open_bag(args.data)
    camera = None
    if args.camera:
        from ..handeye_data import load_intrinsics
        camera = load_intrinsics(args.camera, width=1, height=1)
    else:
        camera = bag.camera_info()
    from ..robot_recording import read_robot_poses
    topic = args.robot_topic
    stamps, poses = read_robot_poses(bag, topic, tf_frames=_tf_frames(args.tf_frames))
    if not poses:
        raise CliError(f"{args.data}: no robot poses on {topic}")
    if args.camera:
        fr0 = next(iter(bag.images(args.image_topic)), None)
        if fr0 is None:
            raise CliError(f"{args.data}: no image frames")
        from ..handeye_data import load_intrinsics
        camera = load_intrinsics(args.camera, width=fr0.image.shape[1], height=fr0.image.shape[0])
    views = []
    for n, fr in enumerate(_progress(bag.images(args.image_topic), "detect")):
        if n % max(1, args.every):
            continue
        rp = interpolate_pose(stamps, poses, fr.stamp_ns)
        name = f"{n}"
        if isinstance(rp, str):
            views.append(View(name, poses[0], np.zeros(0, np.int64), np.zeros((0, 2)), None, rp))
            continue
        k = int(np.searchsorted(stamps, fr.stamp_ns, side="right")) - 1
        lo, hi = poses[max(k, 0)], poses[min(k + 1, len(poses) - 1)]
        dp, dr = pose_error(lo, hi)
        if np.linalg.norm(dp) > args.moving_mm * 1e-3 or np.linalg.norm(dr) > np.radians(args.moving_deg):
            views.append(View(name, rp, np.zeros(0, np.int64), np.zeros((0, 2)), None,
                              f"robot moving at the image stamp ({np.linalg.norm(dp) * 1e3:.3f} mm between its "
                              f"poses around it)"))
            continue
        views.append(view_from_image(name, rp, fr.image, target, camera, extract_options=ex, pose_options=popts))
    if not views:
        raise CliError(f"{args.data}: no image frames")
    return views, target, camera, "CameraInfo" if not args.camera else args.camera


def _tf_frames(text):
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise CliError(f"--tf-frames must be BASE,WRIST, got {text!r}")
    return tuple(parts)


def _progress(it, desc):
    try:
        from tqdm import tqdm
        return tqdm(it, desc=desc, unit="image", file=sys.stderr, disable=None, leave=False)
    except ImportError:                                      # pragma: no cover
        return it


def run(args) -> int:
    from vps_centroid.errors import PoseError, RecordingError
    from vps_centroid.extract import ExtractOptions
    from vps_centroid.handeye import calibrate_hand_eye
    from vps_centroid.pose import PoseOptions
    from vps_centroid.target import load_target

    thr = _threshold(args.threshold)
    data = Path(args.data)
    popts = PoseOptions(compensate_tilt=not args.no_compensate, compensate_distortion=not args.no_compensate)
    if args.every < 1:
        raise CliError(f"--every must be >= 1, got {args.every}")
    if data.is_dir() and (data / "cal_data.yaml").is_file():
        target = _folder_target(data, args.target)
        ex = ExtractOptions(estimator=args.estimator, polarity=target.polarity, threshold=thr)
        views, target, camera, cam_src = _folder_views(args, popts, ex)
    elif data.exists():
        target = load_target(args.target)
        ex = ExtractOptions(estimator=args.estimator, polarity=target.polarity, threshold=thr)
        try:
            views, target, camera, cam_src = _recording_views(args, popts, ex)
        except RecordingError as exc:
            raise CliError(f"{args.data}: {exc}") from None
    else:
        raise CliError(f"{args.data}: no such file or folder")
    try:
        res = calibrate_hand_eye(views, target.points(), camera, mount=args.mount, start=args.start,
                                 reject_factor=args.reject_factor, reject_floor_px=args.reject_floor_px)
    except PoseError as exc:
        raise CliError(str(exc)) from None
    out = res.to_dict()
    out.update(data=str(args.data), target=target.to_dict(), camera=camera.to_dict(), camera_source=cam_src,
               detector=args.detector, estimator=args.estimator, threshold=thr)
    best = min((c for c in res.closed_forms if c.x is not None), key=lambda c: c.rms_px)
    out["ratio_to_best_closed_form"] = res.rms_px / best.rms_px
    write_json(args.json, out)
    if args.plot:
        _plot(res, args.plot)
    if args.json != "-":
        _summary(res, best)
    return 0


def _summary(res, best) -> None:
    import numpy as np

    xn, yn = ("wrist_T_camera", "base_T_target") if res.mount == "wrist" else ("base_T_camera", "wrist_T_target")
    print(f"{res.used} of {len(res.images)} images used; chain reprojection RMS {res.rms_px:.3f} px "
          f"(best closed form {best.method} {best.rms_px:.3f} px, ratio {res.rms_px / best.rms_px:.2f}); "
          f"refinement started from {res.start}")
    print("closed forms: " + ", ".join(f"{c.method} {c.rms_px:.3f} px" if c.x is not None else f"{c.method} failed"
                                       for c in res.closed_forms))
    for name, p, (st, sr), (ct, cr) in ((xn, res.x, res.x_std, _cl(res, 0)), (yn, res.y, res.y_std, _cl(res, 6))):
        print(f"{name}: t = {np.round(p.translation_m * 1e3, 3).tolist()} mm +- {np.round(st * 1e3, 3).tolist()} "
              f"(image-clustered {np.round(ct * 1e3, 3).tolist()}); rvec = "
              f"{np.round(np.rad2deg(p.rvec), 4).tolist()} deg +- {np.round(np.rad2deg(sr), 4).tolist()} "
              f"(clustered {np.round(np.rad2deg(cr), 4).tolist()})")
    print("image  used  RMS px  own px  robot's implied error (camera - reported), base axes: "
          "position mm +- std, rotation deg +- std")
    for im in res.images:
        if np.all(np.isfinite(im.position_error_m)):
            sp, sr = im.error_std
            print(f"{im.name:>5s}  {'yes' if im.used else 'no ':4s} {im.rms_px:7.3f} {im.own_rms_px:7.3f}  "
                  f"{np.round(im.position_error_m * 1e3, 2).tolist()} +- {np.round(sp * 1e3, 2).tolist()}"
                  f"  {np.round(np.rad2deg(im.rotation_error_rad), 3).tolist()} +- "
                  f"{np.round(np.rad2deg(sr), 3).tolist()}")
        else:
            print(f"{im.name:>5s}  no   {'':>7s} {'':>7s}  ")
        if im.reason:
            print(f"       rejected: {im.reason}")


def _cl(res, k):
    import numpy as np

    s = np.sqrt(np.diag(res.covariance_clustered))
    return s[k:k + 3], s[k + 3:k + 6]


def _plot(res, path) -> None:
    import numpy as np

    from ..plotting import plt

    names = [im.name for im in res.images]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    x = np.arange(len(names))
    where = {n: k for k, n in enumerate(names)}
    for c in res.closed_forms:
        if c.x is None:
            continue
        ax.plot([where[n] for n in c.names], c.per_image_rms_px, ".-", lw=0.8, label=f"{c.method} ({c.rms_px:.2f} px)")
    ax.plot(x, [im.rms_px for im in res.images], "ko-", lw=1.5, label=f"refined ({res.rms_px:.2f} px)")
    ax.set_xticks(x, names)
    ax.set_xlabel("image")
    ax.set_ylabel("chain reprojection RMS (px)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
