"""A synthetic fleet through ``vps_analysis batch``: 6 cameras x 10 days, one camera (cam5)
whose line jitter grows day by day (a cable going bad), the others steady.

Each recording: ``vps_analysis simulate`` library functions, 120 frames of 160 x 120 mono8,
circles of radius 6 px, gray noise 0.8-1.3 levels (per camera), line jitter 0.02 px per line
(cam5: 0.02 + 0.02 per day, to 0.20 on day 10). The batch runs report (statistics only;
``--pages`` for each recording's page) and, with ``--gap``, the gap diagnosis
(``--replicas 3 --max-frames 60``: about 10 CPU-s a recording here) on a LocalCluster, writes
the table and the fleet page, and prints what the page flags.

    .venv/bin/python bench/fleet_demo.py --out /tmp/fleet_demo [--workers 2] [--gap] [--pages]

Exit code 0 when cam5 is the camera whose std x trends and at least one of its recordings is
an outlier, and no other camera trends; 1 otherwise.
"""
import argparse
import datetime as dt
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test" / "batch"))
from recordings import make_recording  # noqa: E402

PATTERN = r"(?P<camera>cam\d+)/(?P<start>\d{4}-\d{2}-\d{2})"
N_CAM, N_DAY, BAD_CAM = 6, 10, "cam5"


def jitter_px(cam: int, day: int) -> float:
    return 0.02 + 0.02 * day if f"cam{cam}" == BAD_CAM else 0.02


def make_fleet(root: Path, frames: int) -> list[str]:
    paths = []
    day0 = dt.date(2026, 3, 1)
    for cam in range(N_CAM):
        noise = 0.8 + 0.1 * cam
        for day in range(N_DAY):
            p = root / f"cam{cam}" / f"{day0 + dt.timedelta(days=day)}.mcap"
            if not p.exists():
                p.parent.mkdir(parents=True, exist_ok=True)
                make_recording(p, frames=frames, seed=1000 * cam + day, preset="ideal",
                               effects=[f"gray_noise:sigma_gray={noise}",
                                        f"line_jitter:sigma_px={jitter_px(cam, day):.3f}"])
            paths.append(str(p))
    return paths


def main(argv=None) -> int:
    from vps_analysis.batch import run_batch
    from vps_analysis.batch.fleet import outliers, trends, verdict_changes
    from vps_analysis.batch.table import read_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--gap", action="store_true", help="also the gap diagnosis")
    ap.add_argument("--pages", action="store_true", help="each recording's report page")
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    make_fleet(out / "recordings", args.frames)
    print(f"fleet of {N_CAM * N_DAY} recordings made in {time.perf_counter() - t0:.0f} s", flush=True)
    analyses = ("report", "gap") if args.gap else ("report",)
    s = run_batch([str(out / "recordings")], out / "batch", analyses=analyses,
                  options={"gap": "--replicas 3 --max-frames 60"}, workers=args.workers, id_pattern=PATTERN,
                  dashboard=False, report_pages=args.pages)
    print(f"batch: {s.done} done, {s.skipped} skipped, {s.failed} failed in {s.seconds:.0f} s; page {s.page}")
    rows = read_table(s.table)
    tr = [t for t in trends(rows) if t["flagged"]]
    for t in tr:
        print(f"trend: {t['camera']} {t['statistic']}: tau {t['tau']:.2f}, p {t['p']:.2g}, "
              f"{t['slope_per_day']:+.4g}/day ({100 * t['relative_change']:+.0f} % of the fleet median)")
    ol = outliers(rows)
    for o in ol[:12]:
        print(f"outlier: {o['camera']} {o['start']:%Y-%m-%d} {o['statistic']} = {o['value']:.4g} "
              f"(fleet median {o['median']:.4g}, robust z {o['z']:+.1f})")
    for c in verdict_changes(rows):
        print(f"verdict {c['kind']} ({c['n']} recording(s)): {c['camera']} {c['from']['start_time']:%Y-%m-%d} {c['from']['gap_verdict']} "
              f"{c['from']['gap_effects']} -> {c['to']['start_time']:%Y-%m-%d} {c['to']['gap_verdict']} "
              f"{c['to']['gap_effects']}")
    trending = {t["camera"] for t in tr if t["statistic"] == "std_x_px"}
    ok = trending == {BAD_CAM} and any(o["camera"] == BAD_CAM for o in ol)
    print("cam5 flagged and alone in trending std x:", ok)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
