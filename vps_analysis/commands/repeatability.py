"""``vps_analysis repeatability RECORDING``: the section 3.2.2 statistics of a recording.

Mean and std of x, y, area per feature and averaged over features; block averaging over
M = 1..``--block-size``; overlapping Allan deviation; autocorrelation by eq. (1) with the
eq. (2) level; runs and Ljung-Box tests; dominant period; drift, dropouts, shifts and
warm-up. Times are seconds from the recording's first frame.
"""
from __future__ import annotations

import sys

from ..cli import CliError, add_estimator_argument, write_json
from ._recording import add_salvage_option, salvage_of

NAME = "repeatability"
HELP = "repeatability of a stationary target: std, block averaging, ACF, Allan, period, drift, dropouts"


def add_recording_arguments(p) -> None:
    """Options shared by the commands that read a recording's centroid series."""
    p.add_argument("recording", metavar="RECORDING", help=".mcap file or rosbag2 directory")
    add_estimator_argument(p, help="re-extract from the images with this estimator (binary is the paper's "
                                   "method); default: read the centroids topic if there is one, else binary")
    p.add_argument("--polarity", choices=("bright", "dark", "auto"), default="bright")
    p.add_argument("--source", choices=("auto", "images", "centroids"), default="auto")
    p.add_argument("--image-topic", help="image topic (default: found by type)")
    p.add_argument("--centroids-topic", default="centroids")
    p.add_argument("--target", metavar="T.yaml", help="target file, for row-major feature ids")
    p.add_argument("--exact", action="store_true",
                   help="full extraction on every frame instead of tracked windows")
    p.add_argument("--max-frames", type=int, help="analyse only the first N frames")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes re-extracting the images (default 1); the table is the same for any N")
    p.add_argument("--frame-period", type=float, metavar="S",
                   help="nominal frame period (s); default: median stamp difference")
    add_salvage_option(p)


def add_arguments(p) -> None:
    add_recording_arguments(p)
    p.add_argument("--block-size", type=int, default=32, metavar="M",
                   help="largest number of frames averaged (the paper's M, 1..M; default 32)")
    p.add_argument("--max-lag", type=int, default=500, metavar="L",
                   help="largest autocorrelation lag in frames (the M of eq. 1; default 500)")
    p.add_argument("--alpha", type=float, default=0.001,
                   help="family-wise false-claim probability of the period search (default 0.001)")
    p.add_argument("--json", metavar="F", help="write the results as JSON to F ('-' for stdout)")


def load_series(args):
    """FeatureSeries of the recording named by the shared arguments."""
    from vps_centroid.target import load_target

    from ..series import series_from_recording

    # the package's default target unless told: identification gives row-major ids when
    # the recording shows that grid, and falls back to reading order otherwise
    target = load_target(getattr(args, "target", None) or None)
    workers = getattr(args, "workers", 1)
    if workers < 1:
        raise CliError(f"--workers must be >= 1, got {workers}")
    return series_from_recording(args.recording, source=args.source, estimator=args.estimator,
                                 polarity=args.polarity, image_topic=args.image_topic,
                                 centroids_topic=args.centroids_topic, target=target,
                                 exact=args.exact, max_frames=args.max_frames,
                                 progress=sys.stderr.isatty(), salvage=salvage_of(args), workers=workers)


def analyse_series(fs, args):
    """(RecordingAnalysis, x, y, area on the frame grid) or a clear error for too few frames."""
    from ..stats import analyse

    if args.block_size < 1:
        raise CliError(f"--block-size must be >= 1, got {args.block_size}")
    if args.max_lag < 0:
        raise CliError(f"--max-lag must be >= 0, got {args.max_lag}")
    tb, x, y, a = fs.regular(args.frame_period)
    ra = analyse(x, y, a, tb, ids=fs.ids, block_sizes=range(1, args.block_size + 1),
                 max_lag=args.max_lag, alpha=getattr(args, "alpha", 0.001))
    if fs.warnings:
        ra = type(ra)(ra.timebase, ra.repeatability, ra.block, ra.axes, ra.max_lag, ra.common,
                      tuple(fs.warnings) + ra.warnings)
    return ra, x, y, a


def check_enough(ra, fs, json_path, data) -> None:
    """After partial results are written: a non-zero exit when nothing statistical exists."""
    import numpy as np

    from vps_centroid.errors import RecordingError

    n = ra.timebase.n_frames
    if n < 2 or not np.isfinite(ra.repeatability.std_x):
        write_json(json_path, data)
        raise RecordingError(f"{fs.n_frames} frame(s) with features: a repeatability needs at least 2 "
                             "(means written, no std)")


def run(args) -> int:
    from ..cli import require_path
    from ..report.text import summary_lines

    require_path(args.recording)
    from ..stats import summary_dict

    fs = load_series(args)
    ra, *_ = analyse_series(fs, args)
    data = summary_dict(ra)
    data["source"] = fs.source
    data["truncated"] = fs.truncated
    check_enough(ra, fs, args.json, data)
    write_json(args.json, data)
    if args.json != "-":
        print("\n".join(summary_lines(ra, fs.source)))
    return 0
