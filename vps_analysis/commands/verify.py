"""``vps_analysis verify RECORDING --handeye HE.json``: the robot's reported tool poses held
against the wrist camera's measurement of them (:mod:`vps_centroid.verify`): accuracy per
station, repeatability over returns to one commanded pose, incremental motion over small
steps, each with its uncertainty (camera jitter after block averaging + the hand-eye
covariance), and per FTS requirement whether this camera at this range can verify it and
after averaging how many images M.

The recording holds images, CameraInfo and the robot's reported ``base_T_wrist``
(geometry_msgs/PoseStamped on ``--robot-topic``, interpolated to every image stamp). Frames
are grouped into stations while the reported pose stays put (frames while it changes are
left out); stations whose reported poses coincide share a label (returns). With
``--arm ur5`` and a sensor_msgs/JointState topic, joint zero offsets are fitted too: the
pattern a joint offset leaves in the errors.

``--handeye`` is the JSON of ``vps_analysis handeye`` (its transforms and covariance;
``--covariance clustered`` uses the image-clustered one).
"""
from __future__ import annotations

import base64
import html
import sys
from pathlib import Path

from ..cli import CliError, write_json

# as vps_centroid.extract.ESTIMATORS, written out so --help imports nothing heavy (checked by a test)
ESTIMATOR_CHOICES = ("binary", "weighted", "ellipse")

NAME = "verify"
HELP = "hold a robot's reported tool poses against the wrist camera's: accuracy, repeatability, incremental motion"
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    p.add_argument("recording", metavar="RECORDING", help=".mcap file or rosbag2 folder")
    p.add_argument("--handeye", metavar="HE.json", required=True, help="vps_analysis handeye --json output")
    p.add_argument("--covariance", choices=("auto", "iid", "clustered"), default="auto",
                   help="hand-eye covariance: clustered (image-clustered, honest when every image carries its own "
                        "robot error: measured 1.5x optimistic with 20 images, the iid one 33x), iid "
                        "(residual-scaled), auto (clustered when the calibration had 13 or more images)")
    p.add_argument("--target", metavar="T.yaml", help="target file (default: the packaged 6 x 6)")
    p.add_argument("--estimator", choices=ESTIMATOR_CHOICES, default="weighted")
    p.add_argument("--robot-topic", default="/robot/tool_pose",
                   help="robot base_T_wrist: PoseStamped, or TF (/tf with --tf-frames)")
    p.add_argument("--tf-frames", metavar="BASE,WRIST", help="with a TF --robot-topic, the chain's frames")
    p.add_argument("--joint-topic", default="/robot/joint_states")
    p.add_argument("--arm", choices=("none", "ur5"), default="none", help="nominal arm for the joint-offset fit")
    p.add_argument("--image-topic")
    p.add_argument("--min-frames", type=int, default=4, help="fewest frames for a station")
    p.add_argument("--step-max-mm", type=float, default=5.0, help="largest commanded step counted as incremental")
    p.add_argument("--json", metavar="F", help="write the result as JSON ('-' for stdout)")
    p.add_argument("--html", metavar="DIR", help="write DIR/verify.html (and its figure)")


def _load_handeye(path):
    from vps_centroid.errors import ParameterError
    from vps_centroid.handeye import load_handeye

    try:
        h = load_handeye(path)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    return h.mount, h.x, h.y, h.covariance, h.covariance_clustered


def _tf_frames(text):
    from .handeye import _tf_frames as parse
    return parse(text)


def _same(a, b, tol_m=1e-7, tol_rad=1e-7) -> bool:
    import numpy as np

    from vps_centroid.handeye import pose_error

    dp, dr = pose_error(a, b)
    return bool(np.linalg.norm(dp) < tol_m and np.linalg.norm(dr) < tol_rad)


