"""A recording replayed through the live node: player -> centroid_node -> recorder, as
separate processes (``make demo``'s replay step).

    python -m vps_analysis.replay_demo BAG.mcap --out DIR [--rate 4] [--estimator binary]

The player (``vps_centroid.ros.player``) plays the recording's camera topics
(``/camera/image_raw``, ``/camera/camera_info``) with their recorded timing times
``--rate``; centroid_node processes them as it would a live camera; the recorder writes
what the node published to ``DIR/replay.mcap``. Every stage is its own process over DDS
with LOCALHOST discovery, a domain id of its own and the package's Fast DDS profile, as
in :mod:`vps_analysis.live_demo`. The player waits until the node subscribes, and the
recorder is up before the first frame, so every frame reaches the recording unless the
node drops it (``/diagnostics`` says so). Then the replayed centroids are compared with
the recording's own ``/centroids`` when it has them (frames of the same stamp).

This module starts processes but imports no rclpy itself (the layering of vps_analysis).
"""
from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .live_demo import PROFILE, _env

__all__ = ["run_replay", "compare_centroids", "node_diagnostics", "main", "CAMERA_TOPICS", "RECORDED_TOPICS"]

CAMERA_TOPICS = ("/camera/image_raw", "/camera/camera_info")
RECORDED_TOPICS = ("/centroids", "/pose", "/diagnostics", "/target_transform")


def _domain(domain_id):
    if domain_id is not None:
        return int(domain_id)
    if os.environ.get("ROS_DOMAIN_ID", "").isdigit():
        return int(os.environ["ROS_DOMAIN_ID"])
    return random.SystemRandom().randint(60, 99)


def run_replay(out: Path, bag: Path, *, rate: float = 1.0, estimator: str = "binary", block_size: int = 25,
               domain_id: int | None = None, profile: Path | None = PROFILE, startup_timeout_s: float = 90.0,
               play_timeout_s: float | None = None, settle_s: float = 2.0, record=RECORDED_TOPICS,
               node_args=(), log=print) -> dict:
    """Replay ``bag``'s camera topics through centroid_node into the recorder.

    Returns {"recording", "failed", "logs", "domain_id"}; ``failed`` lists the stages that
    ended early, did not come up within ``startup_timeout_s`` or exited non-zero.
    """
    out.mkdir(parents=True, exist_ok=True)
    rec = out / "replay.mcap"
    if rec.exists():
        rec.unlink()
    domain_id = _domain(domain_id)
    env = _env(domain_id, profile)
    py = [sys.executable, "-m"]
    rec_topics = "[" + ",".join(record) + "]"
    stages = [
        ("recorder", py + ["vps_centroid.ros.recorder", "--ros-args", "-p", f"output:={rec}",
                           "-p", f"topics:={rec_topics}", "-p", "discovery_period_s:=0.2",
                           # not the node's camera inputs: the player's wait_for_subscribers counts the node alone
                           "-p", "follow_nodes:=['']"]),
        # reliable, depth 100: a replay wants every frame to reach the node (best effort lost 1 of
        # 15 at 4x under load 22, and depth 10 lost 1 of 15 at 4x under load 7: the node's executor
        # had not taken 10 frames, 170 ms at 60 frames/s); frame_queue 100: and to be processed
        # (with the default 1 the node answers only the latest, and at 4x dropped 13 of 15 while
        # busy with the first frames); a longer burst would still be dropped, and counted
        ("centroid_node", py + ["vps_centroid.ros.centroid_node", "--ros-args", "-p", f"estimator:={estimator}",
                                "-p", f"block_size:={block_size}", "-p", "image_reliability:=reliable",
                                "-p", "image_depth:=100", "-p", "frame_queue:=100", *node_args]),
    ]
    player = ("player", py + ["vps_centroid.ros.player", "--ros-args", "-p", f"bag:={bag}", "-p", f"rate:={rate}",
                              "-p", "topics:=[" + ",".join(CAMERA_TOPICS) + "]", "-p", "wait_for_subscribers:=1",
                              "-p", f"wait_timeout_s:={startup_timeout_s}"])
    logs = {name: (out / f"{name}.log").open("w") for name in ("recorder", "centroid_node", "player")}
    procs: dict = {}
    failed: list = []

    def result():
        return {"recording": rec, "failed": failed, "logs": {n: out / f"{n}.log" for n in logs},
                "domain_id": domain_id}

    try:
        for name, cmd in stages:
            procs[name] = subprocess.Popen(cmd, env=env, stdout=logs[name], stderr=subprocess.STDOUT)
        # the player starts when the recorder has subscribed to the node's centroids
        give_up = time.monotonic() + startup_timeout_s
        while "recording /centroids " not in (out / "recorder.log").read_text():
            early = [n for n, p in procs.items() if p.poll() is not None]
            if early or time.monotonic() > give_up:
                failed.extend(f"{n} ended early (exit {procs[n].returncode})" for n in early)
                if not early:
                    failed.append(f"the node and recorder did not come up within {startup_timeout_s:.0f} s")
                return result()
            time.sleep(0.2)
        log(f"  replaying {bag.name} at {rate:g}x (domain {domain_id}) ...", flush=True)
        procs["player"] = subprocess.Popen(player[1], env=env, stdout=logs["player"], stderr=subprocess.STDOUT)
        try:
            procs["player"].wait(timeout=play_timeout_s)
        except subprocess.TimeoutExpired:
            failed.append(f"player did not finish within {play_timeout_s:.0f} s")
        early = [n for n in ("recorder", "centroid_node") if procs[n].poll() is not None]
        failed.extend(f"{n} ended early (exit {procs[n].returncode})" for n in early)
        time.sleep(settle_s)                        # the last frame through the node and into the file
    finally:
        from .live_demo import stop_processes

        stop_processes([(n, procs[n]) for n in ("player", "centroid_node", "recorder") if n in procs], failed)
        for f in logs.values():
            f.close()
    return result()


