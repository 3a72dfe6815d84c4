"""``vps_analysis batch RECORDINGS|DIRS... --do report,gap,pose --out DIR``: many recordings
on Dask, one Parquet table (``DIR/fleet.parquet``, one row per recording) and a fleet page
(``DIR/fleet.html``: each statistic per camera over time, outliers against the fleet, trends,
gap verdict changes).

One task per recording and analysis, through the same library functions as the ``report``,
``gap`` and ``pose`` commands; ``--report-options``, ``--gap-options`` and ``--pose-options``
take those commands' own options (``--gap-options "--replicas 4 --max-frames 600"``; a single
flag needs the ``=`` form, ``--report-options=--exact``).
Each result is written when it completes (``DIR/results/``); a rerun skips every recording
whose content (SHA-256) and options match a finished result. A recording that fails is
listed with its one-line error and the batch goes on (exit code 1 when any failed).

Schedulers: ``local`` (default: a LocalCluster of worker processes sized to this machine),
``synchronous`` (everything in this process, for a debugger), or the address of an existing
Dask cluster (``tcp://HOST:8786``). Recordings may be local paths or fsspec URLs
(``s3://bucket/robots/``, ...); a worker copies a non-local recording to a local temporary
file before reading it.

Identity: ``--id-pattern`` is a regex with named groups ``camera``, ``robot``, ``start``
searched in each path, e.g. ``'(?P<camera>cam\\d+)/(?P<start>\\d{4}-\\d{2}-\\d{2})'``; without
it, ``camera_id``/``robot_id`` of the recording's rosbag2 custom_data, else its file name.
"""
from __future__ import annotations

import sys

from ..cli import CliError, write_json

NAME = "batch"
HELP = "many recordings on Dask: report/gap/pose per recording, one Parquet table, a fleet page"
DESCRIPTION = __doc__


def add_arguments(p) -> None:
    p.add_argument("inputs", nargs="+", metavar="RECORDING|DIR", help=".mcap files, rosbag2 directories, "
                   "directories to search, or fsspec URLs of them")
    p.add_argument("--do", default="report", metavar="A[,A]", help="analyses: report, gap, pose (default report)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (results, table, page)")
    p.add_argument("--scheduler", default="local", metavar="S",
                   help="local (default), synchronous, or an existing cluster's address tcp://HOST:PORT")
    p.add_argument("--workers", type=int, metavar="N", help="LocalCluster workers (default: one per core)")
    p.add_argument("--memory-limit", metavar="BYTES",
                   help="LocalCluster memory limit per worker, e.g. 2GB (default: 80 %% of RAM shared)")
    p.add_argument("--id-pattern", metavar="REGEX", help="named groups camera, robot, start in the path")
    for a in ("report", "gap", "pose"):
        p.add_argument(f"--{a}-options", default="", metavar="'OPTS'", help=f"options of the {a} command")
    p.add_argument("--no-dashboard", action="store_true", help="start the LocalCluster without a dashboard")
    p.add_argument("--no-page", action="store_true", help="write the table but not fleet.html")
    p.add_argument("--no-report-pages", action="store_true",
                   help="report: statistics only, no per-recording page and figures (about 3x cheaper)")
    p.add_argument("--json", metavar="F", help="write the batch summary as JSON ('-' for stdout)")


def run(args) -> int:
    from vps_centroid.errors import ParameterError

    from ..batch import run_batch

    analyses = tuple(a.strip() for a in args.do.split(",") if a.strip())
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers must be >= 1, got {args.workers}")
    opts = {"report": args.report_options, "gap": args.gap_options, "pose": args.pose_options}
    try:
        s = run_batch(args.inputs, args.out, analyses=analyses, options=opts, scheduler=args.scheduler,
                      workers=args.workers, memory_limit=args.memory_limit, id_pattern=args.id_pattern,
                      dashboard=not args.no_dashboard, page=not args.no_page,
                      report_pages=not args.no_report_pages)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    write_json(args.json, s.to_dict())
    out = sys.stdout if args.json != "-" else sys.stderr
    print(f"{s.recordings} recording(s), {s.tasks} task(s): {s.done} done, {s.skipped} skipped (finished before), "
          f"{s.failed} failed, in {s.seconds:.1f} s on {s.scheduler}", file=out)
    for f in s.failures:
        print(f"FAILED {f['url']} ({f['analysis']}): {f['error']}", file=out)
    print(f"table: {s.table}" + (f"  page: {s.page}" if s.page else ""), file=out)
    return 1 if s.failed else 0
