"""``vps_analysis export RECORDING --format csv|parquet``: per-frame centroids and poses as a
table, one row per identified feature per frame.

Columns: ``frame`` (index), ``time_s`` (from the first frame), ``stamp_ns``, ``frame_id``,
``id``, ``x``, ``y`` (raw-image centroid, px), ``area`` (px^2), ``x_corrected``,
``y_corrected`` (ideal pinhole projection, px of K; empty/NaN when unknown), and the frame's
pose, target in the camera optical frame: ``tx``, ``ty``, ``tz`` (m), ``qx``, ``qy``,
``qz``, ``qw`` (NaN when the frame has none).

Source: the recording's centroid clouds (``--topic``, default ``centroids``, as the node
publishes them) and its ``pose`` topic, matched by stamp; or, with ``--reextract`` (and
automatically when the recording has no clouds), its images run through the node's own
processing (:class:`vps_centroid.pose.PoseTracker`) with ``--estimator``. Floats are written
exactly (CSV with 17 significant digits; Parquet as float64), so the table reads back to
the clouds' own numbers.
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from vps_centroid.errors import RecordingError
from vps_centroid.extract import ESTIMATORS, ExtractOptions, extract
from vps_centroid.pose import PoseTracker
from vps_centroid.target import load_target

from ..cli import CliError, write_json

NAME = "export"
HELP = "per-frame centroids and poses of a recording as CSV or Parquet"
DESCRIPTION = __doc__
COLUMNS = ("frame", "time_s", "stamp_ns", "frame_id", "id", "x", "y", "area", "x_corrected", "y_corrected",
           "tx", "ty", "tz", "qx", "qy", "qz", "qw")
_POSE = ("tx", "ty", "tz", "qx", "qy", "qz", "qw")


def add_arguments(p) -> None:
    p.add_argument("recording", metavar="RECORDING", help=".mcap file or rosbag2 directory")
    p.add_argument("--format", choices=("csv", "parquet"), default="csv")
    p.add_argument("--out", metavar="FILE", help="output file (default: RECORDING's name with .csv/.parquet)")
    p.add_argument("--topic", default="centroids", help="centroid cloud topic (default centroids)")
    p.add_argument("--pose-topic", default="pose", help="PoseStamped topic matched by stamp (default pose)")
    p.add_argument("--reextract", action="store_true",
                   help="extract from the images instead of reading the clouds (the node's processing)")
    p.add_argument("--estimator", choices=ESTIMATORS, default="weighted", help="with --reextract")
    p.add_argument("--polarity", choices=("bright", "dark", "auto"), help="with --reextract; default: the target's")
    p.add_argument("--target", metavar="T.yaml", help="with --reextract (default: the packaged 6 x 6)")
    p.add_argument("--json", metavar="F", help="write a summary as JSON ('-' for stdout)")


def _empty() -> dict:
    return {c: [] for c in COLUMNS}


def _add(table, frame, t0, stamp, frame_id, ids, xy, area, xyc, pose) -> None:
    n = len(ids)
    table["frame"] += [frame] * n
    table["time_s"] += [(stamp - t0) * 1e-9] * n
    table["stamp_ns"] += [int(stamp)] * n
    table["frame_id"] += [str(frame_id)] * n
    table["id"] += [int(i) for i in ids]
    xy, xyc = np.asarray(xy, np.float64).reshape(n, 2), np.asarray(xyc, np.float64).reshape(n, 2)
    table["x"] += xy[:, 0].tolist()
    table["y"] += xy[:, 1].tolist()
    table["area"] += np.asarray(area, np.float64).reshape(n).tolist()
    table["x_corrected"] += xyc[:, 0].tolist()
    table["y_corrected"] += xyc[:, 1].tolist()
    p = [float("nan")] * 7 if pose is None else [float(v) for v in pose]
    for k, v in zip(_POSE, p):
        table[k] += [v] * n


def _poses(bag, topic: str) -> dict:
    name = "/" + topic.lstrip("/")
    if name not in bag.topics:
        return {}
    out = {}
    for rec in bag.messages([name]):
        m = rec.msg
        s = m.header.stamp
        p, q = m.pose.position, m.pose.orientation
        out[int(s.sec) * 1_000_000_000 + int(s.nanosec)] = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    return out


def table_from_clouds(bag, topic: str, pose_topic: str) -> dict:
    """Columns of the recording's centroid clouds, poses matched by stamp."""
    poses = _poses(bag, pose_topic)
    table, t0 = _empty(), None
    for k, c in enumerate(bag.centroids(topic)):
        t0 = c.stamp_ns if t0 is None else t0
        _add(table, k, t0, c.stamp_ns, c.frame_id, c.ids, c.xy, c.area, c.xy_corrected, poses.get(c.stamp_ns))
    return table