def stations_from_recording(bag, target, camera, *, robot_topic, joint_topic, image_topic=None, estimator="weighted",
                            min_frames=4, progress=False, tf_frames=None):
    """(stations, notes): frames grouped by the reported pose, each block averaged."""
    import numpy as np

    from vps_centroid.averaging import average_poses
    from vps_centroid.extract import ExtractOptions, extract
    from vps_centroid.handeye import interpolate_pose
    from vps_centroid.identify import identify
    from vps_centroid.pose import PoseOptions, estimate_pose
    from vps_centroid.verify import Station

    from ..robot_recording import read_joint_states, read_robot_poses

    stamps, poses = read_robot_poses(bag, robot_topic, tf_frames=tf_frames)
    if not poses:
        raise CliError(f"no robot poses on {robot_topic}")
    joints = read_joint_states(bag, joint_topic)
    ex = ExtractOptions(estimator=estimator, polarity=target.polarity)
    groups, cur, notes = [], None, {"moving": 0, "no pose": 0, "outside robot stamps": 0}
    it = bag.images(image_topic)
    if progress:
        from tqdm import tqdm
        it = tqdm(it, desc="verify", unit="frame", file=sys.stderr, disable=None)
    t0 = None
    for fr in it:
        t0 = fr.stamp_ns if t0 is None else t0
        rp = interpolate_pose(stamps, poses, fr.stamp_ns)
        if isinstance(rp, str):
            notes["outside robot stamps"] += 1
            continue
        k = int(np.searchsorted(stamps, fr.stamp_ns, side="right")) - 1
        lo, hi = poses[max(k, 0)], poses[min(k + 1, len(poses) - 1)]
        if not _same(lo, hi):
            notes["moving"] += 1
            cur = None
            continue
        feats = extract(fr.image, ex)
        ident = identify(feats, target, image_size=(camera.width, camera.height))
        est = estimate_pose(ident, target, camera, PoseOptions())
        if not est:
            notes["no pose"] += 1
            continue
        if cur is None or not _same(cur["reported"], rp):
            q = None
            if joints is not None:
                j = int(np.argmin(np.abs(joints[0] - fr.stamp_ns)))
                q = joints[1][j]
            cur = {"reported": rp, "pos": [], "quat": [], "t": [], "joints": q, "xy": {}}
            groups.append(cur)
        for i, xy in zip(ident.ids.tolist(), ident.image_xy):
            cur["xy"].setdefault(i, []).append(xy)
        cur["pos"].append(est.position_m)
        cur["quat"].append(est.quaternion)
        cur["t"].append((fr.stamp_ns - t0) * 1e-9)
    stations, labels = [], []
    for g in groups:
        if len(g["pos"]) < min_frames:
            notes.setdefault("short stations dropped", 0)
            notes["short stations dropped"] += 1
            continue
        label = next((lab for lab, p in labels if _same(p, g["reported"], 1e-6, 1e-6)), None)
        if label is None:
            label = f"S{len(labels)}"
            labels.append((label, g["reported"]))
        av = average_poses(np.array(g["pos"]), np.array(g["quat"]), stamps_s=np.array(g["t"]))
        stations.append(Station.from_average(label, g["reported"], av, joints_rad=g["joints"],
                                             systematic_covariance=systematic_covariance(g["xy"], target, camera)))
    return stations, notes


def systematic_covariance(xy_by_id: dict, target, camera):
    """Covariance of the pose fitted to a station's time-averaged centroids (residual-scaled):
    the error averaging leaves (quantization, fixed while the target is). None without a pose."""
    import numpy as np

    from vps_centroid.pose import PoseOptions, estimate_pose

    ids = np.array(sorted(xy_by_id), dtype=np.int64)
    if len(ids) < 4:
        return None
    mean = np.array([np.mean(xy_by_id[i], axis=0) for i in ids])
    est = estimate_pose(ids, target, camera, PoseOptions(), image_xy=mean)
    return est.covariance if est else None