def compare_centroids(reference: Path, replayed: Path, topic: str = "/centroids") -> dict:
    """Frames of the same stamp in two recordings' centroid clouds: how many, how many of
    the reference's frames the replay lacks, and the largest |dx|, |dy| (px) over the
    features of the same id (ids must match frame by frame)."""
    from vps_analysis.bag import open_bag

    def clouds(path):
        return {c.stamp_ns: c for c in open_bag(path).centroids(topic)}

    ref, rep = clouds(reference), clouds(replayed)
    common = sorted(set(ref) & set(rep))
    worst, id_mismatch = 0.0, 0
    for t in common:
        a, b = ref[t], rep[t]
        if not np.array_equal(np.asarray(a.ids), np.asarray(b.ids)):
            id_mismatch += 1
            continue
        if len(a):
            worst = max(worst, float(np.max(np.abs(np.asarray(a.xy) - np.asarray(b.xy)))))
    return {"reference_frames": len(ref), "replayed_frames": len(rep), "common_frames": len(common),
            "missing_in_replay": len(set(ref) - set(rep)), "id_mismatches": id_mismatch, "max_abs_diff_px": worst}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bag", type=Path, help="the recording (camera topics /camera/image_raw, /camera/camera_info)")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--rate", type=float, default=1.0, help="playback rate factor (default 1)")
    p.add_argument("--estimator", default="binary", help="centroid_node's estimator (default binary)")
    args = p.parse_args(argv)
    if not args.bag.exists():
        print(f"ERROR: recording {args.bag} does not exist", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    print(f"\n== Replay: player ({args.bag.name}, {args.rate:g}x) -> centroid_node -> recorder, separate processes",
          flush=True)
    res = run_replay(args.out, args.bag, rate=args.rate, estimator=args.estimator)
    if res["failed"]:
        for f in res["failed"]:
            print(f"ERROR: {f} (log: {args.out})", file=sys.stderr)
        return 1
    from vps_analysis.bag import open_bag

    bag = open_bag(args.bag)
    frames = sum(1 for _ in bag.messages(["/camera/image_raw"]))
    clouds = sum(1 for _ in open_bag(res["recording"]).centroids("/centroids"))
    print(f"  {frames} frames played, {clouds} centroid clouds recorded -> {res['recording']} "
          f"({time.perf_counter() - t0:.1f} s)")
    if "/centroids" in bag.topics:
        c = compare_centroids(args.bag, res["recording"])
        print(f"  against the recording's own centroids: {c['common_frames']} frames, largest difference "
              f"{c['max_abs_diff_px']:.3g} px, {c['id_mismatches']} id mismatches")
    if clouds < frames:
        d = node_diagnostics(res["recording"])
        print(f"WARNING: {frames - clouds} of {frames} frames have no centroid cloud: the node received "
              f"{d.get('frames_received', '?')}, dropped {d.get('frames_dropped_node', '?')} while busy "
              f"(processing {d.get('processing_ms_p50', '?')} ms per frame, median; the frames come every "
              f"{1e3 / 15 / args.rate:.0f} ms at {args.rate:g}x)", file=sys.stderr)
    return 0


def node_diagnostics(recording: Path) -> dict:
    """centroid_node's last /diagnostics values in a recording ({} when there are none)."""
    from vps_analysis.bag import open_bag

    last = None
    for rec in open_bag(recording).messages(["/diagnostics"]):
        if any(s.name.startswith("vps_centroid: centroid_node") for s in rec.msg.status):
            last = rec
    if last is None:
        return {}
    status = next(s for s in last.msg.status if s.name.startswith("vps_centroid: centroid_node"))
    return {kv.key: kv.value for kv in status.values}


if __name__ == "__main__":
    raise SystemExit(main())