def table_from_images(bag, target, options: ExtractOptions) -> dict:
    """Columns of the recording's images run through the node's processing."""
    try:
        camera = bag.camera_info()
    except RecordingError:
        camera = None
    tracker = PoseTracker(target, camera)
    table, t0 = _empty(), None
    try:
        from tqdm import tqdm
        frames = tqdm(bag.images(), desc="export", unit="frame", file=sys.stderr, disable=None)
    except ImportError:                                      # pragma: no cover
        frames = bag.images()
    for k, fr in enumerate(frames):
        t0 = fr.stamp_ns if t0 is None else t0
        feats = extract(fr.image, options)
        step = tracker.process(feats, stamp_s=(fr.stamp_ns - t0) * 1e-9)
        ident, est = step.identification, step.estimate
        ids = np.asarray(ident.ids, np.int64)
        area = np.asarray(feats.area, np.float64)[ident.feature_index] if len(ids) else np.zeros(0)
        xyc = np.full((len(ids), 2), np.nan)
        pose = None
        if est:
            xyc[np.searchsorted(ids, est.ids)] = est.corrected_xy
            pose = (*est.position_m, *est.quaternion)
        _add(table, k, t0, fr.stamp_ns, fr.frame_id, ids, ident.image_xy, area, xyc, pose)
    return table


def write_csv(table: dict, path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        cols = [table[c] for c in COLUMNS]
        for row in zip(*cols):
            w.writerow(["" if isinstance(v, float) and v != v else (repr(v) if isinstance(v, float) else v)
                        for v in row])


def write_parquet(table: dict, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    types = {"frame": pa.int64(), "stamp_ns": pa.int64(), "id": pa.uint32(), "frame_id": pa.string()}
    arrays = {c: pa.array(table[c], type=types.get(c, pa.float64())) for c in COLUMNS}
    pq.write_table(pa.table(arrays), str(path))


def run(args) -> int:
    from ..bag import open_bag

    bag = open_bag(args.recording)
    topic = "/" + args.topic.lstrip("/")
    reextract = args.reextract or topic not in bag.topics
    if reextract:
        target = load_target(args.target)
        table = table_from_images(bag, target, ExtractOptions(estimator=args.estimator,
                                                              polarity=args.polarity or target.polarity))
        source = f"re-extracted from the images ({args.estimator})"
    else:
        table = table_from_clouds(bag, topic, args.pose_topic)
        source = f"the {topic} clouds"
    frames = len(set(table["frame"]))
    if frames == 0:
        raise CliError(f"{args.recording}: no centroids to export ({source})")
    out = Path(args.out) if args.out else Path(str(args.recording).rstrip("/")).with_suffix(f".{args.format}")
    try:
        (write_parquet if args.format == "parquet" else write_csv)(table, out)
    except OSError as err:
        raise CliError(f"cannot write {out}: {err.strerror or err}") from None
    with_pose = len({f for f, q in zip(table["frame"], table["qw"]) if q == q})
    summary = {"recording": str(args.recording), "out": str(out), "format": args.format, "source": source,
               "frames": frames, "rows": len(table["id"]), "frames_with_pose": with_pose}
    write_json(args.json, summary)
    if args.json != "-":
        print(f"{frames} frames, {len(table['id'])} rows ({with_pose} frames with a pose) from {source} -> {out}")
    return 0