def run(args) -> int:
    import numpy as np

    from vps_centroid.errors import ParameterError, RecordingError
    from vps_centroid.target import load_target
    from vps_centroid.verify import verify

    from ..bag import open_bag

    if args.min_frames < 3:
        raise CliError(f"--min-frames must be >= 3, got {args.min_frames}")
    mount, x, y, cov, ccl = _load_handeye(args.handeye)
    if args.covariance == "clustered" and not np.all(np.isfinite(ccl)):
        raise CliError(f"{args.handeye} has no clustered covariance (fewer than 13 images)")
    if args.covariance == "clustered" or (args.covariance == "auto" and np.all(np.isfinite(ccl))):
        cov, args.covariance = ccl, "clustered"
    else:
        args.covariance = "iid"
    target = load_target(args.target)
    try:
        bag = open_bag(args.recording)
        camera = bag.camera_info()
        stations, notes = stations_from_recording(bag, target, camera, robot_topic=args.robot_topic,
                                                  joint_topic=args.joint_topic, image_topic=args.image_topic,
                                                  estimator=args.estimator, min_frames=args.min_frames,
                                                  progress=True, tf_frames=_tf_frames(args.tf_frames))
    except RecordingError as exc:
        raise CliError(f"{args.recording}: {exc}") from None
    if not stations:
        raise CliError(f"{args.recording}: no station with {args.min_frames} or more frames at rest ({notes})")
    arm = None
    if args.arm == "ur5":
        from vps_centroid.sim.robot import ur5
        arm = ur5()
    try:
        res = verify(stations, x, y, cov, mount=mount, step_max_m=args.step_max_mm * 1e-3, arm=arm)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    out = res.to_dict()
    out.update(recording=str(args.recording), handeye=str(args.handeye), covariance=args.covariance,
               stations=len(stations), frames_left_out=notes, camera=camera.to_dict(),
               range_m=float(np.median([s.camera_pose.translation_m[2] for s in stations])))
    write_json(args.json, out)
    if args.html:
        write_html(out, Path(args.html))
    if args.json != "-":
        print(summary_text(out))
    return 0


def summary_text(out) -> str:
    import numpy as np

    lines = [f"{out['stations']} stations at about {out['range_m']:.2f} m; frames left out: "
             + ", ".join(f"{k} {v}" for k, v in out["frames_left_out"].items() if v)]
    acc = out["accuracy"]
    wp = max(a["position_error_norm_mm"] for a in acc)
    wr = max(a["rotation_error_norm_deg"] for a in acc)
    lines.append(f"accuracy: largest error {wp:.3f} mm, {wr:.4f} deg over {len(acc)} stations")
    for r in out["repeatability"]:
        lines.append(f"repeatability {r['label']} ({r['returns']} returns): spread "
                     f"{np.round(r['position_spread_max_mm'], 4).tolist()} mm, "
                     f"{np.round(r['rotation_spread_max_deg'], 5).tolist()} deg")
    for i in out["incremental"]:
        lines.append(f"step {i['from']} -> {i['to']}: commanded {np.round(i['commanded_step_mm'], 4).tolist()} mm, "
                     f"error {np.round(i['step_error_mm'], 4).tolist()} +- {np.round(i['step_error_std_mm'], 4).tolist()}")
    for v in out["verdicts"]:
        m = v["images_needed_M"]
        lines.append(f"{v['requirement']} ({v['tolerance']}): {v['verdict']} now (2u = "
                     f"{v['expanded_uncertainty_k2_mm']:.4f} mm, {v['expanded_uncertainty_k2_deg']:.5f} deg with "
                     f"{v['images_averaged_now']:g} images); 4:1 after averaging M = "
                     f"{m if m is not None else 'no M (' + v['limited_by'] + ')'}")
    jf = out.get("joint_fit")
    if jf:
        lines.append("joint offsets (deg): " + ", ".join(
            f"joint {j}: {o:+.4f} +- {s:.4f}" for j, o, s in zip(jf["joints"], jf["offsets_deg"], jf["std_deg"]))
            + f"; significant: {jf['significant']}")
    return "\n".join(lines)


