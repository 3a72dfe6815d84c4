"""Per-recording cost of a fleet job at the camera's real size, for the README's sizing.

Simulates one ``camera_sync`` recording at 640 x 480 (``vps_analysis simulate``'s default
image) with ``--frames`` frames, then runs the batch's own task (``batch.tasks.analyse``) for
``report`` (with and without the HTML page) and ``gap`` on it, and prints the CPU seconds, the
wall seconds and the peak RSS of each. CPU time is what sizes a fleet (workers x hours); the wall
time depends on the machine's load, printed beside it. The imports are paid before the clock
starts (a worker pays them once, not per recording).

    .venv/bin/python bench/bench_fleet_cost.py [--frames 1500] [--replicas 4] [--json F]
"""
import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test" / "batch"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1500, help="frames per recording (default 1500: 100 s at 15 fps)")
    ap.add_argument("--replicas", type=int, default=4, help="gap --replicas (default 4; gap itself defaults to 6)")
    ap.add_argument("--keep", help="keep the recording at this path (and reuse it if it exists)")
    ap.add_argument("--json", help="write the figures to this JSON file")
    a = ap.parse_args(argv)
    if a.frames < 50:
        ap.error("--frames must be >= 50")

    from recordings import sim_args

    import vps_analysis.gap.diagnose  # noqa: F401  (imports paid before the clock)
    import vps_analysis.report.figures  # noqa: F401
    from vps_analysis.batch.tasks import analyse, probe
    from vps_analysis.commands import simulate
    from vps_centroid.sim.simulator import Simulator

    tmp = tempfile.TemporaryDirectory()
    path = a.keep or os.path.join(tmp.name, "cam_640x480.mcap")
    out = {"frames": a.frames, "width": 640, "height": 480, "load_before": os.getloadavg()}
    if not os.path.exists(path):
        ns = sim_args(frames=a.frames, seed=3, preset="camera_sync")
        ns.width, ns.height, ns.radius = 640, 480, 15.0
        c, w = time.process_time(), time.perf_counter()
        sim = Simulator(simulate.build_scene(ns), simulate.build_effects("camera_sync", []), seed=3)
        simulate.write_recording(sim, a.frames, path, truth=False)
        out["simulate"] = {"cpu_s": time.process_time() - c, "wall_s": time.perf_counter() - w}
        print(f"simulate: {out['simulate']['cpu_s']:.1f} CPU-s", flush=True)
    pr = probe(path)
    out["bytes"] = pr["bytes"]
    for key, name, opts, pages in (("report", "report", "", True), ("report_nopages", "report", "", False),
                                   ("gap", "gap", f"--replicas {a.replicas}", True)):
        c, w = time.process_time(), time.perf_counter()
        r = analyse(path, name, opts, pr["sha256"], pages)
        out[key] = {"cpu_s": time.process_time() - c, "wall_s": time.perf_counter() - w,
                    "status": r["status"], "error": r.get("error")}
        print(f"{key}: {out[key]['cpu_s']:.1f} CPU-s, {out[key]['wall_s']:.1f} s wall, {r['status']}", flush=True)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["load_after"] = os.getloadavg()
    print(f"per recording of {a.frames} frames at 640x480 ({out['bytes'] / 1e6:.0f} MB): report "
          f"{out['report']['cpu_s']:.0f} CPU-s, gap {out['gap']['cpu_s']:.0f} CPU-s, peak RSS {out['peak_rss_mb']:.0f} MB "
          f"(load {out['load_before'][0]:.1f} -> {out['load_after'][0]:.1f})")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
