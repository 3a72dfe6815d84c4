"""CPU time of centroid_node per frame with and without a ~/overlay subscriber (the overlay
is drawn only while someone subscribes), and the replay's frame counts at 1x and 4x.

1. Overlay: the player loops ``bags/camera_sync.mcap`` (VGA, 6 x 6 target) at ``--rate``
   into a centroid_node process (``overlay_rate_hz`` 100: every frame drawn while
   subscribed); this process subscribes to ``/diagnostics`` and, in the second phase, to
   ``/centroid_node/overlay``. The node's CPU time (``/proc/PID/stat`` utime + stime) per
   processed frame is measured over ``--seconds`` in each phase: without a subscriber
   (the peer) and with one. The difference is what an unsubscribed overlay saves.
2. Replay (``--replay``): :func:`vps_analysis.replay_demo.run_replay` at 1x and 4x: frames
   played, received and processed by the node, and its processing time.

Run: .venv/bin/python bench/bench_overlay.py [--seconds 20] [--rate 0.5] [--replay]
Prints numbers and ratios, no pass/fail. Say the load (``uptime``) with the numbers.
"""
from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "camera_sync.mcap"
sys.path.insert(0, str(REPO))


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def overlay_bench(seconds: float, rate: float) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    from vps_analysis.live_demo import PROFILE, _env, stop_processes

    domain = int(os.environ.get("ROS_DOMAIN_ID", random.SystemRandom().randint(60, 99)))
    env = _env(domain, PROFILE)
    py = [sys.executable, "-m"]
    node = subprocess.Popen(py + ["vps_centroid.ros.centroid_node", "--ros-args", "-p", "overlay_rate_hz:=100.0",
                                  "-p", "diagnostics_period_s:=0.5", "-p", "image_depth:=10"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    player = subprocess.Popen(py + ["vps_centroid.ros.player", "--ros-args", "-p", f"bag:={BAG}", "-p", f"rate:={rate}",
                                    "-p", "loop:=true", "-p", "topics:=[/camera/image_raw,/camera/camera_info]",
                                    "-p", "wait_for_subscribers:=1"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain)
    probe = rclpy.create_node("bench_probe", context=ctx)
    last = {}

    def on_diag(msg):
        for s in msg.status:
            if s.name.startswith("vps_centroid: centroid_node"):
                last.update({kv.key: kv.value for kv in s.values})

    probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe)

    def spin(s):
        end = time.monotonic() + s
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)

    def phase(name, s):
        spin(1.5)                                        # settle (diagnostics of the new state)
        c0, f0 = cpu_s(node.pid), int(last.get("frames_processed", 0))
        spin(s)
        c1, f1 = cpu_s(node.pid), int(last.get("frames_processed", 0))
        per = (c1 - c0) / max(f1 - f0, 1) * 1e3
        print(f"  {name:28s} {f1 - f0:5d} frames, node CPU {c1 - c0:6.2f} s = {per:6.1f} ms/frame", flush=True)
        return per

    try:
        end = time.monotonic() + 120
        while "frames_processed" not in last or int(last["frames_processed"]) < 5:
            spin(0.5)
            if time.monotonic() > end:
                raise SystemExit("the node did not start processing within 120 s")
        without = phase("no overlay subscriber", seconds)
        got = []
        probe.create_subscription(Image, "/centroid_node/overlay", lambda m: got.append(1), 10)
        with_sub = phase("overlay subscribed (100 Hz)", seconds)
        print(f"  overlays received {len(got)}; the overlay costs {with_sub - without:.1f} ms CPU per frame "
              f"({with_sub / without:.2f}x the unsubscribed node), saved while nobody subscribes")
    finally:
        stop_processes([("player", player), ("centroid_node", node)], [])
        ex.shutdown()
        probe.destroy_node()
        ctx.try_shutdown()


def replay_bench() -> None:
    from vps_analysis.replay_demo import node_diagnostics, run_replay

    for rate in (1.0, 4.0):
        with tempfile.TemporaryDirectory() as d:
            res = run_replay(Path(d), BAG, rate=rate, estimator="binary", log=lambda *a, **k: None)
            diag = node_diagnostics(res["recording"]) if not res["failed"] else {}
            print(f"  {rate:g}x: 15 frames played, received {diag.get('frames_received')}, processed "
                  f"{diag.get('frames_processed')}, dropped in the node {diag.get('frames_dropped_node')}, "
                  f"processing {diag.get('processing_ms_p50')} ms/frame (median), failed {res['failed']}", flush=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--rate", type=float, default=0.5, help="player rate for the overlay bench (default 0.5: 7.5 fps)")
    p.add_argument("--replay", action="store_true", help="also the replay at 1x and 4x")
    args = p.parse_args()
    print(f"load: {os.getloadavg()}")
    print("overlay (camera_sync VGA, weighted estimator):")
    overlay_bench(args.seconds, args.rate)
    if args.replay:
        print("replay through the node (binary estimator):")
        replay_bench()
    print(f"load: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