def _figure(out, path: Path) -> Path:
    import numpy as np

    from ..plotting import new_figure, save_figure

    fig, ax = new_figure(8, 3.8)
    acc = out["accuracy"]
    x = np.arange(len(acc))
    e = np.array([a["position_error_mm"] for a in acc])
    s = np.array([a["position_std_mm"] for a in acc])
    for k, n in enumerate("xyz"):
        ax.errorbar(x + 0.1 * (k - 1), e[:, k], yerr=2 * s[:, k], fmt="o", ms=3, capsize=2, label=f"{n} (2u bars)")
    ax.set_xticks(x, [a["label"] for a in acc], rotation=60, fontsize=7)
    ax.set_ylabel("camera - reported position (mm, base)")
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def write_html(out, folder: Path) -> Path:
    from ..report.text import CSS

    e = html.escape
    folder.mkdir(parents=True, exist_ok=True)
    fig = _figure(out, folder / "verify_accuracy.png")
    parts = [f"<!doctype html><html lang=en><head><meta charset=utf-8><title>Manipulator verification</title>"
             f"<style>{CSS}</style></head><body><h1>Manipulator verification</h1>",
             f"<p>Recording: {e(out['recording'])}; hand-eye: {e(out['handeye'])} ({e(out['covariance'])} covariance); "
             f"{out['stations']} stations at about {out['range_m']:.2f} m.</p>",
             "<h2>Can this camera verify the FTS requirements? (seed paper section 1)</h2>"
             "<table><tr><th>requirement</th><th>tolerance</th><th>2u mm</th><th>2u deg</th><th>verdict now</th>"
             "<th>images averaged</th><th>M for 4:1</th><th>limited by</th><th>worst measured</th><th>robot meets it</th></tr>"]
    for v in out["verdicts"]:
        parts.append("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in (
            v["requirement"], v["tolerance"], f"{v['expanded_uncertainty_k2_mm']:.4f}",
            f"{v['expanded_uncertainty_k2_deg']:.5f}", v["verdict"], f"{v['images_averaged_now']:g}",
            v["images_needed_M"] if v["images_needed_M"] is not None else "none", v["limited_by"],
            f"{v['measured_worst_mm']:.4f} mm, {v['measured_worst_deg']:.5f} deg",
            "–" if v["robot_meets_it"] is None else ("yes" if v["robot_meets_it"] else "no"))) + "</tr>")
    parts.append("</table><p>Verdict: <i>can verify</i> when the expanded uncertainty (k = 2) is at most a quarter "
                 "of the tolerance (4:1), <i>marginal</i> when at most the tolerance. M from the measured per-image "
                 "jitter and its correlation (effective sample size).</p>")
    parts.append("<h2>Accuracy per station</h2>")
    data = base64.b64encode(fig.read_bytes()).decode()
    parts.append(f"<div class=fig><img alt=accuracy src='data:image/png;base64,{data}'></div>")
    parts.append("<table><tr><th>station</th><th>frames</th><th>position error mm (x, y, z)</th><th>+- u mm</th>"
                 "<th>rotation error deg</th><th>+- u deg</th></tr>")
    for a in out["accuracy"]:
        parts.append("<tr>" + "".join(f"<td>{e(c)}</td>" for c in (
            a["label"], str(a["frames"]), _v(a["position_error_mm"], 4), _v(a["position_std_mm"], 4),
            _v(a["rotation_error_deg"], 5), _v(a["rotation_std_deg"], 5))) + "</tr>")
    parts.append("</table><h2>Repeatability</h2><table><tr><th>pose</th><th>returns</th><th>spread mm</th>"
                 "<th>spread deg</th><th>camera u per visit mm</th></tr>")
    for r in out["repeatability"]:
        parts.append("<tr>" + "".join(f"<td>{e(c)}</td>" for c in (
            r["label"], str(r["returns"]), _v(r["position_spread_max_mm"], 4), _v(r["rotation_spread_max_deg"], 5),
            _v(r["camera_std_per_visit_mm"], 4))) + "</tr>")
    parts.append("</table><h2>Incremental motion</h2><table><tr><th>step</th><th>commanded mm</th>"
                 "<th>measured mm</th><th>error mm</th><th>+- u mm</th></tr>")
    for i in out["incremental"]:
        parts.append("<tr>" + "".join(f"<td>{e(c)}</td>" for c in (
            f"{i['from']} → {i['to']}", _v(i["commanded_step_mm"], 4), _v(i["measured_step_mm"], 4),
            _v(i["step_error_mm"], 4), _v(i["step_error_std_mm"], 4))) + "</tr>")
    parts.append("</table>")
    jf = out.get("joint_fit")
    if jf:
        parts.append("<h2>Joint offsets that explain the errors</h2><table><tr><th>joint</th><th>offset deg</th>"
                     "<th>+- deg</th></tr>" + "".join(
                         f"<tr><td>{j}</td><td>{o:+.4f}</td><td>{s:.4f}</td></tr>"
                         for j, o, s in zip(jf["joints"], jf["offsets_deg"], jf["std_deg"])) + "</table>"
                     f"<p>Significant (> 4 sigma): {e(str(jf['significant']))}; whitened RMS "
                     f"{jf['whitened_rms_before']:.2f} before, {jf['whitened_rms_after']:.2f} after.</p>")
    parts.append("</body></html>")
    path = folder / "verify.html"
    path.write_text("\n".join(parts))
    return path


def _v(vals, nd) -> str:
    return ", ".join(f"{float(v):.{nd}f}" for v in vals)

